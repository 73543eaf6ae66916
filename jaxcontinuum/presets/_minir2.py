"""MINIR-II (Kim, Cheng, ... Desai, IEEE T-RO 2017; seed `002_a09966ffbdd7d80c.txt`).

Every number below cites the seed. Assumptions (the seed does not state them):

- `r1 = 1.5 mm`: a tendon runs along the central axis inside the lumen, which is "at
  least 3 mm" in diameter (section II), and leaves it at disk a, so its hole there is at
  the lumen wall.
- `r2 = 2.7 mm`: it ends on disk b just outside the inner spring, whose coil has a mean
  diameter of 4.2 mm and a wire of 1.2 mm (section II, Fig. 1d): 2.1 + 0.6 mm. With
  these, the straight blocked-force ratio `(r1 + r2) / l_0` is 0.21 (Fig. 11: 0.19); the
  notebook shows how the three Fig. 11 ratios move with `r1`, `r2` and refits them to the
  lateral tip force the seed measured (`r1 = 0`, `r2 = 5.13 mm`, rms 0.039 against 0.075
  here). These design values stay: the fit trades the straight ratio for the bent ones.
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

SEGMENT_LENGTH = 20e-3  # 60 mm in three segments (section II)
NUM_SEGMENTS = 3  # base, middle, end segments (section II)
DIAMETER = 12.6e-3  # robot diameter (section II); for drawing only
R1 = 1.5e-3  # assumption, see the module docstring
R2 = 2.7e-3  # assumption, see the module docstring
RIGIDITY = 3.7e-5  # N m^2, one segment (section II)
# Section V: E = 300 MPa, I = 1.02e-13 m^4, nu = 0.3, R = 2.1 mm, n = 5.
SPRING = dict(youngs_modulus=300e6, second_moment=1.02e-13, poisson=0.3, coil_radius=2.1e-3, coils=5)
# Workspace sampling: each segment bent up to 45 deg (the design requirement of
# section II, "each segment should achieve a bending angle of at least 45 deg").
MAX_SAMPLE_BEND = np.pi / 4


def minir2(flexural_rigidity: str | float = "seed", kinematics: str = "poe", r1: float = R1, r2: float = R2) -> MinirII:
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


def max_displacement(model, bend: float = MAX_SAMPLE_BEND) -> float:
    """Pull [m] that bends a segment by the seed's `theta = bend` towards the tendon."""
    S = float(model.lengths[0])
    return float(straight_chord_length(S, model.r1, model.r2) - chord_length(2 * bend, S, model.r1, model.r2))
