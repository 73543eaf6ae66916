"""MINIR-II's central tendon routing: tendon length and bending (seed 002, eqs. 1-2).

A tendon of MINIR-II runs along the central axis through the proximal segments (whose
constant-length centreline it follows, so their bending does not change its length) and
branches out at disk a of its own segment: it leaves disk a at the point A' at radius
`r1` and ends at D' on disk b at radius `r2`, a straight chord across the segment
(Fig. 4a). In the bending plane the arc's centre C, A' and D' form the triangle of eq. 1,

    l^2 = (R - r1)^2 + (R - r2)^2 - 2 (R - r1)(R - r2) cos(S / R)

(the OCR of eqs. 1-2 lost the square root). With the signed curvature `kappa = 1/R`
towards the tendon and the arc angle `alpha = S kappa`, using
`(R - r1)^2 + (R - r2)^2 = (r1 - r2)^2 + 2 (R - r1)(R - r2)`,

    l^2 = (r1 - r2)^2 + 2 S^2 (1 - alpha r1 / S)(1 - alpha r2 / S) (1 - cos alpha) / alpha^2,

smooth in `alpha` and exact at `alpha = 0` (`l_0^2 = S^2 + (r1 - r2)^2`, the straight
chord). A tendon on the far side sees `-alpha`. The length change of a segment's tendon
depends on that segment's arc only: the segments are independent (section IV).

Three-dimensional bending, as the seed does it (Fig. 3): the pair at 0/180 deg sets the
curvature towards x, `1/R_x`, by eq. 1, and the pair at 90/270 deg the curvature
towards y, `1/R_z`, by eq. 2; then `1/R^2 = 1/R_x^2 + 1/R_z^2` and
`delta = atan(R_x / R_z)` (the bending plane), i.e. the curvature vector is
`(1/R_x, 1/R_z)`. This per-plane law is exact for bending in either plane and an
approximation in between (`exact_chord_length` gives the true 3D chord for comparison).
"""

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._lie import cosc_sq


def chord_length(alpha, length, r1, r2) -> Float[Array, "*b"]:
    """Eqs. 1-2: the tendon's chord length [m] across a segment of arc length `length`
    [m] bent by the arc angle `alpha` [rad] towards the tendon, holes at `r1` (disk a)
    and `r2` (disk b) [m]."""
    alpha = jnp.asarray(alpha)
    a1 = 1.0 - alpha * r1 / length
    a2 = 1.0 - alpha * r2 / length
    l2 = (r1 - r2) ** 2 + 2.0 * length**2 * a1 * a2 * cosc_sq(alpha**2)
    return jnp.sqrt(l2)


def straight_chord_length(length, r1, r2):
    """`l_0 = sqrt(S^2 + (r1 - r2)^2)` [m], the chord of the straight segment."""
    return jnp.sqrt(length**2 + (r1 - r2) ** 2)


def tendon_displacements(alpha: Float[Array, "segments 2"], lengths, r1, r2):
    """Shortening `l_0 - l` [m] that every tendon would need to be taut, `(segments, 4)`,
    tendons at 0, 90, 180, 270 deg: at 0 deg the arc angle towards it is `alpha_x`, at
    90 deg `alpha_y`, at 180 deg `-alpha_x`, at 270 deg `-alpha_y`."""
    towards = jnp.stack([alpha[:, 0], alpha[:, 1], -alpha[:, 0], -alpha[:, 1]], axis=1)
    L = lengths[:, None]
    return straight_chord_length(L, r1, r2) - chord_length(towards, L, r1, r2)


def exact_chord_length(frame_b: Float[Array, "4 4"], sigma, r1, r2):
    """The true distance [m] between the hole at angle `sigma` [rad] on disk a (radius
    `r1`, at the origin, z along the backbone) and the hole at `sigma` on disk b (radius
    `r2`, frame `frame_b`): a check on eqs. 1-2 (equal in the bending plane)."""
    e = jnp.array([jnp.cos(sigma), jnp.sin(sigma), 0.0])
    d = frame_b[:3, :3] @ (r2 * e) + frame_b[:3, 3] - r1 * e
    return jnp.linalg.norm(d)
