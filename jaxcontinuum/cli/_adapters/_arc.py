"""The constant-curvature robots on the command line: `minir2` (`MinirII`)."""

import jax
import jax.numpy as jnp
import numpy as np

from ...arc import arc_transform
from ...presets import minir2
from ...presets._minir2 import MAX_SAMPLE_BEND
from ._base import Adapter, CaseKey


def minir2_actuation(model, cases):
    raw = cases["tendon_displacements"]
    if isinstance(raw, jax.core.Tracer):
        # Traced (the command line differentiates through this map for --jacobian): the
        # values were checked when the cases were read.
        return jnp.asarray(raw)
    d = np.asarray(raw, dtype=float)
    if d.ndim != 2 or d.shape[1] != model.num_tendons:
        raise ValueError(f"tendon_displacements must have {model.num_tendons} entries per case.")
    if not np.all(np.isfinite(d)):
        bad = int(np.nonzero(~np.all(np.isfinite(d), axis=1))[0][0])
        raise ValueError(f"case {bad}: tendon_displacements must be finite.")
    pairs = d.reshape(len(d), -1, 4)
    both = (pairs[:, :, 0:2] > 0) & (pairs[:, :, 2:4] > 0)
    if np.any(both):
        case, seg, ax = (int(i[0]) for i in np.nonzero(both))
        raise ValueError(
            f"case {case}: segment {seg} pulls both antagonistic tendons at {90 * ax} and "
            f"{90 * ax + 180} deg; no arc shortens both (release one: displacement <= 0)."
        )
    return jnp.asarray(d)


def minir2_report(model, outputs):
    return {
        "tip_position": outputs.tip_position,
        "tip_rotation": outputs.tip_rotation,
        "disk_positions": outputs.disk_frames[:, :, :3, 3],
        "bending_angles": outputs.bending_angles,
        "bending_planes": outputs.bending_planes,
        "joints": outputs.joints,
        "tendon_slack": outputs.tendon_slack,
        "feasible": outputs.feasible,
    }


_REPORT_HELP = """\
"tip_position":   [x, y, z] centre of disk 4                 [m]
"tip_rotation":   3x3 rows; columns = disk 4 axes in the base frame
"disk_positions": [[x, y, z], ...] disks 1-4                 [m]
"bending_angles": seed's theta = S kappa / 2 per segment     [rad]
"bending_planes": seed's delta per segment                   [rad]
"joints":         [theta_1 rad, theta_2 rad, d_3 m] per segment (eqs. 5-7)
"tendon_slack":   available minus path length, 3 x 4        [m]
"feasible":       false if a tendon would have to stretch"""


def minir2_sample(model, n, seed):
    """Per segment: the bending direction uniform in [0, 2 pi), the bend `theta` uniform
    in [0, 45 deg]; the tendons pulled (and their antagonists paid out) just as the
    seed's per-plane law needs."""
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0.0, MAX_SAMPLE_BEND, (n, model.num_segments))
    delta = rng.uniform(0.0, 2 * np.pi, (n, model.num_segments))
    alpha = np.stack([2 * theta * np.cos(delta), 2 * theta * np.sin(delta)], axis=-1)
    d = jax.vmap(model.displacements)(jnp.asarray(alpha))
    return {"tendon_displacements": np.asarray(d)}


def minir2_shape(outputs, i):
    alpha = np.asarray(outputs.arc_angles[i])
    frames = np.asarray(outputs.disk_frames[i])
    d3 = np.asarray(outputs.joints[i, :, 2])
    # Arc length from the chord: d_3 = S sin(theta) / theta, theta = |alpha| / 2.
    th = 0.5 * np.hypot(alpha[:, 0], alpha[:, 1])
    S = d3 * np.where(th > 1e-8, th / np.sin(np.where(th > 1e-8, th, 1.0)), 1.0)
    s = np.linspace(0.0, 1.0, 21)
    points = []
    for k in range(alpha.shape[0]):
        # Each arc drawn from its own disk a: it passes through the next disk whichever
        # `kinematics` the model uses (the chord is the same).
        u = np.array([-alpha[k, 1], alpha[k, 0]]) / S[k]
        local = np.asarray(arc_transform(jnp.broadcast_to(jnp.asarray(u), (s.size, 2)), s * S[k]))
        points.append((frames[k] @ local)[:, :3, 3])
    return np.concatenate(points), frames[:, :3, 3]


MINIR2 = Adapter(
    name="minir2",
    summary="MINIR-II (Kim et al. 2017): 3 x 20 mm spring segments, central tendon routing",
    build=minir2,
    case_keys=(
        CaseKey(
            "tendon_displacements",
            12,
            "m",
            "segment by segment from the base; per segment the tendons at 0, 90, 180, "
            "270 deg; positive = pulled, negative = paid out (slack)",
        ),
    ),
    actuation=minir2_actuation,
    report=minir2_report,
    report_help=_REPORT_HELP,
    tip_position=lambda outputs: outputs.tip_position,
    jacobian_key="tendon_displacements",
    sample=minir2_sample,
    sample_help=(
        "per segment a bend theta uniform in [0, 45 deg] in a uniform direction; the tendons set to produce it"
    ),
    shape=minir2_shape,
)
