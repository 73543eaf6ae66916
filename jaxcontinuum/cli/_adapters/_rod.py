"""The rod robots on the command line: `rao2021`, `rao2021_small` (`TendonRobot`),
`dong2025` (`ShaftDrivenRobot`) and `ftdcr_v4` (`DisplacementControlledRobot`)."""

import warnings

import jax.numpy as jnp
import numpy as np

from ..._checks import is_concrete
from ..._sweep import sample_tensions
from ...presets import (
    dong2025,
    ftdcr_v4,
    ftdcr_v4_calibration,
    rao2021,
    rao2021_small,
)
from ...presets._ftdcr_v4 import ftdcr_v4_loads, ftdcr_v4_mappings, LENGTH, permute_loads
from ...rod import DisplacementLoads, FlexibleSegment, RodLoads, ShaftLoads
from ._base import Adapter, Calibration, CaseKey

# ---- TendonRobot -------------------------------------------------------------------------

ROD_CASE_KEYS = (
    CaseKey(
        "tensions", lambda robot: robot.num_tendons, "N", "one per tendon, in the robot's tendon order", minimum=0.0
    ),
    CaseKey("tip_force", 3, "N", "x, y, z in the base frame", default=0.0),
    CaseKey("tip_moment", 3, "N m", "x, y, z in the base frame", default=0.0),
)


def rod_actuation(robot, cases):
    return RodLoads(cases["tensions"], cases["tip_force"], cases["tip_moment"])


def rod_report(robot, outputs):
    return {
        "tip_position": outputs.tip_position,
        "tip_rotation": outputs.tip_rotation,
        "disk_positions": outputs.disk_frames[:, :, :3, 3],
    }


_ROD_REPORT_HELP = """\
"tip_position":   [x, y, z]                                [m]
"tip_rotation":   3x3 rows; columns = tip axes in the base frame
"disk_positions": [[x, y, z], ...] base disk first         [m]"""


def rod_sample(robot, n, seed):
    return {
        "tensions": sample_tensions(robot, n, seed),
        "tip_force": np.zeros((n, 3)),
        "tip_moment": np.zeros((n, 3)),
    }


def rod_shape(outputs, i):
    return outputs.node_positions[i], outputs.disk_frames[i, :, :3, 3]


def rod_drawing(robot, outputs, i):
    """Backbone, disks and tendon eyelets of case `i` of a `TendonRobot`'s outputs."""
    from ...plot import robot_drawing  # matplotlib only for `draw`

    frames = np.asarray(outputs.disk_frames[i])
    # Disk k sits in flexible segment j at local arc length s (the base disk: j = 0, s = 0).
    where = [(0, robot.segments[0], 0.0)]
    radii = [robot.segments[0].disk_radius]
    for j, seg in enumerate(robot.segments):
        if isinstance(seg, FlexibleSegment):
            for k in range(seg.num_disks):
                where.append((j, seg, float(seg.length) * (k + 1) / seg.num_disks))
                radii.append(seg.disk_radius)
    termination = np.asarray(robot.termination)
    eyelets = np.full((len(where), robot.num_tendons, 3), np.nan)
    for k, (j, seg, s) in enumerate(where):
        offsets = np.asarray(seg.routing.offsets(jnp.asarray(s)))
        present = j <= termination
        world = offsets @ frames[k, :3, :3].T + frames[k, :3, 3]
        eyelets[k, present] = world[present]
    radius = None if any(r is None for r in radii) else np.asarray([float(r) for r in radii])
    return robot_drawing(np.asarray(outputs.node_positions[i]), frames, radius, eyelets)


def _rod_adapter(name, summary, build):
    return Adapter(
        name=name,
        summary=summary,
        build=build,
        case_keys=ROD_CASE_KEYS,
        actuation=rod_actuation,
        report=rod_report,
        report_help=_ROD_REPORT_HELP,
        tip_position=lambda outputs: outputs.tip_position,
        jacobian_key="tensions",
        sample=rod_sample,
        sample_help=(
            "tensions [N]: each tendon slack (0 N) with probability 1/2, else uniform "
            "in [0, max_tension] of the robot; no tip load"
        ),
        shape=rod_shape,
        drawing=rod_drawing,
        ik_bounds=lambda robot: (0.0, np.asarray(robot.max_tension)),
    )


RAO2021 = _rod_adapter(
    "rao2021",
    "Rao et al. (2021) reference robot: 2 x 0.2 m NiTi, 6 tendons at 10 mm (tdcr-modeling c++/main.cpp)",
    rao2021,
)
RAO2021_SMALL = _rod_adapter(
    "rao2021_small",
    "tdcr-modeling constructor defaults: 2 x 0.1 m, E = 60 GPa, tendons at 8 / 6 mm",
    rao2021_small,
)


# ---- ShaftDrivenRobot (dong2025) ----------------------------------------------------------

MAX_SAMPLE_FORCE = 10.0  # [N], workspace sampling: our choice


def dong2025_actuation(robot, cases):
    forces = cases["shaft_forces"]
    angles = cases["shaft_angles"]
    tip_mass = cases["tip_mass"]
    if is_concrete(forces, angles, tip_mass):
        forces, angles, tip_mass = np.asarray(forces), np.asarray(angles), np.asarray(tip_mass)
        if np.any(tip_mass < 0):
            i = int(np.nonzero(tip_mass < 0)[0][0])
            raise ValueError(f"case {i}: tip_mass must be >= 0 kg, got {tip_mass[i]}.")
        if np.any(forces < 0):
            i = int(np.nonzero(np.any(forces < 0, axis=-1))[0][0])
            raise ValueError(f"case {i}: shaft_forces must be >= 0 N (a shaft cannot push).")
        for i in range(angles.shape[0]):
            pitch, _, travel = (np.asarray(x) for x in robot.wrist.joints(angles[i]))
            robot.wrist.check(pitch, travel, where=f"case {i}: shaft_angles: ")
        stuck = (forces > 0) & ~np.asarray(robot.tubes.moving(forces))
        if np.any(stuck):
            where = [(int(i), [int(j) + 1 for j in np.nonzero(row)[0]]) for i, row in enumerate(stuck) if row.any()]
            warnings.warn(
                "shaft force below its tube's static friction, so that shaft does not move "
                f"(delivers 0 N): (case, shafts) {where[:10]}",
                stacklevel=2,
            )
    return ShaftLoads(forces, angles, tip_mass)


def dong2025_report(robot, outputs):
    grip = outputs.gripper_frame
    return {
        "tip_position": grip[:, :3, 3],
        "tip_rotation": grip[:, :3, :3],
        "disk_positions": outputs.rod.disk_frames[:, :, :3, 3],
        "flexible_tip_position": outputs.rod.tip_position,
        "delivered_tensions": outputs.tensions,
        "shaft_moving": outputs.moving,
        "pitch": outputs.pitch,
        "roll": outputs.roll,
        "gripper_opening": outputs.gripper_opening,
        "nut_travel": outputs.nut_travel,
    }


_REPORT_HELP = """\
"tip_position":          gripper frame (DH 15) origin [x, y, z]      [m]
"tip_rotation":          gripper frame axes (3x3 rows)
"disk_positions":        [[x, y, z], ...] base disk first             [m]
"flexible_tip_position": end of the distal flexible segment           [m]
"delivered_tensions":    tensions at the robot after the guide tubes  [N]
"shaft_moving":          per shaft: false = below static friction, no motion
"pitch", "roll":         wrist joints                                 [rad]
"gripper_opening":       jaw opening from closed                      [rad]
"nut_travel":            lead-screw nut travel from closed            [m]"""


def dong2025_sample(robot, n, seed):
    rng = np.random.default_rng(seed)
    # Active shafts above their tube's static friction (else they would not move).
    low = np.asarray(robot.tubes.static_friction)
    forces = rng.uniform(low, MAX_SAMPLE_FORCE, (n, 6)) * (rng.random((n, 6)) < 0.5)
    w = robot.wrist
    pitch = rng.uniform(float(w.pitch_min), float(w.pitch_max), n)
    roll = rng.uniform(-np.pi, np.pi, n)
    travel = rng.uniform(0.0, float(w.stroke), n)
    angles = (
        np.stack([np.asarray(w.shaft_angles(p, r, d)) for p, r, d in zip(pitch, roll, travel)])
        if n
        else np.zeros((0, 3))
    )
    return {"shaft_forces": forces, "shaft_angles": angles, "tip_mass": np.zeros(n)}


def dong2025_shape(outputs, i):
    return outputs.rod.node_positions[i], outputs.rod.disk_frames[i, :, :3, 3]


DONG2025 = Adapter(
    name="dong2025",
    summary=(
        "Dong et al. (2025) rigid-flexible robot: 2 flexible segments + rigid link, "
        "6 shafts through guide tubes (capstan friction), pitch-roll wrist and gripper"
    ),
    build=dong2025,
    case_keys=(
        CaseKey(
            "shaft_forces",
            6,
            "N",
            "shafts 1-6 as measured at the motors (1-3 end distally, 4-6 proximally)",
            minimum=0.0,
        ),
        CaseKey("shaft_angles", 3, "rad", "motor twist of the roll, gripper and pitch shafts (1, 2, 3)", default=0.0),
        CaseKey("tip_mass", 1, "kg", "payload held at the gripper", default=0.0, minimum=0.0, scalar=True),
    ),
    actuation=dong2025_actuation,
    report=dong2025_report,
    report_help=_REPORT_HELP,
    tip_position=lambda outputs: outputs.gripper_frame[:3, 3],
    jacobian_key="shaft_forces",
    sample=dong2025_sample,
    sample_help=(
        "each shaft idle with probability 1/2, else uniform from its tube's static "
        "friction to 10 N; pitch, roll "
        "and gripper travel uniform over their ranges; no payload"
    ),
    shape=dong2025_shape,
)


# ---- DisplacementControlledRobot (ftdcr_v4) -------------------------------------------------


def ftdcr_v4_actuation(model, cases):
    d = np.asarray(cases["tendon_displacements"], float)
    s = np.asarray(cases.get("direction", np.zeros_like(d)), float)
    if np.any(np.abs(s) > 1):
        raise ValueError("case key 'direction' must lie in [-1, 1] (+1 pulling, -1 releasing).")
    z = np.zeros_like(d)
    n = d.shape[0]
    return DisplacementLoads(d, z, s, np.zeros((n, 3)), np.zeros((n, 3)))


def ftdcr_v4_report(model, outputs):
    return {
        "tip_position": np.asarray(outputs.rod.tip_position),
        "tip_rotation": np.asarray(outputs.rod.tip_rotation),
        "disk_positions": np.asarray(outputs.rod.disk_frames[:, :, :3, 3]),
        "tensions": np.asarray(outputs.tensions),
    }


def ftdcr_v4_sample(model, n, seed):
    rng = np.random.default_rng(seed)
    # The recorded commands span about -10 mm (released) to +5 mm (pulled).
    return {"tendon_displacements": rng.uniform(-2e-3, 4e-3, (n, 9)), "direction": np.zeros((n, 9))}


FTDCR_V4 = Adapter(
    name="ftdcr_v4",
    summary="FTDCR v4 (opencr-mujoco data): 3 x 3 displacement-controlled tendons, 186.5 mm",
    build=ftdcr_v4,
    case_keys=(
        CaseKey(
            "tendon_displacements",
            9,
            "m",
            "tendon k of segment k // 3, positive = pulled (the data's servo column order)",
        ),
        CaseKey("direction", 9, "-", "last motion of each tendon: +1 pull, -1 release, 0 none", default=0.0),
    ),
    actuation=ftdcr_v4_actuation,
    report=ftdcr_v4_report,
    report_help=(
        '"tip_position": [x, y, z] [m]\n"tip_rotation": 3x3\n'
        '"disk_positions": [[x, y, z], ...] [m]\n"tensions": per tendon [N]'
    ),
    tip_position=lambda outputs: outputs.rod.tip_position,
    jacobian_key="tendon_displacements",
    sample=ftdcr_v4_sample,
    sample_help="tendon displacements uniform in [-2, 4] mm, no friction direction",
    shape=lambda outputs, i: (
        np.asarray(outputs.rod.node_positions[i]),
        np.asarray(outputs.rod.disk_frames[i, :, :3, 3]),
    ),
    calibration=Calibration(
        describe=ftdcr_v4_calibration,
        loads=ftdcr_v4_loads,
        num_inputs=9,
        length=LENGTH,
        mappings=ftdcr_v4_mappings,
        permute=permute_loads,
    ),
)
