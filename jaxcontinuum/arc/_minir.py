"""MINIR-II (seed 002) as an equilibrium model of the shared layer.

Unknowns `v`: the arc-angle vector `alpha_k = S_k (kappa_x, kappa_y)` [rad] of every
segment, `(3 * 2,)`; actuation `phi`: the 12 tendon displacements [m] (segment by
segment from the base; within a segment the tendons at 0, 90, 180, 270 deg; positive =
pulled). The residual is the law of cosines (eqs. 1-2, `_routing.py`) for the taut tendon
of each antagonistic pair, so `jaxcontinuum.solve` finds the arc by Newton and gives its
derivatives by the implicit function theorem.

Which tendon of a pair is taut. A displacement-controlled tendon is inextensible but may
go slack. With `Delta_+`, `Delta_-` the displacements of the pair at 0/180 deg (and
likewise 90/270 deg), the available lengths are `l_0 - Delta_+-` and the path lengths
`l(+alpha_x)`, `l(-alpha_x)` (decreasing in the arc angle towards the tendon). The spring
backbone takes the least bent arc that stretches no tendon, which is:

- `Delta_+ >= Delta_-`, `Delta_+ >= 0`: the `+` tendon is taut, `l(alpha_x) = l_0 - Delta_+`;
- `Delta_- > Delta_+`, `Delta_- >= 0`: the `-` tendon is taut, `l(-alpha_x) = l_0 - Delta_-`;
- both `< 0` (released): straight, `alpha_x = 0`.

At zero displacement the robot is at a kink (pulling bends it, releasing does not): the
derivatives there are those of pulling the tendon at 0 (90) deg.

The other tendon must then be long enough: its *slack* `(l_0 - Delta) - l` [m] is in the
outputs, and `feasible` is false where a tendon would be stretched (e.g. both tendons of
a pair pulled): tendon lengths no arc can produce. A pull beyond the largest shortening
the chord allows has no arc at all: the solve then fails with
`RESULTS.continuation_failed`.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from .._checks import concrete
from .._model import AbstractEquilibriumModel
from ._cc import arc_transform, compose
from ._poe import segment_joints, segment_transforms, tip_generalized_forces
from ._routing import chord_length, straight_chord_length, tendon_displacements

# A tendon counts as stretched (infeasible) beyond this [m]; the solve's tolerance puts
# the taut tendon's length within ~1e-11 m.
SLACK_TOL = 1e-9

TENDON_ANGLES = (0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi)


def spring_flexural_rigidity(length, youngs_modulus, second_moment, poisson, coil_radius, coils):
    """Wahl's flexural rigidity of a helical spring (seed 002, section V, ref. [34]):
    `beta = 2 S E I G / (pi n R (2 G + E))` [N m^2], `G = E / (2 (1 + nu))`; `S` spring
    length [m], `E` [Pa], `I` wire second moment [m^4], `R` mean coil radius [m], `n`
    number of coils."""
    G = youngs_modulus / (2.0 * (1.0 + poisson))
    return (
        2.0 * length * youngs_modulus * second_moment * G / (np.pi * coils * coil_radius * (2.0 * G + youngs_modulus))
    )


class MinirOutputs(eqx.Module):
    """The shape of MINIR-II (SI units, base frame: origin at the centre of disk 1, z
    along the straight backbone).

    - `tip_position` (3,) [m], `tip_rotation` (3, 3): the frame of disk 4.
    - `disk_frames` (4, 4, 4): frames of disks 1-4 (disk a of the base segment first).
    - `arc_angles` (3, 2) [rad]: `alpha_k = S_k (kappa_x, kappa_y)`.
    - `bending_angles` (3,) [rad]: the seed's `theta = S kappa / 2` (half the arc angle).
    - `bending_planes` (3,) [rad]: the seed's `delta` (0 for a straight segment).
    - `joints` (3, 3): `(theta_1 [rad], theta_2 [rad], d_3 [m])` per segment (eqs. 5-7).
    - `tendon_slack` (3, 4) [m]: available minus path length of every tendon (>= 0).
    - `feasible` (): no tendon stretched beyond `SLACK_TOL` and no segment bent beyond
      the model's `max_arc_angle`.
    """

    tip_position: Float[Array, "3"]
    tip_rotation: Float[Array, "3 3"]
    disk_frames: Float[Array, "4 4 4"]
    arc_angles: Float[Array, "3 2"]
    bending_angles: Float[Array, "3"]
    bending_planes: Float[Array, "3"]
    joints: Float[Array, "3 3"]
    tendon_slack: Float[Array, "3 4"]
    feasible: Bool[Array, ""]


class MinirII(AbstractEquilibriumModel):
    """MINIR-II: segments of constant arc length bent by centrally routed tendons.

    **Arguments:**

    - `lengths`: `(segments,)` arc lengths `S` [m].
    - `r1`, `r2`: radii [m] of the tendon holes on disk a (where a tendon branches out
      of the central axis) and on disk b (where it ends), eqs. 1-2.
    - `flexural_rigidity`: `(segments,)` `beta` [N m^2] (section V).
    - `max_arc_angle`: largest arc angle `2 theta` [rad] of a segment (default pi: disk b
      turned by 180 deg). Eqs. 1-2 have roots beyond it (the segment curling into a
      circle, until the chord reaches `|r1 - r2|`); such solutions are flagged not
      `feasible`.
    - `kinematics`: `"poe"` (the seed's product of exponentials, eq. 8) or `"arc"`
      (the CC rotation of each segment; same disk positions).
    """

    lengths: Float[Array, " segments"] = eqx.field(converter=jnp.asarray)
    r1: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    r2: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    flexural_rigidity: Float[Array, " segments"] = eqx.field(converter=jnp.asarray)
    max_arc_angle: Float[Array, ""] = eqx.field(converter=jnp.asarray, default=np.pi)
    kinematics: str = eqx.field(static=True, default="poe")

    def __check_init__(self):
        if self.kinematics not in ("poe", "arc"):
            raise ValueError(f"kinematics must be 'poe' or 'arc', got {self.kinematics!r}.")
        if self.lengths.ndim != 1 or self.flexural_rigidity.shape != self.lengths.shape:
            raise ValueError(
                "lengths and flexural_rigidity must both have shape (segments,); got "
                f"{self.lengths.shape} and {self.flexural_rigidity.shape}."
            )
        lengths, r1, r2 = concrete(self.lengths, float), concrete(self.r1, float), concrete(self.r2, float)
        if lengths is not None and not np.all(lengths > 0):
            raise ValueError(f"Segment lengths must be > 0 m, got {lengths}.")
        for name, r in (("r1", r1), ("r2", r2)):
            if r is not None and not (r >= 0):
                raise ValueError(f"{name} must be >= 0 m, got {r}.")

    @property
    def num_segments(self) -> int:
        return self.lengths.shape[0]

    @property
    def num_tendons(self) -> int:
        return 4 * self.num_segments

    def check_actuation(self, phi):
        phi = jnp.asarray(phi)
        if phi.shape != (self.num_tendons,):
            raise ValueError(
                f"MINIR-II takes {self.num_tendons} tendon displacements [m] (segment by "
                f"segment from the base, tendons at 0, 90, 180, 270 deg); got shape {phi.shape}."
            )
        return phi

    def initial_guess(self, phi):
        return jnp.zeros(2 * self.num_segments, dtype=jnp.result_type(phi, float))

    def residual(self, v, phi):
        alpha = v.reshape(-1, 2)
        d = jnp.asarray(phi).reshape(-1, 4)
        S = self.lengths[:, None]
        l0 = straight_chord_length(S, self.r1, self.r2)
        plus = d[:, 0:2]  # tendons at 0 and 90 deg
        minus = d[:, 2:4]  # at 180 and 270 deg
        pos = plus >= minus
        # Not `maximum`: at a tie its derivative is split half and half between the two.
        active = jnp.where(pos, plus, minus)
        sign = jnp.where(pos, 1.0, -1.0)
        # Scaled by r1 + r2, the slope of the chord in alpha at 0: an O(1) Jacobian.
        w_taut = (chord_length(sign * alpha, S, self.r1, self.r2) - (l0 - active)) / (self.r1 + self.r2)
        # `>= 0`: a tendon at exactly zero displacement is (just) taut, so derivatives at
        # the straight robot are those of pulling it (one-sided: releasing does nothing).
        return jnp.where(active >= 0, w_taut, alpha).reshape(-1)

    def frames(self, alpha: Float[Array, "segments 2"]) -> Float[Array, "disks 4 4"]:
        """Disk frames from the arc angles, by the model's `kinematics`."""
        if self.kinematics == "poe":
            # Eq. 16 in closed form (equal to `poe_frames`, the product of exponentials).
            return segment_transforms(self.joints(alpha))
        u = jnp.stack([-alpha[:, 1], alpha[:, 0]], axis=1) / self.lengths[:, None]
        return compose(u, self.lengths)

    def joints(self, alpha: Float[Array, "segments 2"]) -> Float[Array, "segments 3"]:
        """`(theta_1, theta_2, d_3)` of every segment (eqs. 5-7)."""
        return jax.vmap(segment_joints)(alpha, self.lengths)

    def outputs(self, v, phi) -> MinirOutputs:
        alpha = v.reshape(-1, 2)
        frames = self.frames(alpha)
        need = tendon_displacements(alpha, self.lengths, self.r1, self.r2)
        slack = need - jnp.asarray(phi).reshape(-1, 4)
        return MinirOutputs(
            tip_position=frames[-1, :3, 3],
            tip_rotation=frames[-1, :3, :3],
            disk_frames=frames,
            arc_angles=alpha,
            bending_angles=0.5 * jnp.hypot(alpha[:, 0], alpha[:, 1]),
            bending_planes=jnp.arctan2(alpha[:, 1], alpha[:, 0]),
            joints=self.joints(alpha),
            tendon_slack=slack,
            feasible=jnp.all(slack >= -SLACK_TOL) & jnp.all(jnp.hypot(alpha[:, 0], alpha[:, 1]) <= self.max_arc_angle),
        )

    def displacements(self, alpha: Float[Array, "segments 2"]) -> Float[Array, " tendons"]:
        """Tendon displacements [m] that produce the arc angles `alpha`: the tendon
        towards the bend pulled just taut, its antagonist paid out just as much as its
        path lengthens (taut, carrying no load), the straight pair left at 0."""
        need = tendon_displacements(alpha, self.lengths, self.r1, self.r2)
        return need.reshape(-1)

    def generalized_forces(self, v, tip_force, tip_moment) -> Float[Array, "segments 3"]:
        """`tau = J^T F + grad E_e` (eq. 23) at the equilibrium `v`: efforts on
        `(theta_1, theta_2, d_3)` of every segment [N m, N m, N] for a tip force [N]
        and moment [N m] in the base frame."""
        psi = self.joints(v.reshape(-1, 2))
        return tip_generalized_forces(
            psi, jnp.asarray(tip_force), jnp.asarray(tip_moment), self.flexural_rigidity, self.lengths
        )


BLOCKED_FORCE_COMPONENTS = ("lateral", "perpendicular")


def blocked_force_ratio(theta, length, r1, r2, component: str = "lateral") -> Float[Array, "*b"]:
    """Tip force per unit tendon tension, `dF_k / dF_T`, of one segment held (blocked)
    at the bending angle `theta` [rad] (half the arc angle, `alpha = 2 theta`) in the
    plane of its pulled tendon (Fig. 11, eq. 24).

    Virtual work at fixed arc length `S`: a virtual bend `d theta` lets the tension do
    `F_T (-dl/d theta) d theta` (`l` the chord of eq. 1 at `alpha = 2 theta`), the spring
    absorbs `(4 beta theta / S) d theta`, and the tip force absorbs `F_k . dp` with `dp`
    the tip's virtual displacement. The tip of the arc is at `p = d_3 (sin theta, cos
    theta)` (lateral, axial) with the chord `d_3 = S sin(theta) / theta` (eq. 7), so

        F_T (-dl/d theta) = F_k (dp_k / d theta) + 4 beta theta / S        (eq. 24)

    where `dp_k / d theta` is the displacement component conjugate to the force:

    - `component="lateral"` (default): the force `F_kx` across the robot's base axis,
      the component the seed's force sensor 3 measured. Conjugate: the lateral tip
      coordinate `x = S (1 - cos alpha) / alpha = S sin^2(theta) / theta`,
      `dx/d theta = d_3 cos theta + d_3' sin theta = S (sin 2theta / theta -
      sin^2 theta / theta^2)` (`-> S` at 0). The seed's `d_3 C_1 F_kx` is the first
      term only (the chord held at fixed length `d_3`).
    - `component="perpendicular"`: the force perpendicular to the chord `d_3`;
      conjugate `d_3` (the chord turns by `d theta`, and its change of length is along
      itself).

    The spring term is independent of the tension, so the slope is
    `(-dl/d theta) / (dp_k/d theta)`; both components give `(r1 + r2) / l_0` at
    `theta = 0`. The tendon's moment arm `-dl/d theta` stands in place of the seed's
    `F_Tx H + F_Ty W` (the two agree where the seed's approximation "tendon angle =
    theta_1" holds). Derivatives by autodiff of `chord_length` and `arc_transform`
    (exact at `theta = 0`).
    """
    if component not in BLOCKED_FORCE_COMPONENTS:
        raise ValueError(f"component must be 'lateral' or 'perpendicular', got {component!r}.")

    def chord(t):
        return chord_length(2.0 * t, length, r1, r2)

    def tip(t):
        return arc_transform(jnp.stack([jnp.zeros_like(t), 2 * t / length], -1), length)[..., :3, 3]

    theta = jnp.asarray(theta, dtype=float)
    dl = jnp.vectorize(jax.grad(chord))(theta)
    if component == "perpendicular":
        return -dl / jnp.linalg.norm(tip(theta), axis=-1)
    dx = jnp.vectorize(jax.grad(lambda t: tip(t)[0]))(theta)
    return -dl / dx
