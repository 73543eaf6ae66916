"""MINIR-II (Kim, Cheng, ... Desai, IEEE T-RO 2017; seed `002_a09966ffbdd7d80c.txt`).

Every number below cites the seed. Assumptions (the seed does not state them):

- `r1 = 1.5 mm`: a tendon runs along the central axis inside the lumen, which is "at
  least 3 mm" in diameter (section II), and leaves it at disk a, so its hole there is at
  the lumen wall.
- `r2 = 2.7 mm`: it ends on disk b just outside the inner spring, whose coil has a mean
  diameter of 4.2 mm and a wire of 1.2 mm (section II, Fig. 1d): 2.1 + 0.6 mm. With
  these, the straight blocked-force ratio `(r1 + r2) / l_0` is 0.21 (Fig. 11: 0.19); the
  notebook shows how the three Fig. 11 ratios move with `r1`, `r2`.
- Flexural rigidity 3.7e-5 N m^2 per segment, the seed's value for one segment (section
  II). Section V's Wahl formula with section V's numbers and `S = 20 mm` gives 8.1e-6 N
  m^2 instead (`flexural_rigidity="formula"`); the seed does not say which it used. The
  blocked-force *ratios* do not depend on it (the spring term is independent of the
  tension, eq. 24).
"""

import jax.numpy as jnp
import numpy as np

from ..arc import MinirII, spring_flexural_rigidity
from ..arc._routing import chord_length, straight_chord_length
from ._registry import CaseKey, Preset

SEGMENT_LENGTH = 20e-3  # 60 mm in three segments (section II)
NUM_SEGMENTS = 3  # base, middle, end segments (section II)
DIAMETER = 12.6e-3  # robot diameter (section II); for drawing only
R1 = 1.5e-3  # assumption, see the module docstring
R2 = 2.7e-3  # assumption, see the module docstring
RIGIDITY = 3.7e-5  # N m^2, one segment (section II)
# Section V: E = 300 MPa, I = 1.02e-13 m^4, nu = 0.3, R = 2.1 mm, n = 5.
SPRING = dict(youngs_modulus=300e6, second_moment=1.02e-13, poisson=0.3,
              coil_radius=2.1e-3, coils=5)
# Workspace sampling: each segment bent up to 45 deg (the design requirement of
# section II, "each segment should achieve a bending angle of at least 45 deg").
MAX_SAMPLE_BEND = np.pi / 4


def minir2(flexural_rigidity: str | float = "seed", kinematics: str = "poe", r1: float = R1,
           r2: float = R2) -> MinirII:
    """MINIR-II: three 20 mm segments (60 mm), centrally routed tendons.

    **Arguments:**

    - `flexural_rigidity`: `"seed"` (3.7e-5 N m^2, section II), `"formula"` (Wahl's
      formula of section V with its spring values, 8.1e-6 N m^2) or a number [N m^2].
    - `kinematics`: `"poe"` (the seed's product of exponentials) or `"arc"`.
    - `r1`, `r2`: tendon hole radii on disks a and b [m] (assumed, see the module).
    """
    if flexural_rigidity == "seed":
        beta = RIGIDITY
    elif flexural_rigidity == "formula":
        beta = spring_flexural_rigidity(SEGMENT_LENGTH, **SPRING)
    else:
        beta = float(flexural_rigidity)
        if not beta > 0:
            raise ValueError(f"flexural_rigidity must be > 0 N m^2, got {beta}.")
    return MinirII(
        lengths=jnp.full(NUM_SEGMENTS, SEGMENT_LENGTH),
        r1=jnp.asarray(r1, dtype=float),
        r2=jnp.asarray(r2, dtype=float),
        flexural_rigidity=jnp.full(NUM_SEGMENTS, beta),
        kinematics=kinematics,
    )


# ---- the command line's view (see `_registry.Preset`) ---------------------------------


def minir2_actuation(model, cases):
    import jax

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


def max_displacement(model, bend: float = MAX_SAMPLE_BEND) -> float:
    """Pull [m] that bends a segment by the seed's `theta = bend` towards the tendon."""
    S = float(model.lengths[0])
    return float(straight_chord_length(S, model.r1, model.r2)
                 - chord_length(2 * bend, S, model.r1, model.r2))


def minir2_sample(model, n, seed):
    """Per segment: the bending direction uniform in [0, 2 pi), the bend `theta` uniform
    in [0, 45 deg]; the tendons pulled (and their antagonists paid out) just as the
    seed's per-plane law needs."""
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0.0, MAX_SAMPLE_BEND, (n, model.num_segments))
    delta = rng.uniform(0.0, 2 * np.pi, (n, model.num_segments))
    alpha = np.stack([2 * theta * np.cos(delta), 2 * theta * np.sin(delta)], axis=-1)
    import jax

    d = jax.vmap(model.displacements)(jnp.asarray(alpha))
    return {"tendon_displacements": np.asarray(d)}


def minir2_shape(outputs, i):
    from ..arc import arc_transform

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


MINIR2 = Preset(
    name="minir2",
    summary="MINIR-II (Kim et al. 2017): 3 x 20 mm spring segments, central tendon routing",
    build=minir2,
    case_keys=(
        CaseKey("tendon_displacements", 12, "m",
                "segment by segment from the base; per segment the tendons at 0, 90, 180, "
                "270 deg; positive = pulled, negative = paid out (slack)"),
    ),
    actuation=minir2_actuation,
    report=minir2_report,
    report_help=_REPORT_HELP,
    tip_position=lambda outputs: outputs.tip_position,
    jacobian_key="tendon_displacements",
    sample=minir2_sample,
    sample_help=("per segment a bend theta uniform in [0, 45 deg] in a uniform direction; "
                 "the tendons set to produce it"),
    shape=minir2_shape,
)
