"""A tendon-driven Cosserat rod robot as an equilibrium model, solved by shooting.

Unknowns `v`: the internal force and moment at the base, made dimensionless,
`(n(0) L^2 / EI, m(0) L / EI)` (EI and L of the first segment and the whole robot), so that
the unloaded robot is `v = 0` and every unknown is of order one.

The robot is integrated from the base, segment by segment (and, with discrete disk
gravity, disk by disk). At every *interface* (a disk, the end of a segment, a chain of
rigid segments, the tip) point loads change the internal wrench:

- each tendon that passes turns from its incoming tangent `t-` to its outgoing one `t+`
  and pushes on the structure with `tau (t+ - t-)` at its hole; a tendon that ends there
  pulls with `-tau t-` (its termination load, Rucker & Webster 2011);
- weights of disks, rigid segments and the tip body act at their centres of mass;

so that, going distally, `n+ = n- - sum F` and `m+ = m- - (p+ - p-) x n+ - sum x_k x F_k`.
The outgoing tangents depend on the strains after the interface, so the interface is a
small nonlinear problem in the outgoing wrench, solved by `interface_iterations` Newton
steps (two reach rounding: the tangents depend only weakly on the wrench).

The residual is the tip balance `n(L+) = F_tip`, `m(L+) = M_tip` after the tip interface,
divided by the force scale `sum tau + |F_tip| + |M_tip| / L + weight + EI / L^2` (L1 norms)
and by that times `L`.
"""

import dataclasses

import equinox as eqx
import jax
import jax.lax as lax
import jax.numpy as jnp
import diffrax as dfx
import numpy as np
from jaxtyping import Array, Float

from .._equilibrium import AbstractEquilibriumModel
from .._lie import identity_quat, quat_to_rot, solve_blocks, transform
from ._segment import FlexibleSegment, RigidSegment
from ._vector_field import rod_derivatives, rod_derivatives_components, tendon_tangents

_E3 = np.array([0.0, 0.0, 1.0])


class RK4(eqx.Module):
    """The classical fourth-order Runge-Kutta method, as a diffrax Butcher tableau."""

    tableau = dfx.ButcherTableau(
        c=np.array([0.5, 0.5, 1.0]),
        b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
        b_error=np.zeros(4),
        a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
    )


class RodLoads(eqx.Module):
    """Actuation and external loads of a rod robot.

    **Arguments:**

    - `tensions`: `(tendons,)` tendon tensions [N], positive pulling, >= 0.
    - `tip_force`: `(3,)` force at the tip [N], base frame, fixed direction.
    - `tip_moment`: `(3,)` moment at the tip [N m], base frame.
    """

    tensions: Float[Array, " tendons"] = eqx.field(converter=jnp.asarray)
    tip_force: Float[Array, "3"] = eqx.field(
        default_factory=lambda: jnp.zeros(3), converter=jnp.asarray
    )
    tip_moment: Float[Array, "3"] = eqx.field(
        default_factory=lambda: jnp.zeros(3), converter=jnp.asarray
    )


class RodOutputs(eqx.Module):
    """The shape of a rod robot at equilibrium (SI units, base frame).

    - `tip_position` (3,), `tip_rotation` (3, 3): the tip frame (after rigid segments).
    - `node_arclength` (nodes,): reference arc length of each backbone node [m].
    - `node_positions` (nodes, 3), `node_rotations` (nodes, 3, 3): the backbone at the
      integration grid (base first; every fixed step of every segment, and the ends of
      rigid segments).
    - `disk_frames` (disks, 4, 4): homogeneous frames of the base disk and of every disk.
    - `tendon_lengths` (tendons,): deformed path length of each tendon from the base to
      its termination [m]; `tendon_displacements`: reference minus deformed length
      (positive = pulled in).
    - `base_force`, `base_moment` (3,): internal force and moment of the backbone at the
      base [N, N m].
    - `base_tendon_tangents` (tendons, 3): unit tangents of the tendons leaving the base.
    """

    tip_position: Float[Array, "3"]
    tip_rotation: Float[Array, "3 3"]
    node_arclength: Float[Array, " nodes"]
    node_positions: Float[Array, "nodes 3"]
    node_rotations: Float[Array, "nodes 3 3"]
    disk_frames: Float[Array, "disks 4 4"]
    tendon_lengths: Float[Array, " tendons"]
    tendon_displacements: Float[Array, " tendons"]
    base_force: Float[Array, "3"]
    base_moment: Float[Array, "3"]
    base_tendon_tangents: Float[Array, "tendons 3"]


_WRAP_SMOOTHING = 1e-2  # rad


def _bend_angle(h0, h1, eps=_WRAP_SMOOTHING):
    """Angle [rad] between the tangents (local z axes) of the frames of quaternions `h0`
    and `h1`, smoothed at zero: `atan2(sqrt(|z0 x z1|^2 + eps^2), z0 . z1) - atan2(eps, 1)`,
    within `eps` of the true angle and differentiable everywhere (a straight robot
    included, where the true angle has a kink)."""
    z0 = quat_to_rot(h0)[:, 2]
    z1 = quat_to_rot(h1)[:, 2]
    c = jnp.cross(z0, z1)
    sin = jnp.sqrt(jnp.sum(c * c) + eps**2)
    return jnp.arctan2(sin, jnp.dot(z0, z1)) - np.arctan2(eps, 1.0)


def _unit(x, eps=1e-300):
    n = jnp.linalg.norm(x, axis=-1, keepdims=True)
    return x / jnp.maximum(n, eps), n[..., 0]


class TendonRobot(AbstractEquilibriumModel):
    """A tendon-driven continuum robot modelled as a Cosserat rod (Rucker & Webster 2011).

    **Arguments:**

    - `segments`: a tuple of `FlexibleSegment` and `RigidSegment`, base first; the first
      is flexible.
    - `termination`: for each tendon, the index in `segments` of the flexible segment at
      whose end it is fixed (static).
    - `gravity`: `(3,)` gravitational acceleration in the base frame [m/s^2].
    - `tip_mass` [kg], `tip_center_of_mass` (3,) [m, in the tip frame]: a rigid body at
      the tip (seed 001 eq. 24).
    - `disk_gravity`: `"discrete"` (disk weights as point loads, integrated piecewise) or
      `"averaged"` (smeared into the backbone's weight per length, seed 001 eq. 23).
    - `interface_iterations`: Newton steps on the balance at each interface (static).
    - `interface_derivative`: how the interfaces are differentiated (static):
      `"implicit"` (default), by the implicit function theorem at each interface's
      balance (one evaluation of the balance differentiated per interface), or
      `"iterations"`, through every Newton step and the Jacobian inside it. The values
      are the same; the derivatives agree to the balance's rounding (7e-16 relative on
      `tests/helpers.hybrid_robot`). Measured on rao2021 (2-core CPU, float64, both in
      one process): Newton's solves that iterate 1.16x faster (medians), the
      forward-mode `dw/dv` at a solution 1.07-1.11x, the reverse pass the same.
    - `pass_through_loads`: whether tendons passing an interface load it where their
      tangent turns (static; default True, which makes every solution satisfy global
      equilibrium). False is the convention of Rucker & Webster (2011) and of
      tdcr-modeling (only terminating tendons load an interface), whose solutions miss
      global equilibrium by tau |t+ - t-| per pass (about 1e-4 N at 5 N) and whose tips
      differ from ours by up to 0.53 mm on rao2021 when a tip force twists the rod (4 of
      the 12 tip-force cases of `benchmarks/bench_rod.py` above 0.1 mm).
    - `solver`: any explicit Runge-Kutta method with a diffrax `tableau` (e.g.
      `diffrax.Tsit5()`) taking the fixed steps (static; default classical `RK4()`,
      which is about twice as fast per step as Tsit5 under Newton's forward mode here).
    - `vector_field`: how the Rucker-Webster field is written (static): `"matrix"`
      (3 x 3 products, the fastest for one solve), `"components"` (explicit components,
      the fastest under `vmap`; see `rod_derivatives_components`), or `None` (default):
      the matrix form, except in batched solves (`solve_batch`, `sweep`, the command
      line), which take `for_batches()`, the component form. Measured on rao2021 (2-core
      CPU, float64): the residual of a batch of 256 under `vmap` 83 -> 23 us per
      element, of one solve 315 -> 551 us. The forms agree to rounding.
    - `max_tension`: `(tendons,)` upper end of each tendon's tension range [N], used by
      workspace sampling; not a constraint of the equilibrium.
    """

    segments: tuple
    termination: tuple[int, ...] = eqx.field(static=True)
    gravity: Float[Array, "3"] = eqx.field(
        default_factory=lambda: jnp.zeros(3), converter=jnp.asarray
    )
    tip_mass: Float[Array, ""] = eqx.field(default=0.0, converter=jnp.asarray)
    tip_center_of_mass: Float[Array, "3"] = eqx.field(
        default_factory=lambda: jnp.zeros(3), converter=jnp.asarray
    )
    max_tension: Float[Array, " tendons"] | None = eqx.field(default=None)
    disk_gravity: str = eqx.field(default="discrete", static=True)
    solver: eqx.Module = eqx.field(default_factory=RK4, static=True)
    interface_iterations: int = eqx.field(default=2, static=True)
    interface_derivative: str = eqx.field(default="implicit", static=True)
    pass_through_loads: bool = eqx.field(default=True, static=True)
    vector_field: str | None = eqx.field(default=None, static=True)

    def __check_init__(self):
        segs = self.segments
        if not isinstance(segs, tuple) or len(segs) == 0:
            raise ValueError("TendonRobot.segments must be a non-empty tuple of segments.")
        if not isinstance(segs[0], FlexibleSegment):
            raise ValueError("TendonRobot.segments[0] must be a FlexibleSegment.")
        for j, seg in enumerate(segs):
            if not isinstance(seg, (FlexibleSegment, RigidSegment)):
                raise ValueError(
                    f"TendonRobot.segments[{j}] is a {type(seg).__name__}; expected "
                    "FlexibleSegment or RigidSegment."
                )
        flex = [s for s in segs if isinstance(s, FlexibleSegment)]
        counts = {s.routing.num_tendons for s in flex}
        if len(counts) != 1:
            raise ValueError(
                "Every FlexibleSegment.routing must give offsets for all tendons of the "
                f"robot; got tendon counts {sorted(counts)}."
            )
        (num,) = counts
        if len(self.termination) != num:
            raise ValueError(
                f"TendonRobot.termination has {len(self.termination)} entries for {num} tendons."
            )
        for i, j in enumerate(self.termination):
            if not (0 <= j < len(segs)) or not isinstance(segs[j], FlexibleSegment):
                raise ValueError(
                    f"TendonRobot.termination[{i}] = {j} is not the index of a FlexibleSegment."
                )
        if self.vector_field not in (None, "matrix", "components"):
            raise ValueError(
                "TendonRobot.vector_field must be None, 'matrix' or 'components', got "
                f"{self.vector_field!r}."
            )
        if self.interface_derivative not in ("implicit", "iterations"):
            raise ValueError(
                "TendonRobot.interface_derivative must be 'implicit' or 'iterations', got "
                f"{self.interface_derivative!r}."
            )
        if not isinstance(self.interface_iterations, int) or self.interface_iterations < 0:
            raise ValueError(
                "TendonRobot.interface_iterations must be a non-negative int, got "
                f"{self.interface_iterations!r}."
            )
        if self.disk_gravity not in ("discrete", "averaged"):
            raise ValueError(
                f"TendonRobot.disk_gravity must be 'discrete' or 'averaged', got {self.disk_gravity!r}."
            )
        if self.gravity.shape != (3,):
            raise ValueError(f"TendonRobot.gravity must have shape (3,), got {self.gravity.shape}.")
        if self.tip_center_of_mass.shape != (3,):
            raise ValueError("TendonRobot.tip_center_of_mass must have shape (3,).")

    def for_batches(self) -> "TendonRobot":
        """This robot with the vector field that is faster under `vmap` (the shared
        layer's hook for batched solves; same equations, results equal to rounding):
        the component form, unless `vector_field` was chosen explicitly."""
        if self.vector_field is not None:
            return self
        return dataclasses.replace(self, vector_field="components")

    # ---- structure -------------------------------------------------------------------

    @property
    def num_tendons(self) -> int:
        return self.segments[0].routing.num_tendons

    @property
    def num_disks(self) -> int:
        """Disks including the base disk."""
        return 1 + sum(s.num_disks for s in self.segments if isinstance(s, FlexibleSegment))

    @property
    def length(self):
        return sum(s.length for s in self.segments)

    def _active(self, j):
        """Mask of tendons present in segment `j` (static)."""
        return jnp.array([float(j <= t) for t in self.termination])

    def _scales(self, loads):
        first = self.segments[0]
        length = self.length
        ei = first.k_bt[0]
        f_unknown = ei / length**2
        weight = jnp.abs(self.tip_mass)
        for seg in self.segments:
            if isinstance(seg, FlexibleSegment):
                weight = weight + seg.density * seg.area * seg.length + seg.num_disks * seg.disk_mass
            else:
                weight = weight + seg.mass
        # L1 norms here: smooth enough for a scale, and differentiable at zero load.
        weight = weight * jnp.sum(jnp.abs(self.gravity))
        f_res = (
            f_unknown
            + jnp.sum(jnp.abs(loads.tensions))
            + jnp.sum(jnp.abs(loads.tip_force))
            + jnp.sum(jnp.abs(loads.tip_moment)) / length
            + weight
        )
        return f_unknown, length, f_res

    # ---- the equilibrium-model interface -----------------------------------------------

    def initial_guess(self, phi):
        """The base wrench that balances the loads on the *undeformed* robot: tendons
        along the backbone (n = F_tip - sum tau e3, m = M_tip + L e3 x F_tip -
        sum tau r_i x e3). Exact for one straight tendon without shear; the unloaded
        robot gives 0."""
        dtype = jnp.result_type(float)
        f_unknown, length, _ = self._scales(phi)
        e3 = _E3.astype(dtype)
        r0 = self.segments[0].routing.offsets(jnp.zeros((), dtype))
        tau = phi.tensions
        n0 = phi.tip_force - jnp.sum(tau) * e3
        m0 = (
            phi.tip_moment
            + jnp.cross(length * e3, phi.tip_force)
            - jnp.sum(tau[:, None] * jnp.cross(r0, e3), axis=0)
        )
        return jnp.concatenate([n0 / f_unknown, m0 / (f_unknown * length)])

    def continuation_start(self, phi: RodLoads) -> RodLoads:
        """The same tendon tensions without the tip force and moment (the shared
        layer's hook for `solve(..., continuation_start="model")` and for
        `solve_batch`'s re-solves). Without gravity, distributed or tip-body loads and
        with straight routing, `initial_guess` solves it exactly; from that shape the tip
        load is added. On rao2021, 32 Broyden steps from it reached all 81 of 2560 mixed
        cases that the batched direct pass missed; on a robot with weight, where that
        guess is only approximate, it has also cost more than it saved (see the README,
        "Re-solves from the tendon-only shape")."""
        return RodLoads(phi.tensions, jnp.zeros_like(phi.tip_force), jnp.zeros_like(phi.tip_moment))

    def check_actuation(self, phi: RodLoads) -> RodLoads:
        num = self.num_tendons
        if phi.tensions.shape != (num,):
            raise ValueError(
                f"RodLoads.tensions must have shape ({num},) for this robot, got "
                f"{phi.tensions.shape}."
            )
        for name in ("tip_force", "tip_moment"):
            if getattr(phi, name).shape != (3,):
                raise ValueError(f"RodLoads.{name} must have shape (3,), got {getattr(phi, name).shape}.")
        tensions = eqx.error_if(
            phi.tensions, ~jnp.all(jnp.isfinite(phi.tensions)), "RodLoads.tensions must be finite."
        )
        tensions = eqx.error_if(
            tensions,
            jnp.any(tensions < 0),
            "RodLoads.tensions must be >= 0: a tendon can pull, not push.",
        )
        # Parameters may be traced (under grad or vmap over robots): check them here too,
        # attached to the tensions so that the check is part of the computation.
        for j, seg in enumerate(self.segments):
            if isinstance(seg, FlexibleSegment):
                bad = ~(
                    (seg.length > 0)
                    & (seg.youngs_modulus > 0)
                    & (seg.shear_modulus > 0)
                    & (seg.outer_radius > seg.inner_radius)
                    & (seg.inner_radius >= 0)
                )
            else:
                bad = ~(seg.length > 0)
            tensions = eqx.error_if(
                tensions,
                bad,
                f"TendonRobot.segments[{j}]: length, moduli and radii must be positive "
                "(and inner_radius < outer_radius).",
            )
        tip_force = eqx.error_if(
            phi.tip_force, ~jnp.all(jnp.isfinite(phi.tip_force)), "RodLoads.tip_force must be finite."
        )
        tip_moment = eqx.error_if(
            phi.tip_moment,
            ~jnp.all(jnp.isfinite(phi.tip_moment)),
            "RodLoads.tip_moment must be finite.",
        )
        return RodLoads(tensions, tip_force, tip_moment)

    def residual(self, v, phi):
        tip, _ = self._shoot(v, phi, record=False)
        return tip

    def outputs(self, v, phi):
        _, out = self._shoot(v, phi, record=True)
        return out

    def residual_and_outputs(self, v, phi):
        # One integration gives both (the shared layer's one-reverse-pass gradients).
        return self._shoot(v, phi, record=True)

    # ---- shooting ----------------------------------------------------------------------

    def _integrate(self, seg, s0, y, tensions, present, f_dist, length, num_steps, record):
        """Integrate `seg` over local arc length `[s0, s0 + length]` in `num_steps` fixed
        Runge-Kutta steps. Also integrates the deformed and reference path lengths of the
        tendons `present` in the segment."""

        def field(sigma, state, flag):
            p, h, strain, u, _, _ = state
            s = s0 + sigma * length
            if self.vector_field == "components":
                dp, dh, dv, du, q = rod_derivatives_components(
                    seg, s, p, h, strain, u, tensions, f_dist, flag
                )
            else:
                dp, dh, dv, du, q = rod_derivatives(seg, s, p, h, strain, u, tensions, f_dist)
            if not record:
                # Path lengths are outputs only; the residual needs none of them.
                zero = jnp.zeros_like(state[4])
                return tuple(length * x for x in (dp, dh, dv, du)) + (zero, zero)
            r, dr, _ = seg.routing.derivatives(s)
            q0 = tendon_tangents(_E3.astype(strain.dtype), seg.precurvature, r, dr)
            dl = present * jnp.linalg.norm(q, axis=-1)
            dl0 = present * jnp.linalg.norm(q0, axis=-1)
            return tuple(length * x for x in (dp, dh, dv, du, dl, dl0))

        # Fixed steps of the Butcher tableau of a diffrax explicit Runge-Kutta method
        # (classical RK4 by default) inside our own `lax.scan`. Newton differentiates this
        # integration in forward mode and the implicit function theorem transposes that
        # JVP (reverse mode); a scan supports both natively. Measured on rao2021 (2 cores,
        # float64): `diffeqsolve` with DirectAdjoint took 126 ms per solve and 53 s to
        # compile; diffrax's own `step` in a scan (its stage loop must be
        # `scan_kind="bounded"` to transpose) 78 ms and 18 s; this, below.
        #
        # The stages are a `lax.scan` of their own (one field in the loop body, the stage
        # derivatives stacked in the carry), and each field evaluation is a
        # `jax.checkpoint`: reverse mode stores the stage's input and recomputes the
        # field's intermediates inside the backward loop instead of stacking each of them
        # across all stages and steps. Measured on rao2021 (2-core CPU, float64) by
        # `benchmarks/bench_integration.py` against the stages written out without a
        # checkpoint (and interfaces differentiated through their iterations): the
        # reverse pass through residual and outputs at a solution 9.05 -> 3.84 ms, the
        # gradient of a solve 8.75 -> 5.88 ms, the first call of a solve 23.6 -> 11.4 s
        # and of its gradient 55.9 -> 22.3 s (medians); batched residuals (256 under
        # `vmap`, component form) the same 33 us per element. The checkpoint does nothing
        # in forward mode.
        tableau = self.solver.tableau
        b = [float(x) for x in tableau.b_sol]
        # Stages that feed neither the solution nor a later stage (the error-estimate
        # stage of FSAL methods) are skipped.
        num_stages = max(i for i, bi in enumerate(b) if bi != 0.0) + 1
        a = np.zeros((num_stages, num_stages))
        for i, row in enumerate(tableau.a_lower[: num_stages - 1]):
            a[i + 1, : len(row)] = np.asarray(row, dtype=float)[:num_stages]
        c = np.concatenate([[0.0], np.asarray(tableau.c, dtype=float)])[:num_stages]
        dtype = y[0].dtype
        a, b, c = (jnp.asarray(x, dtype) for x in (a, np.asarray(b[:num_stages]), c))
        dt = 1.0 / num_steps
        field_remat = jax.checkpoint(field)

        def combine(y, weights, ks):
            return jax.tree_util.tree_map(lambda y0, kk: y0 + dt * jnp.tensordot(weights, kk, axes=(0, 0)), y, ks)

        def step(y, k):
            t0 = k * dt
            # Always true, and never batched (the step counter): see `_materialize`.
            flag = k >= 0

            def stage(ks, i):
                k_i = field_remat(t0 + c[i] * dt, combine(y, a[i], ks), flag)
                return jax.tree_util.tree_map(lambda kk, x: kk.at[i].set(x), ks, k_i), None

            ks = jax.tree_util.tree_map(lambda x: jnp.zeros((num_stages,) + x.shape, x.dtype), y)
            ks, _ = lax.scan(stage, ks, jnp.arange(num_stages))
            y = combine(y, b, ks)
            return y, (y if record else None)

        last, ys = lax.scan(step, y, jnp.arange(num_steps, dtype=dtype))
        p, h, strain, u, lt, l0 = last
        # Re-normalise the quaternion at every piece end.
        last = (p, h / jnp.linalg.norm(h), strain, u, lt, l0)
        return last, (ys if record else None)

    def _interface(
        self, y, seg_a, s_a, tens_before, tens_after, after, rigid, seg_b, s_b, tip_loads, weight
    ):
        """Apply the point loads at an interface after segment `seg_a` (at its local arc
        length `s_a`), through the rigid segments `rigid` (possibly none), into `seg_b`
        at its local arc length `s_b` (or the tip if `seg_b is None`). Returns the new state, or the tip residual
        wrench `(n+ - F_tip, m+ - M_tip)` in world coordinates if at the tip.

        `tens_before`/`tens_after`: every tendon's tension just before and just after the
        interface [N] (zero where a tendon is absent; a drop is the load of a termination,
        or of friction at the interface); `after`: mask of the tendons present after it;
        `weight`: a point force at the backbone (a disk's weight) [N].
        """
        p, h, strain, u, lt, l0 = y  # strain = v - e3
        dtype = strain.dtype
        e3 = _E3.astype(dtype)
        R = quat_to_rot(h)
        n_minus = R @ (seg_a.k_se * strain)
        m_minus = R @ (seg_a.k_bt * (u - seg_a.precurvature))
        r_a, dr_a, _ = seg_a.routing.derivatives(s_a)
        t_minus, _ = _unit((R @ tendon_tangents(e3 + strain, u, r_a, dr_a).T).T)
        x_a = (R @ r_a.T).T

        # Rigid chain: straight along the local z axis, frames unrotated.
        length = jnp.zeros((), dtype)
        force = weight  # sum of point forces
        moment = jnp.zeros(3, dtype)  # sum of their moments about p
        g = self.gravity.astype(dtype)
        for rs in rigid:
            w = rs.mass * g
            c = R @ (rs.center_of_mass + length * e3)
            force = force + w
            moment = moment + jnp.cross(c, w)
            length = length + rs.length
        dp = R @ (length * e3)
        if seg_b is None:
            w = self.tip_mass * g
            c = dp + R @ self.tip_center_of_mass
            force = force + w + tip_loads[0]
            moment = moment + jnp.cross(c, w) + tip_loads[1] + jnp.cross(dp, tip_loads[0])
            r_b = r_a
            dr_b = jnp.zeros_like(r_a)
        else:
            r_b, dr_b, _ = seg_b.routing.derivatives(jnp.asarray(s_b, dtype))
        x_b = dp + (R @ r_b.T).T
        # Direction of each tendon through the rigid chain (zero if the chain has no
        # length and the holes coincide, where its terms cancel). The double `where`
        # keeps the derivative of the norm finite at zero.
        d = x_b - x_a
        sq = jnp.sum(d * d, axis=-1)
        nonzero = sq > 0
        root = jnp.sqrt(jnp.where(nonzero, sq, 1.0))
        chain = jnp.where(nonzero, root, 0.0)
        e = jnp.where(nonzero[:, None], d / root[:, None], 0.0)
        chain_length = jnp.where(after > 0, chain, 0.0)
        if self.pass_through_loads:
            pass_through = tens_after
            f_a = pass_through[:, None] * e - tens_before[:, None] * t_minus
        else:
            # The convention of Rucker & Webster (2011) and tdcr-modeling: only tendons
            # that end here (or lose tension here) load the interface.
            pass_through = jnp.zeros_like(tens_after)
            f_a = -(tens_before - tens_after)[:, None] * t_minus
        force = force + jnp.sum(f_a, axis=0)
        moment = moment + jnp.sum(jnp.cross(x_a, f_a), axis=0)

        def wrench_after(t_plus):
            f_b = pass_through[:, None] * (t_plus - e)
            n_plus = n_minus - force - jnp.sum(f_b, axis=0)
            m_plus = (
                m_minus
                - moment
                - jnp.sum(jnp.cross(x_b, f_b), axis=0)
                - jnp.cross(dp, n_plus)
            )
            return n_plus, m_plus

        if seg_b is None:
            n_plus, m_plus = wrench_after(jnp.zeros_like(t_minus))
            return n_plus, m_plus

        def strains(z):
            v_b = R.T @ z[:3] / seg_b.k_se
            u_b = seg_b.precurvature + R.T @ z[3:] / seg_b.k_bt
            return v_b, u_b

        def wrench_map(z):
            v_b, u_b = strains(z)
            t_plus, _ = _unit((R @ tendon_tangents(e3 + v_b, u_b, r_b, dr_b).T).T)
            return jnp.concatenate(wrench_after(t_plus))

        # z = wrench_map(z) is the interface balance. One fixed-point sweep from the
        # incoming tangents, then Newton steps (the map is nearly constant, so two steps
        # reach rounding; plain sweeps contract only by about 0.1 each).
        z = wrench_map(jnp.concatenate(wrench_after(t_minus)))
        eye = jnp.eye(6, dtype=dtype)

        def newton_step(z, m):
            g = z - wrench_map(z)
            dz1, dz2 = solve_blocks(m[:3, :3], m[:3, 3:], m[3:, :3], m[3:, 3:], g[:3], g[3:])
            return z - jnp.concatenate([dz1, dz2])

        if self.interface_derivative == "implicit" and self.interface_iterations > 0:
            # The same iterates, but the derivative of the balance's root by the
            # implicit function theorem: the earlier iterates and the matrix of the last
            # step carry none, so the last step `z - M^-1 (z - f(z; x))` has the tangent
            # `M^-1 df/dx dx` (M = I - df/dz at the previous iterate, which is the root to
            # rounding). Forward and reverse mode then differentiate one evaluation of
            # `f`, not the Jacobians (`jacfwd`) inside each Newton step.
            z = lax.stop_gradient(z)
            for _ in range(self.interface_iterations - 1):
                z = lax.stop_gradient(newton_step(z, eye - jax.jacfwd(wrench_map)(z)))
            z = newton_step(z, lax.stop_gradient(eye - jax.jacfwd(wrench_map)(z)))
        else:
            for _ in range(self.interface_iterations):
                z = newton_step(z, eye - jax.jacfwd(wrench_map)(z))
        v_b, u_b = strains(z)
        y_new = (p + dp, h, v_b, u_b, lt + chain_length, l0 + chain_length)
        return y_new

    def _shoot(self, v0, phi, record, wrap_friction=None):
        """Integrate from the base wrench unknowns `v0` to the tip; returns the scaled
        tip residual and (if `record`) the `RodOutputs`.

        `wrap_friction` (tendons,) or None: signed capstan exponents `c` per radian of
        bending inside the robot. A tendon's tension in a flexible segment is then its
        tension at the base (`phi.tensions`) times `exp(-c theta)`, `theta` the bend angle
        of the flexible segments before it (the angle between the tangents at each one's
        ends, summed; smoothed over `_WRAP_SMOOTHING` at zero, see `_bend_angle`): the friction at the disks,
        lumped at each segment's end, where the tension drop loads the backbone as a
        partial termination does. `c > 0` while pulling (less tension reaches the distal
        segments), `c < 0` while releasing."""
        dtype = jnp.result_type(v0.dtype, float)
        f_unknown, length_total, f_res = self._scales(phi)
        first = self.segments[0]
        n0 = v0[:3] * f_unknown
        m0 = v0[3:] * f_unknown * length_total
        e3 = _E3.astype(dtype)
        num = self.num_tendons
        zeros_t = jnp.zeros(num, dtype)
        y = (
            jnp.zeros(3, dtype),
            identity_quat(dtype),
            n0 / first.k_se,
            first.precurvature + m0 / first.k_bt,
            zeros_t,
            zeros_t,
        )
        r0, dr0, _ = first.routing.derivatives(jnp.zeros((), dtype))
        base_tangents, _ = _unit(tendon_tangents(e3 + y[2], y[3], r0, dr0))
        g = self.gravity.astype(dtype)
        tensions = phi.tensions
        tip_loads = (phi.tip_force, phi.tip_moment)

        nodes_s, nodes_p, nodes_h, disks = [jnp.zeros(1, dtype)], [y[0][None]], [y[1][None]], [
            (y[0], y[1])
        ]
        s_offset = jnp.zeros((), dtype)
        wrap = jnp.zeros((), dtype)  # bend angle of the flexible segments so far [rad]
        segs = self.segments
        j = 0
        tip = None
        while j < len(segs):
            seg = segs[j]
            before = self._active(j)
            tens = tensions * before
            if wrap_friction is not None:
                tens = tens * jnp.exp(-wrap_friction * wrap)
                h_start = y[1]
            # Next flexible segment and the rigid ones in between.
            k = j + 1
            rigid = []
            while k < len(segs) and isinstance(segs[k], RigidSegment):
                rigid.append(segs[k])
                k += 1
            seg_b = segs[k] if k < len(segs) else None
            after = self._active(k) if seg_b is not None else jnp.zeros(num)

            line_weight = seg.density * seg.area
            disk_weight = seg.disk_mass
            if self.disk_gravity == "averaged":
                line_weight = line_weight + seg.num_disks * seg.disk_mass / seg.length
                disk_weight = jnp.zeros_like(disk_weight)
            f_dist = line_weight * g

            if self.disk_gravity == "averaged":
                y, ys = self._integrate(
                    seg, 0.0, y, tens, before, f_dist, seg.length, seg.num_steps, record
                )
            else:

                def piece(y, i, seg=seg, tens=tens, before=before, f_dist=f_dist, w=disk_weight):
                    h_len = seg.length / seg.num_disks
                    y, ys = self._integrate(
                        seg, i * h_len, y, tens, before, f_dist, h_len, seg.steps_per_disk, record
                    )
                    # The disk at the end of this piece: its weight, tendons pass through.
                    y = self._interface(
                        y, seg, (i + 1) * h_len, tens, tens, before, (), seg, (i + 1) * h_len, None, w * g
                    )
                    return y, ys

                y, ys = lax.scan(piece, y, jnp.arange(seg.num_disks, dtype=dtype))
                if record:
                    ys = jax.tree_util.tree_map(lambda x: x.reshape((-1,) + x.shape[2:]), ys)

            if record:
                steps = jnp.arange(1, seg.num_steps + 1, dtype=dtype)
                nodes_s.append(s_offset + seg.length * steps / seg.num_steps)
                nodes_p.append(ys[0])
                nodes_h.append(ys[1])
                idx = jnp.arange(1, seg.num_disks + 1) * seg.steps_per_disk - 1
                disks.append((ys[0][idx], ys[1][idx]))
            s_offset = s_offset + seg.length
            tens_after = tensions * after
            if wrap_friction is not None:
                # Capstan friction inside the robot, lumped at the segment's end: the
                # tendons leave it with exp(-c theta_j) of the tension they entered with,
                # theta_j its bend angle.
                wrap = wrap + _bend_angle(h_start, y[1])
                tens_after = tens_after * jnp.exp(-wrap_friction * wrap)
            res = self._interface(
                y, seg, seg.length, tens, tens_after, after, rigid, seg_b, 0.0, tip_loads,
                jnp.zeros(3, dtype),
            )
            chain = sum((rs.length for rs in rigid), jnp.zeros((), dtype))
            if seg_b is None:
                tip = res
            else:
                y = res
                if record and rigid:
                    s_offset = s_offset + chain
                    nodes_s.append(s_offset[None])
                    nodes_p.append(y[0][None])
                    nodes_h.append(y[1][None])
            j = k

        n_tip, m_tip = tip
        residual = jnp.concatenate([n_tip / f_res, m_tip / (f_res * length_total)])
        if not record:
            return residual, None
        R_tip = quat_to_rot(y[1])
        p_tip = y[0] + R_tip @ (chain * e3)
        node_s = jnp.concatenate(nodes_s)
        node_p = jnp.concatenate(nodes_p)
        node_R = quat_to_rot(jnp.concatenate(nodes_h))
        if rigid:
            node_s = jnp.concatenate([node_s, (s_offset + chain)[None]])
            node_p = jnp.concatenate([node_p, p_tip[None]])
            node_R = jnp.concatenate([node_R, R_tip[None]])
        disk_p = jnp.concatenate([jnp.atleast_2d(d[0]) for d in disks])
        disk_R = quat_to_rot(jnp.concatenate([jnp.atleast_2d(d[1]) for d in disks]))
        out = RodOutputs(
            tip_position=p_tip,
            tip_rotation=R_tip,
            node_arclength=node_s,
            node_positions=node_p,
            node_rotations=node_R,
            disk_frames=transform(disk_R, disk_p),
            tendon_lengths=y[4],
            tendon_displacements=y[5] - y[4],
            base_force=n0,
            base_moment=m0,
            base_tendon_tangents=base_tangents,
        )
        return residual, out
