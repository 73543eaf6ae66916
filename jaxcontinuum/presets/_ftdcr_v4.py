"""FTDCR v4: the physical 3-segment, 9-tendon robot of the opencr-mujoco sysid data
(Continuum Robotics Lab, Toronto; `../shared/data/opencr-ftdcr-v4/README.md`, "What is
known of the robot"), with displacement-controlled tendons.

Every number below cites that README. What it leaves unknown is a calibration parameter
with a prior (`ftdcr_v4_calibration`): tendon stiffness, zero offsets (pretension), friction,
the twist of each segment's tendon pattern, base pose and marker offset.

Assumptions (each with its reason):
- Parallel routing: tendon k (segment k // 3, position k % 3) keeps its angle
  `twist[k // 3] + 2 pi (k % 3) / 3` along the whole robot (README: "parallel routing 120
  degrees apart").
- No gravity by default (README: the source's simulation runs without gravity; the disks'
  mass is unknown). Hence `disk_gravity="averaged"` and one integration piece per segment.
  `ftdcr_v4_calibration(gravity=True)` gives the backbone the source's effective density
  (README: 37708 kg/m^3, the disks lumped onto the rod) and fits the gravity vector.
- 4 fixed RK4 steps per segment: the segments bend nearly at constant curvature; 4 steps
  keep the tip within ~1 um of 16 steps at 90 degrees of bending per segment, far below
  the motion-capture noise, and make calibration affordable.
- E = 50 GPa and Poisson 0.3 are the source's values, kept fixed: the shape depends on the
  tendon stiffness and EI only through `EI / k` (see `DisplacementControlledRobot`: the
  tension bends the rod by `tau r / EI` while `tau = k (d + d0 - L r^2 tau / EI)`), so E
  and k are not separately identifiable from tip data; k is fitted.
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..rod import (
    DisplacementControlledRobot,
    DisplacementLoads,
    FlexibleSegment,
    TendonRobot,
)
from ..rod._routing import AbstractRouting

SEGMENT_LENGTHS = (60.0e-3, 62.5e-3, 64.0e-3)  # README: 60.0, 62.5, 64.0 mm, base to tip
BACKBONE_RADIUS = 0.5e-3  # README: "solid rod, radius 0.5 mm"
YOUNGS_MODULUS = 50e9  # README: "source config uses E = 50 GPa"
POISSON = 0.3  # README: "Poisson 0.3"
PITCH_RADIUS = 4.5e-3  # README: "tendon offset 4.5 mm from the backbone"
TWIST = (-3.034, -2.518, -2.011)  # README: per-segment twist offsets (source calibration) [rad]
MARKER = 8e-3  # README: "tip marker about 8 mm above the last disk along the tip axis"
LENGTH = sum(SEGMENT_LENGTHS)  # 186.5 mm
# Priors of the unknowns (README: "Unknown: ... tendon material and stiffness, friction").
STIFFNESS = 3000.0  # N/m: a polymer braid of ~0.3 m between servo and tip (our guess)
OFFSET = 0.5e-3  # m: the session starts pretensioned (source fits 1.7-7.3 N of pretension)
FRICTION = 0.05  # lumped capstan exponent mu * wrap angle, small prior
INTERNAL_FRICTION = 0.05  # capstan coefficient at the disks, per radian of bend, small prior
DENSITY = 37708.0  # kg/m^3, README: "effective density of 37708 kg/m^3 that lumps the disks onto the rod"


class PatternRouting(AbstractRouting):
    """Straight tendons in groups of `per_group` equally spaced holes; group `g` turned by
    `twist[g]` [rad]; all at `radius` [m]. Tendon `k` is in group `k // per_group`."""

    radius: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    twist: Float[Array, " groups"] = eqx.field(converter=jnp.asarray)
    per_group: int = eqx.field(default=3, static=True)

    @property
    def num_tendons(self):
        return self.twist.shape[0] * self.per_group

    def offsets(self, s):
        g = np.repeat(np.arange(self.twist.shape[0]), self.per_group)
        j = np.tile(np.arange(self.per_group), self.twist.shape[0])
        a = self.twist[g] + 2 * np.pi * j / self.per_group
        return jnp.stack([self.radius * jnp.cos(a), self.radius * jnp.sin(a), jnp.zeros_like(a)], -1)

    def derivatives(self, s):
        r = self.offsets(s)
        return r, jnp.zeros_like(r), jnp.zeros_like(r)


def ftdcr_v4(
    steps_per_segment: int = 4, density: float = 0.0, internal_friction: bool = False
) -> DisplacementControlledRobot:
    """The FTDCR v4 robot (module docstring) at the priors of its unknowns; tendon
    displacements [m] (positive = pulled) in the data's column order (tendon k: segment
    k // 3). `density` [kg/m^3]: the backbone's (0: weightless; `DENSITY` is the source's
    effective value); the gravity vector is zero either way (set `robot.gravity`).
    `internal_friction`: also model capstan friction at the disks inside the robot
    (`DisplacementControlledRobot.internal_friction`, prior `INTERNAL_FRICTION` per
    radian of bend for every tendon)."""
    segments = tuple(
        FlexibleSegment(
            length=length,
            youngs_modulus=YOUNGS_MODULUS,
            shear_modulus=YOUNGS_MODULUS / (2 * (1 + POISSON)),
            outer_radius=BACKBONE_RADIUS,
            routing=PatternRouting(np.asarray(PITCH_RADIUS), np.array(TWIST)),
            num_disks=1,
            steps_per_disk=steps_per_segment,
            density=density,
        )
        for length in SEGMENT_LENGTHS
    )
    rod = TendonRobot(
        segments=segments,
        termination=(0, 0, 0, 1, 1, 1, 2, 2, 2),
        gravity=np.zeros(3),
        disk_gravity="averaged",
    )
    return DisplacementControlledRobot(
        rod,
        stiffness=np.full(9, STIFFNESS),
        offset=np.full(9, OFFSET),
        friction=np.full(9, FRICTION),
        internal_friction=np.full(9, INTERNAL_FRICTION) if internal_friction else None,
    )


def ftdcr_v4_calibration(
    friction: bool = True,
    steps_per_segment: int = 4,
    gravity: bool = False,
    internal_friction: bool = False,
):
    """`(system, params, bounds, scales)` for `jaxcontinuum.calibrate` on FTDCR v4 data:
    the robot mounted in the motion-capture frame with the marker 8 mm above the last disk
    (README), and every unknown as a parameter:

    - `stiffness` (9,) [N/m] (positive, log-parametrised),
    - `offset` (9,) [m] zero offsets / pretension (free, scale 1 mm),
    - `friction` (9,) [-] in (0, 1) (only if `friction`),
    - `twist` (3,) [rad] per segment group (tied over the 3 segments' routings),
    - `base_rotation` (3,) [rad], `base_translation` (3,) [m], `marker_offset` (3,) [m],
    - `internal_friction` (9,) [-] in (0, 1) (only if `internal_friction`, which needs
      `friction`): friction at the disks inside the robot, per radian of bend. Tendons of
      the first segment cross no bend before their own, so theirs has no effect: the
      calibration reports those three as unidentifiable and keeps them at the prior.
    - `gravity` (3,) [m/s^2] in the robot's base frame (only if `gravity`; free, starting
      at 0, scale 1 m/s^2): the backbone then carries the source's effective density
      (README: 37708 kg/m^3, disks lumped onto the rod) and the fitted vector's direction
      and magnitude absorb the unknown mounting orientation and disk masses (only the
      product density * |g| is identifiable).
    """
    from .._mounted import MountedModel

    if internal_friction and not friction:
        raise ValueError(
            "ftdcr_v4_calibration: internal_friction=True needs friction=True "
            "(both are direction-dependent friction; without friction there is none)."
        )
    model = ftdcr_v4(steps_per_segment, density=DENSITY if gravity else 0.0, internal_friction=internal_friction)
    if not friction:
        model = eqx.tree_at(lambda m: m.friction, model, jnp.zeros(9))
    system = MountedModel(model, marker_offset=np.array([0.0, 0.0, MARKER]))
    # Per-tendon stiffness (a (9,) leaf; parts of one leaf cannot be tied).
    params = {
        "stiffness": lambda s: s.model.stiffness,
        "offset": lambda s: s.model.offset,
        "twist": lambda s: [seg.routing.twist for seg in s.model.robot.segments],
        "base_rotation": lambda s: s.base_rotation,
        "base_translation": lambda s: s.base_translation,
        "marker_offset": lambda s: s.marker_offset,
    }
    bounds = {"stiffness": "positive"}
    scales = {"offset": 1e-3, "twist": 0.1, "base_rotation": 0.05, "base_translation": 1e-3, "marker_offset": 1e-3}
    if friction:
        params["friction"] = lambda s: s.model.friction
        bounds["friction"] = (0.0, 1.0)
    if internal_friction:
        params["internal_friction"] = lambda s: s.model.internal_friction
        bounds["internal_friction"] = (0.0, 1.0)
    if gravity:
        params["gravity"] = lambda s: s.model.robot.gravity
        scales["gravity"] = 1.0
    return system, params, bounds, scales


def ftdcr_v4_loads(data, friction: bool = True, memory: bool = False) -> DisplacementLoads:
    """The batched actuation of a `MotionData` recording of this robot: its tendon
    displacements [m] and, for the friction law, the direction of each tendon's last
    motion from the previous row (`jaxcontinuum._data.motion_direction`, with its
    `memory`; rows must be in recorded order; zero if `friction` is False)."""
    from .._data import motion_direction

    d = np.asarray(data.inputs, float)
    if d.ndim != 2 or d.shape[1] != 9:
        raise ValueError(f"FTDCR v4 needs 9 tendon displacements per sample, got shape {d.shape}.")
    s = motion_direction(d, memory=memory) if friction else np.zeros_like(d)
    n = d.shape[0]
    return DisplacementLoads(d, np.zeros_like(d), s, np.zeros((n, 3)), np.zeros((n, 3)))


def ftdcr_v4_mappings(per_segment: bool = False) -> dict:
    """Candidate mappings of the data's servo columns to the model's tendons, for when the
    wiring is not known: `{name: perm}` with `perm` (9,) integer, model tendon `t` driven by
    data column `perm[t]` (`permute_loads`).

    Within a segment, the model's tendon `j` sits at `twist + 2 pi j / 3`. A cyclic
    relabelling of a segment's columns (`j -> j + 1`) is the same robot with its twist
    turned by 120 degrees, which the fit already has as a parameter, so the candidates are
    the senses of the numbering: `"given"` (the README's order) and `"mirrored"` (each
    segment's columns in the opposite sense, `j -> -j mod 3`, a reflection that no base
    rotation or twist can produce); with `per_segment`, every combination of the three
    segments' senses (8 candidates, named by the mirrored segments, e.g. `"mirrored_0_2"`).
    """

    def perm(mirror):
        return np.array([3 * g + ((-j) % 3 if mirror[g] else j) for g in range(3) for j in range(3)])

    if not per_segment:
        return {"given": perm((False,) * 3), "mirrored": perm((True,) * 3)}
    out = {}
    for bits in range(8):
        mirror = tuple(bool(bits >> g & 1) for g in range(3))
        name = "given" if bits == 0 else "mirrored_" + "_".join(str(g) for g in range(3) if mirror[g])
        out[name] = perm(mirror)
    return out


def permute_loads(loads: DisplacementLoads, perm) -> DisplacementLoads:
    """`loads` (batched or not) with the tendon axis (last) reordered by `perm`: model
    tendon `t` gets column `perm[t]` of the displacements, tensions and directions."""
    perm = np.asarray(perm)
    if sorted(perm.tolist()) != list(range(loads.displacements.shape[-1])):
        raise ValueError(f"perm must be a permutation of the {loads.displacements.shape[-1]} tendons, got {perm}.")
    return DisplacementLoads(
        loads.displacements[..., perm],
        loads.tensions[..., perm],
        loads.direction[..., perm],
        loads.tip_force,
        loads.tip_moment,
    )
