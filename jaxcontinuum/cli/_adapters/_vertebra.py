"""The vertebra robots on the command line: `snake` (`VertebraRobot`)."""

import jax
import jax.numpy as jnp
import numpy as np

from ...presets import snake
from ...presets._snake import MAX_TENSION, PAIRS, WORKSPACE_TENSION
from ...vertebra import VertebraLoads
from ._base import Adapter, CaseKey


def snake_actuation(robot, cases):
    t = cases["tensions"]
    s = cases.get("friction_sign")
    if s is None:
        s = jnp.ones(jnp.shape(t)[0])
    # The command line also calls this on traced arrays (`--jacobian`, `ik`): the checks
    # of concrete input are skipped for tracers.
    if not isinstance(t, jax.core.Tracer):
        t = np.asarray(t, dtype=float)
        if np.any(t < 0):
            bad = np.argwhere(t < 0)[0]
            raise ValueError(
                f"case {bad[0]}: tensions[{bad[1]}] = {t[tuple(bad)]} N; tendon tensions must be "
                ">= 0 (a tendon cannot push)."
            )
    if not isinstance(s, jax.core.Tracer):
        s = np.asarray(s, dtype=float).reshape(-1)
        if np.any(np.abs(s) > 1):
            raise ValueError("friction_sign must be in [-1, 1] (+1 pulled, -1 released).")
    return VertebraLoads(t, cases["tip_force"], cases["tip_moment"], jnp.reshape(s, (-1,)))


def snake_report(robot, outputs):
    return {
        "tip_position": outputs.tip_position,
        "tip_rotation": outputs.tip_rotation,
        "disk_positions": outputs.disk_frames[:, :, :3, 3],
        "vertebra_angles": outputs.angles,
        "tip_tensions": outputs.tensions[:, -1, :],
        "stop_contact": outputs.contact,
        "applied_tensions": outputs.applied_tensions,
        "antagonistic_projected": outputs.antagonistic_projected,
    }


_REPORT_HELP = """\
"tip_position":           [x, y, z]                                   [m]
"tip_rotation":           3x3 rows; columns = tip disk axes, base frame
"disk_positions":         [[x, y, z], ...] base disk first (9 disks)  [m]
"vertebra_angles":        [[about x, about y], ...] per vertebra     [rad]
"tip_tensions":           tension of tendons 1-4 at the tip (friction) [N]
"stop_contact":           [[x, y], ...] vertebra angle on its stop   bool
"applied_tensions":       tensions after the antagonistic projection  [N]
"antagonistic_projected": true if both tendons of a pair were pulled (the pair then
                          pulls with the net tension on the larger side)"""


def snake_sample(robot, n, seed):
    """The seed's scan: each pair pulls one of its tendons (chosen at random) with a
    tension uniform in [0, 1.2] N, the other is slack; no tip load."""
    rng = np.random.default_rng(seed)
    signed = rng.uniform(-WORKSPACE_TENSION, WORKSPACE_TENSION, (n, 2))
    t = np.zeros((n, 4))
    for k, (a, b) in enumerate(PAIRS):
        t[:, a] = np.maximum(signed[:, k], 0.0)
        t[:, b] = np.maximum(-signed[:, k], 0.0)
    return {
        "tensions": t,
        "tip_force": np.zeros((n, 3)),
        "tip_moment": np.zeros((n, 3)),
        "friction_sign": np.ones(n),
    }


SNAKE = Adapter(
    name="snake",
    summary="Seed 003 snake head-neck: 8 PA12 vertebrae, 4 tendons (pairs 1-4, 2-3), friction, stops",
    build=snake,
    case_keys=(
        CaseKey(
            "tensions",
            4,
            "N",
            "tendons 1-4 as the seed numbers them (1 & 4 one antagonistic pair at +x/-x, "
            "2 & 3 the other at +y/-y); both of a pair pulling: net pull, flagged",
            minimum=0.0,
        ),
        CaseKey("tip_force", 3, "N", "x, y, z in the base frame", default=0.0),
        CaseKey("tip_moment", 3, "N m", "x, y, z in the base frame", default=0.0),
        CaseKey("friction_sign", 1, "-", "+1 tendons being pulled, -1 released", default=1.0, scalar=True),
    ),
    actuation=snake_actuation,
    report=snake_report,
    report_help=_REPORT_HELP,
    tip_position=lambda outputs: outputs.tip_position,
    jacobian_key="tensions",
    # The seed's optimisation bounds (eq. 54) and antagonistic pairs 1-4, 2-3 (eqs. 49-50).
    ik_bounds=lambda robot: (0.0, MAX_TENSION),
    ik_pairs=((0, 3), (1, 2)),
    sample=snake_sample,
    sample_help=(
        "per antagonistic pair, one tendon (at random) uniform in [0, 1.2] N, the other "
        "slack (seed section 2.3); no tip load"
    ),
    shape=lambda outputs, i: (outputs.backbone[i], outputs.disk_frames[i, :, :3, 3]),
)
