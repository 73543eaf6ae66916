"""The lumped robots on the command line: `takobot` (`TakoBot`)."""

import jax.numpy as jnp
import numpy as np

from ...presets import takobot
from ...presets._takobot import SAMPLE_RANGE
from ._base import Adapter, CaseKey


def takobot_actuation(model, cases):
    # jnp, not np: the command line traces this function for `--jacobian`.
    return jnp.asarray(cases["motor_angles"])


def takobot_report(model, outputs):
    return {
        "tip_position": np.asarray(outputs.tip_position),
        "tip_rotation": np.asarray(outputs.tip_rotation),
        "disk_positions": np.asarray(outputs.disc_frames)[:, :, :3, 3],
        "joint_positions": np.asarray(outputs.joint_positions),
        "slides": np.asarray(outputs.slides),
        "wire_tensions": np.asarray(outputs.wire_tensions),
        "spring_forces": np.asarray(outputs.spring_forces),
        "motor_torques": np.asarray(outputs.motor_torques),
        "status": np.asarray(outputs.status),
    }


_REPORT_HELP = """\
"tip_position":    [x, y, z] of the tip disc centre             [m]
"tip_rotation":    3x3 rows; columns = tip disc axes in the base frame
"disk_positions":  [[x, y, z], ...] base disc first              [m]
"joint_positions": [[x, y, z], ...] universal joints 1..n        [m]
"slides":          joint to disc along each rod, discs 1..n      [m]
"wire_tensions":   wires a, a^, c, c^, b, b^, d, d^              [N]
"spring_forces":   [[4 springs], ...] gaps 1..n, + = compressed  [N]
"motor_torques":   motors a, b, c, d                             [N m]
"status":          0 physical; bits 1 wire slack, 2 spring solid, 4 disc past rod end"""


def takobot_sample(model, n, seed):
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}.")
    rng = np.random.default_rng(seed)
    return {"motor_angles": rng.uniform(-SAMPLE_RANGE, SAMPLE_RANGE, (n, 4))}


def takobot_shape(outputs, i):
    discs = np.asarray(outputs.disc_frames)[i, :, :3, 3]
    joints = np.asarray(outputs.joint_positions)[i]
    backbone = np.concatenate([np.zeros((1, 3)), joints, discs[-1:]], 0)
    return backbone, discs


TAKOBOT = Adapter(
    name="takobot",
    summary="TakoBot (seed 000): 4 + 3 units, sliding discs, pretensioned wires, 4 lead-screw motors",
    build=takobot,
    case_keys=(CaseKey("motor_angles", 4, "rad", "motors a, b, c, d (lead 6 mm per 2 pi)"),),
    actuation=takobot_actuation,
    report=takobot_report,
    report_help=_REPORT_HELP,
    tip_position=lambda outputs: outputs.tip_position,
    jacobian_key="motor_angles",
    # IK over the workspace-sampling range: every motor within +-6 revolutions.
    ik_bounds=lambda model: (-SAMPLE_RANGE, SAMPLE_RANGE),
    sample=takobot_sample,
    sample_help="each motor uniform in [-6, 6] revolutions",
    shape=takobot_shape,
)
