"""Statics of a tendon-driven chain of compliant vertebrae (seed 003, section 2.2).

Each vertebra `i = 1..v` joins disk `i-1` to disk `i` and bends with constant curvature
(`_kinematics`); its unknowns are its bending angles `u_i = (ux, uy)` [rad] (and its
twist when `twist=True`). Loads, all in the base frame:

- tendon `c` runs straight from hole to hole (eq. 5: holes at `r_c (cos a_c, sin a_c, 0)`
  in every disk frame); with tension `T_{i,c}` in the chord `e_{i,c}` from disk `i-1` to
  disk `i`, disk `i` feels `T_{i+1,c} e_{i+1,c} - T_{i,c} e_{i,c}` at the hole and the
  last disk `-T_{v,c} e_{v,c}` (eqs. 14-16; tendons end at the tip disk);
- friction at each hole drops the tension disk by disk (eqs. 19-27, see `_friction`);
- weights of disks (at the disk centre) and of compliant joints (at the arc's midpoint)
  less their buoyancy `rho_w V g` when immersed, for any gravity direction (eqs. 6-11,
  34-36);
- a force and a moment at the tip (eqs. 12-13).

**Equilibrium.** The seed balances, per vertebra, the moment of all loads distal to it
about its base `O_{i-1}` against the joint's elastic moment `K_i u_i` (eqs. 39-44).
With constant-curvature kinematics that balance is only right to first order: a bent arc
does not rotate about `O_{i-1}` (a lateral force at the disk does work through `l/2`,
not `l`, per unit angle). We write instead the principle of virtual work for the same
kinematics (`balance="virtual_work"`, the default): with `F_i, M_i` the resultant of
all loads distal to (and on) disk `i`, about `O_i`,

    K_i u_i = (R_{i-1} dd_i/du)^T F_i + (R_{i-1} J_w,i)^T M_i + (R_{i-1} dm_i/du)^T W_j,i

(`d_i`, `m_i`: disk centre and joint midpoint in frame `i-1`; `J_w`: the angular-velocity
Jacobian of `Exp(u)`; `W_j,i`: the joint's weight). It is exactly the gradient of the
potential energy when friction is off (`tests/models/test_snake_model.py` checks both), and it
reduces to eq. 44 for small angles and pure moments. `balance="seed"` keeps eq. 44 as
printed (moment about `O_{i-1}` in frame `i-1`), to compare with the seed.

**Stops** (section 2.3). Each angle is limited to `|u| <= limit`. The unknowns `z` are
unconstrained and the angles are their projection `u = clip(z, -limit, limit)`; the
residual is `K z - Q(u)`. Inside the limits `u = z` and this is the free balance; on a
stop, `lambda = K (z - u) = Q(u) - K u` is the stop's contact moment and has the sign
that pushes back, so `lambda (limit - |u|) = 0` and `lambda u >= 0` hold exactly: a
complementarity condition solved by (semismooth) Newton, differentiable wherever no angle
sits exactly at its switch.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from .._checks import concrete, runtime_check
from .._model import AbstractEquilibriumModel
from ._friction import friction_coefficient, next_tension
from ._kinematics import arc_jacobians, arc_point, arc_transform


def _float(x):
    # A strongly typed float array: Python scalars would be weakly typed, and a weak type
    # is a different jit cache key (one recompilation per spelling of the same load).
    x = jnp.asarray(x)
    return jnp.asarray(x, dtype=x.dtype if jnp.issubdtype(x.dtype, jnp.inexact) else float)


class VertebraLoads(eqx.Module):
    """Actuation and external loads of a vertebra robot.

    **Arguments:**

    - `tensions`: `(tendons,)` tendon tensions [N] in the first chord (just above the base
      disk), >= 0, numbered as the robot's `tendon_angles`.
    - `tip_force`: `(3,)` force on the tip disk centre [N], base frame.
    - `tip_moment`: `(3,)` moment on the tip disk [N m], base frame.
    - `friction_sign`: `+1` tendons being pulled (tension decreases towards the tip),
      `-1` being released (friction reverses, tension increases towards the tip); values
      in between scale the friction (0: frictionless). Not scaled by load continuation.
    """

    tensions: Float[Array, " tendons"] = eqx.field(converter=_float)
    tip_force: Float[Array, "3"] = eqx.field(default_factory=lambda: jnp.zeros(3), converter=_float)
    tip_moment: Float[Array, "3"] = eqx.field(default_factory=lambda: jnp.zeros(3), converter=_float)
    friction_sign: Float[Array, ""] = eqx.field(default_factory=lambda: jnp.ones(()), converter=_float)

    def __check_init__(self):
        t = concrete(self.tensions)
        if t is not None and np.any(t < 0):
            raise ValueError(
                f"VertebraLoads: tendon tensions must be >= 0 (a tendon cannot push), got "
                f"{t}. Release a tendon by setting its tension to 0."
            )
        s = concrete(self.friction_sign)
        if s is not None and np.any(np.abs(s) > 1):
            raise ValueError(f"VertebraLoads: friction_sign must be in [-1, 1] (+1 pulled, -1 released), got {s}.")


class VertebraOutputs(eqx.Module):
    """The robot at equilibrium (SI units, base frame).

    - `tip_position` (3,) [m], `tip_rotation` (3, 3): the frame of the last disk.
    - `disk_frames` (v+1, 4, 4): homogeneous frames of the base disk and every disk.
    - `backbone` (v*k+1, 3) [m]: points along the arcs (for drawing).
    - `angles` (v, 2) [rad]: bending angles `(ux, uy)` of each vertebra (after stops).
    - `twist` (v,) [rad]: twist angles (zero unless `twist=True`).
    - `curvatures` (v, 2) [1/m]: the seed's `(beta, Gamma)` (eqs. 2-3).
    - `tensions` (v, tendons) [N]: tension in each chord, base chord first (friction).
    - `tip_tendon_forces` (tendons, 3) [N]: force of each tendon on the tip disk (eq. 56).
    - `friction_coefficients` (v-1, tendons): `mu` at the holes of disks 1..v-1 (eq. 22).
    - `wrap_angles` (v-1, tendons) [deg]: angle between the two chords at those holes.
    - `contact` (v, 2) bool: angle on a stop; `contact_moments` (v, 2) [N m]: the stop's
      reaction `K (z - u)` (zero off the stops).
    - `applied_tensions` (tendons,) [N]: tensions after the antagonistic projection;
      `antagonistic_projected` bool: whether the projection changed the request.
    - `tendon_lengths` (tendons,) [m]: each tendon's path from its hole on the base disk
      to its hole on the tip disk, straight from hole to hole (eq. 5, the chords of eqs.
      14-16), `sum_i |P_{i,c} - P_{i-1,c}|` (`VertebraRobot.tendon_lengths`).
    - `tendon_displacements` (tendons,) [m]: length at the straight configuration minus
      the current length, positive when the tendon is pulled in (`pulley_angles` turns
      it into a pulley angle).
    """

    tip_position: Float[Array, "3"]
    tip_rotation: Float[Array, "3 3"]
    disk_frames: Float[Array, "disks 4 4"]
    backbone: Float[Array, "nodes 3"]
    angles: Float[Array, "vertebrae 2"]
    twist: Float[Array, " vertebrae"]
    curvatures: Float[Array, "vertebrae 2"]
    tensions: Float[Array, "vertebrae tendons"]
    tip_tendon_forces: Float[Array, "tendons 3"]
    friction_coefficients: Float[Array, "holes tendons"]
    wrap_angles: Float[Array, "holes tendons"]
    contact: Bool[Array, "vertebrae 2"]
    contact_moments: Float[Array, "vertebrae 2"]
    applied_tensions: Float[Array, " tendons"]
    antagonistic_projected: Bool[Array, ""]
    tendon_lengths: Float[Array, " tendons"]
    tendon_displacements: Float[Array, " tendons"]


def pulley_angles(displacements, pulley_radius) -> Float[Array, "..."]:
    """Pulley angles [rad] that pull in the tendon `displacements` [m] (any shape).

    The seed drives each antagonistic pair with one pulley and gets "the two pulley angles
    gamma_(1,2),j" from the tendon lengths (section 3.2, after eq. 54) without printing the
    formula or the radius; a tendon wound on a pulley of radius `R` without slip is pulled
    in by `R gamma`, so `gamma = displacement / R`, positive winding the tendon in (its
    antagonist on the same pulley then unwinds, `gamma < 0` for it).

    **Arguments:**

    - `displacements`: `VertebraOutputs.tendon_displacements` [m], positive pulled in.
    - `pulley_radius`: pulley radius [m], positive and finite (scalar, or broadcasting
      against `displacements`, e.g. one radius per tendon).
    """
    r = concrete(pulley_radius, float)
    if r is not None and not np.all(np.isfinite(r) & (r > 0)):
        raise ValueError(f"pulley_angles: pulley_radius must be positive and finite [m], got {r}.")
    return jnp.asarray(displacements, dtype=float) / jnp.asarray(pulley_radius, dtype=float)


def _broadcast(x, shape, name):
    x = jnp.asarray(x, dtype=float)
    try:
        return jnp.broadcast_to(x, shape)
    except ValueError:
        raise ValueError(f"{name}: expected shape {shape} (or broadcastable), got {x.shape}.") from None


class VertebraRobot(AbstractEquilibriumModel):
    """A tendon-driven chain of compliant constant-curvature vertebrae (seed 003).

    **Arguments** (`v` vertebrae; per-vertebra values may be given as scalars):

    - `lengths`: `(v,)` arc length of each vertebra `l_i = L11 + L12` [m].
    - `stiffness`: `(v, 2)` bending stiffness about the proximal frame's x and y axes
      [N m / rad] (eqs. 31-32: `tau = K theta`). About x bends in the y-z plane.
    - `torsional_stiffness`: `(v,)` `G I0 / l` [N m / rad] (eq. 33), used with `twist=True`.
    - `limits`: `(v, 2)` stop angles about x and y [rad], `> 0`; `inf` = no stop.
    - `tendon_offset`: `(v+1,)` or scalar `r_c` [m], distance of the holes from the
      disk centre, base disk first (eq. 5).
    - `tendon_angles`: `(tendons,)` angular position of each tendon's hole [rad].
    - `disk_masses`, `joint_masses`: `(v,)` [kg]; `disk_volumes`, `joint_volumes`: `(v,)`
      [m^3] for buoyancy.
    - `gravity`: `(3,)` [m/s^2] in the base frame.
    - `fluid_density`: [kg/m^3], 0 in air, ~1000 in water (buoyancy, eqs. 34-36).
    - `friction_coefficient`, `friction_decay`: `mu = mu0 exp(-decay sigma)` with `sigma`
      in degrees (eq. 22; the seed measured 0.689 and 0.027 / deg). `mu0 = 0`: frictionless.
    - `twist`: whether each vertebra also twists (static; the seed neglects it).
    - `balance`: `"virtual_work"` (default, consistent with the kinematics) or `"seed"`
      (eq. 44 as printed) (static).
    - `antagonistic_pairs`: pairs of tendon indices that share a pulley (static).
    - `antagonistic`: `"allow"` (both tendons of a pair may pull: co-contraction) or
      `"project"` (a pair pulls with the net `F_a - F_b` on the larger side only, as a
      single pulley per pair does; reported by `antagonistic_projected`) (static).
    - `max_tension`: upper end of the tension range [N] used by workspace sampling.
    - `backbone_points`: points per vertebra in `outputs.backbone` (static).
    """

    lengths: Float[Array, " vertebrae"]
    stiffness: Float[Array, "vertebrae 2"]
    torsional_stiffness: Float[Array, " vertebrae"]
    limits: Float[Array, "vertebrae 2"]
    tendon_offset: Float[Array, " disks"]
    tendon_angles: Float[Array, " tendons"]
    disk_masses: Float[Array, " vertebrae"]
    joint_masses: Float[Array, " vertebrae"]
    disk_volumes: Float[Array, " vertebrae"]
    joint_volumes: Float[Array, " vertebrae"]
    gravity: Float[Array, "3"]
    fluid_density: Float[Array, ""]
    friction_coefficient: Float[Array, ""]
    friction_decay: Float[Array, ""]
    max_tension: Float[Array, ""]
    twist: bool = eqx.field(static=True)
    balance: str = eqx.field(static=True)
    antagonistic_pairs: tuple = eqx.field(static=True)
    antagonistic: str = eqx.field(static=True)
    backbone_points: int = eqx.field(static=True)

    def __init__(
        self,
        lengths,
        stiffness,
        *,
        tendon_offset,
        tendon_angles=(0.0, np.pi / 2, 3 * np.pi / 2, np.pi),
        torsional_stiffness=1.0,
        limits=np.inf,
        disk_masses=0.0,
        joint_masses=0.0,
        disk_volumes=0.0,
        joint_volumes=0.0,
        gravity=(0.0, 0.0, 0.0),
        fluid_density=0.0,
        friction_coefficient=0.0,
        friction_decay=0.0,
        max_tension=1.2,
        twist=False,
        balance="virtual_work",
        antagonistic_pairs=((0, 3), (1, 2)),
        antagonistic="allow",
        backbone_points=6,
    ):
        self.lengths = jnp.atleast_1d(jnp.asarray(lengths, dtype=float))
        v = self.lengths.shape[0]
        self.stiffness = _broadcast(stiffness, (v, 2), "stiffness")
        self.torsional_stiffness = _broadcast(torsional_stiffness, (v,), "torsional_stiffness")
        self.limits = _broadcast(limits, (v, 2), "limits")
        self.tendon_offset = _broadcast(tendon_offset, (v + 1,), "tendon_offset")
        self.tendon_angles = jnp.atleast_1d(jnp.asarray(tendon_angles, dtype=float))
        self.disk_masses = _broadcast(disk_masses, (v,), "disk_masses")
        self.joint_masses = _broadcast(joint_masses, (v,), "joint_masses")
        self.disk_volumes = _broadcast(disk_volumes, (v,), "disk_volumes")
        self.joint_volumes = _broadcast(joint_volumes, (v,), "joint_volumes")
        self.gravity = _broadcast(gravity, (3,), "gravity")
        self.fluid_density = jnp.asarray(fluid_density, dtype=float)
        self.friction_coefficient = jnp.asarray(friction_coefficient, dtype=float)
        self.friction_decay = jnp.asarray(friction_decay, dtype=float)
        self.max_tension = jnp.asarray(max_tension, dtype=float)
        self.twist = bool(twist)
        self.balance = balance
        self.antagonistic_pairs = tuple(tuple(int(i) for i in p) for p in antagonistic_pairs)
        self.antagonistic = antagonistic
        self.backbone_points = int(backbone_points)

    def __check_init__(self):
        if self.balance not in ("virtual_work", "seed"):
            raise ValueError(f"balance must be 'virtual_work' or 'seed', got {self.balance!r}.")
        if self.antagonistic not in ("allow", "project"):
            raise ValueError(f"antagonistic must be 'allow' or 'project', got {self.antagonistic!r}.")
        n = self.tendon_angles.shape[0]
        for p in self.antagonistic_pairs:
            if len(p) != 2 or p[0] == p[1] or not all(0 <= i < n for i in p):
                raise ValueError(f"antagonistic_pairs: each pair is two distinct tendon indices in [0, {n}), got {p}.")
        checks = {
            "lengths": (self.lengths, "> 0 [m]", lambda x: x > 0),
            "stiffness": (self.stiffness, "> 0 [N m/rad]", lambda x: x > 0),
            "torsional_stiffness": (self.torsional_stiffness, "> 0", lambda x: x > 0),
            "limits": (
                self.limits,
                "> 0 [rad] (np.inf for no stop); a stop of zero or "
                "negative width leaves the vertebra no admissible angle",
                lambda x: x > 0,
            ),
            "tendon_offset": (self.tendon_offset, ">= 0 [m]", lambda x: x >= 0),
            "masses and volumes": (
                jnp.concatenate([self.disk_masses, self.joint_masses, self.disk_volumes, self.joint_volumes]),
                ">= 0",
                lambda x: x >= 0,
            ),
            "fluid_density": (self.fluid_density, ">= 0", lambda x: x >= 0),
            "friction_coefficient": (self.friction_coefficient, "in [0, 1)", lambda x: (x >= 0) & (x < 1)),
        }
        for name, (value, rule, ok) in checks.items():
            x = concrete(value)
            if x is not None and not np.all(ok(x) & ~np.isnan(x)):
                raise ValueError(f"VertebraRobot: {name} must be {rule}; got {x}.")

    # ---- sizes -------------------------------------------------------------------------

    @property
    def num_vertebrae(self) -> int:
        return self.lengths.shape[0]

    @property
    def num_tendons(self) -> int:
        return self.tendon_angles.shape[0]

    @property
    def dof(self) -> int:
        return 3 if self.twist else 2

    # ---- the equilibrium ---------------------------------------------------------------

    def _stiffness(self):
        if self.twist:
            return jnp.concatenate([self.stiffness, self.torsional_stiffness[:, None]], axis=1)
        return self.stiffness

    def _angles(self, v):
        """Unknowns `z` (v, dof) -> angles after the stops."""
        z = v.reshape(self.num_vertebrae, self.dof)
        ub = jnp.clip(z[:, :2], -self.limits, self.limits)
        return z, z.at[:, :2].set(ub)

    def applied_tensions(self, phi: VertebraLoads):
        t = phi.tensions
        if self.antagonistic == "project":
            for a, b in self.antagonistic_pairs:
                net = t[a] - t[b]
                t = t.at[a].set(jnp.maximum(net, 0.0)).at[b].set(jnp.maximum(-net, 0.0))
        return t

    def _geometry(self, u):
        """Disk frames `R, O` (v+1), joint midpoints (v) and tendon holes `P` (v+1,
        tendons, 3) at the angles `u` (v, dof)."""
        nv = self.num_vertebrae
        local = jax.vmap(arc_transform)(u, self.lengths)
        mids_local = jax.vmap(lambda uu, ll: arc_point(uu, ll, 0.5))(u, self.lengths)
        R = [jnp.eye(3, dtype=u.dtype)]
        O = [jnp.zeros(3, dtype=u.dtype)]
        mids = []
        for i in range(nv):
            mids.append(O[-1] + R[-1] @ mids_local[i])
            O.append(O[-1] + R[-1] @ local[1][i])
            R.append(R[-1] @ local[0][i])
        R, O, mids = jnp.stack(R), jnp.stack(O), jnp.stack(mids)
        holes_local = jnp.stack(
            [jnp.cos(self.tendon_angles), jnp.sin(self.tendon_angles), jnp.zeros_like(self.tendon_angles)], axis=-1
        )  # (tendons, 3), unit offsets (eq. 5)
        holes_local = self.tendon_offset[:, None, None] * holes_local[None]
        P = O[:, None, :] + jnp.einsum("dij,dtj->dti", R, holes_local)  # (v+1, tendons, 3)
        return R, O, mids, P

    def tendon_lengths(self, u) -> Float[Array, " tendons"]:
        """Each tendon's path length [m] at the angles `u` (v, dof) [rad]: the sum of the
        straight chords from its hole on disk `i-1` to its hole on disk `i`, base disk to
        tip disk (the tendon runs straight from hole to hole, eqs. 5 and 14-16). Its
        gradient is the tendon's moment arm: with tension `T` (no friction) the tendon's
        generalized force is `-T dl/du` (virtual work)."""
        P = self._geometry(jnp.asarray(u, dtype=float))[3]
        return jnp.sum(jnp.linalg.norm(P[1:] - P[:-1], axis=-1), axis=0)

    def _state(self, u, phi):
        """Frames, tendon tensions and loads at the angles `u` (v, dof)."""
        nv, nt = self.num_vertebrae, self.num_tendons
        R, O, mids, P = self._geometry(u)
        chord = P[1:] - P[:-1]
        e = chord / jnp.linalg.norm(chord, axis=-1, keepdims=True)  # (v, tendons, 3)

        # Tensions chord by chord (eqs. 19-27).
        T = [self.applied_tensions(phi)]
        mus, sigmas = [], []
        for i in range(1, nv):
            n = R[i][:, 2]
            mu, sigma = friction_coefficient(e[i - 1], e[i], self.friction_coefficient, self.friction_decay)
            T.append(next_tension(T[-1], e[i - 1], e[i], n, mu, phi.friction_sign))
            mus.append(mu)
            sigmas.append(sigma)
        T = jnp.stack(T)  # (v, tendons)
        # Tendon forces on disks 1..v (eqs. 14-16): pulled towards both neighbours.
        pull_back = -T[:, :, None] * e
        pull_fwd = jnp.concatenate([T[1:, :, None] * e[1:], jnp.zeros((1, nt, 3), u.dtype)])
        f = pull_back + pull_fwd  # (v, tendons, 3) on disks 1..v
        g = self.gravity
        w_disk = (self.disk_masses - self.fluid_density * self.disk_volumes)[:, None] * g
        w_joint = (self.joint_masses - self.fluid_density * self.joint_volumes)[:, None] * g
        mus = jnp.stack(mus) if mus else jnp.zeros((0, nt), u.dtype)
        sigmas = jnp.stack(sigmas) if sigmas else jnp.zeros((0, nt), u.dtype)
        return dict(R=R, O=O, mids=mids, P=P, T=T, f=f, w_disk=w_disk, w_joint=w_joint, mus=mus, sigmas=sigmas)

    def generalized_forces(self, u, phi):
        """`Q (v, dof)` [N m]: the generalized force of all loads on each vertebra's
        angles (virtual work, or eq. 44's moments for `balance="seed"`)."""
        s = self._state(u, phi)
        R, O, mids, P, f = s["R"], s["O"], s["mids"], s["P"], s["f"]
        nv = self.num_vertebrae
        # Resultant of the loads on and beyond disk i, about O_i (distal first).
        F = [None] * (nv + 1)
        M = [None] * (nv + 1)
        for i in range(nv, 0, -1):
            Fi = jnp.sum(f[i - 1], axis=0) + s["w_disk"][i - 1]
            Mi = jnp.sum(jnp.cross(P[i] - O[i], f[i - 1]), axis=0)
            if i == nv:
                Fi = Fi + phi.tip_force
                Mi = Mi + phi.tip_moment
            else:
                wj = s["w_joint"][i]
                Fi = Fi + F[i + 1] + wj
                Mi = Mi + M[i + 1] + jnp.cross(O[i + 1] - O[i], F[i + 1]) + jnp.cross(mids[i] - O[i], wj)
            F[i], M[i] = Fi, Mi
        F = jnp.stack(F[1:])
        M = jnp.stack(M[1:])
        Rp = R[:-1]  # frame of each vertebra's proximal disk
        if self.balance == "seed":
            # eqs. 39-44: the moment about O_{i-1}, in frame i-1.
            Mb = M + jnp.cross(O[1:] - O[:-1], F) + jnp.cross(mids - O[:-1], s["w_joint"])
            Q = jnp.einsum("vji,vj->vi", Rp, Mb)
            return Q[:, : self.dof]

        def jacobians(uu, ll):
            dd, jw = arc_jacobians(uu, ll)
            # The joint's midpoint is the arc of half the angles and half the length.
            dm = 0.5 * arc_jacobians(uu * 0.5, ll * 0.5)[0]
            if uu.shape[0] == 3:
                dm = dm.at[:, 2].set(0.0)
            return dd, dm, jw

        dd, dm, jw = jax.vmap(jacobians)(u, self.lengths)
        RF = jnp.einsum("vji,vj->vi", Rp, F)
        RM = jnp.einsum("vji,vj->vi", Rp, M)
        RW = jnp.einsum("vji,vj->vi", Rp, s["w_joint"])
        return jnp.einsum("vik,vi->vk", dd, RF) + jnp.einsum("vik,vi->vk", jw, RM) + jnp.einsum("vik,vi->vk", dm, RW)

    def energy(self, u, phi):
        """Potential energy [J] of the frictionless robot at angles `u` (v, dof), with
        constant tensions and a tip *force* (a fixed-direction moment has no potential
        in 3D): elastic + tendon `sum F L` + weight - buoyancy - tip force work.
        `jax.grad` of it is the virtual-work generalized force balance `K u - Q`."""
        s = self._state(u, phi)
        K = self._stiffness()
        lengths = jnp.sum(jnp.linalg.norm(s["P"][1:] - s["P"][:-1], axis=-1), axis=0)
        V = 0.5 * jnp.sum(K * u * u) + jnp.sum(self.applied_tensions(phi) * lengths)
        V = V - jnp.sum(s["w_disk"] * s["O"][1:]) - jnp.sum(s["w_joint"] * s["mids"])
        return V - phi.tip_force @ s["O"][-1]

    def _scale(self):
        return jnp.mean(self.stiffness)

    def residual(self, v, phi):
        z, u = self._angles(v)
        Q = self.generalized_forces(u, phi)
        return ((self._stiffness() * z - Q) / self._scale()).reshape(-1)

    def initial_guess(self, phi):
        return jnp.zeros(self.num_vertebrae * self.dof, dtype=jnp.result_type(phi.tensions, float))

    def homotopy(self, phi, lam):
        return VertebraLoads(lam * phi.tensions, lam * phi.tip_force, lam * phi.tip_moment, phi.friction_sign)

    def check_actuation(self, phi):
        if not isinstance(phi, VertebraLoads):
            raise ValueError(f"VertebraRobot: the actuation is a VertebraLoads, got {type(phi)}.")
        if phi.tensions.shape != (self.num_tendons,):
            raise ValueError(
                f"VertebraRobot: tensions must have shape ({self.num_tendons},), got {phi.tensions.shape}."
            )
        t = runtime_check(phi.tensions, phi.tensions < 0, "tendon tensions must be >= 0 (a tendon cannot push)")
        return VertebraLoads(t, phi.tip_force, phi.tip_moment, phi.friction_sign)

    def outputs(self, v, phi):
        z, u = self._angles(v)
        s = self._state(u, phi)
        R, O = s["R"], s["O"]
        frames = jnp.zeros((self.num_vertebrae + 1, 4, 4), R.dtype)
        frames = frames.at[:, :3, :3].set(R).at[:, :3, 3].set(O).at[:, 3, 3].set(1.0)
        k = self.backbone_points
        fr = jnp.arange(1, k + 1) / k
        pts = jax.vmap(lambda uu, ll: jax.vmap(lambda q: arc_point(uu, ll, q))(fr))
        local = pts(u, self.lengths)  # (v, k, 3)
        back = O[:-1, None, :] + jnp.einsum("vij,vkj->vki", R[:-1], local)
        backbone = jnp.concatenate([O[:1], back.reshape(-1, 3)])
        ub = u[:, :2]
        tw = u[:, 2] if self.twist else jnp.zeros(self.num_vertebrae, u.dtype)
        t = self.applied_tensions(phi)
        lengths = self.tendon_lengths(u)
        return VertebraOutputs(
            tip_position=O[-1],
            tip_rotation=R[-1],
            disk_frames=frames,
            backbone=backbone,
            angles=ub,
            twist=tw,
            curvatures=jnp.stack([ub[:, 1], -ub[:, 0]], axis=1) / self.lengths[:, None],
            tensions=s["T"],
            tip_tendon_forces=s["f"][-1],
            friction_coefficients=s["mus"],
            wrap_angles=s["sigmas"],
            contact=jnp.abs(z[:, :2]) > self.limits,
            contact_moments=self.stiffness * (z[:, :2] - ub),
            applied_tensions=t,
            antagonistic_projected=jnp.any(t != phi.tensions),
            tendon_lengths=lengths,
            tendon_displacements=self.tendon_lengths(jnp.zeros_like(u)) - lengths,
        )
