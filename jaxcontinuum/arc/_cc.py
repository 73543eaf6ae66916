"""Constant-curvature (CC) arcs: transforms, multi-segment composition, tendon lengths.

One segment of length `L` [m] bends on a circular arc of curvature `kappa` [1/m] in the
plane at angle `phi` [rad] from the base x axis (Webster & Jones 2010, "arc
parameters"). We also use its *curvature vector* `u = (u_x, u_y)` [1/m], the body-frame
angular rate of the backbone frame per unit arc length, with

    u = kappa (-sin phi, cos phi)        (bending towards phi is a rotation about
                                          the axis (-sin phi, cos phi, 0))

The segment's end frame is the exponential of a constant twist,

    T(u, L) = exp(L [hat(u_x, u_y, 0), e_3])

    R = I + A W + B W^2,   p = (I + B W + C W^2) L e_3,   W = L hat(u), x = L |u|,
    A = sin x / x,   B = (1 - cos x) / x^2,   C = (x - sin x) / x^3,

(`p = L (B W e_3 + A e_3)`, as `1 - C x^2 = A`; `_lie.arc_frame` evaluates it),

which is the familiar `p = ((1 - cos kL) cos phi, (1 - cos kL) sin phi, sin kL) / kappa`
written without the division by `kappa`. `A`, `B`, `C` are evaluated as functions of
`x^2` with Taylor series near 0 (and the "double where" so that no NaN reaches a
gradient), so `T(u, L)` and all its derivatives are exact and finite at `kappa = 0`.
In `(kappa, phi)` the map is well defined at `kappa = 0` too, but `phi` is then
meaningless (its derivative vanishes): use `u` for Jacobians and inverse kinematics.
"""

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._lie import arc_frame, arc_frame_components, transform


def curvature_vector(kappa, phi) -> Float[Array, "*b 2"]:
    """`u = kappa (-sin phi, cos phi)` [1/m] from the arc parameters."""
    kappa, phi = jnp.asarray(kappa), jnp.asarray(phi)
    return jnp.stack([-kappa * jnp.sin(phi), kappa * jnp.cos(phi)], axis=-1)


def arc_parameters(u: Float[Array, "*b 2"]):
    """`(kappa >= 0, phi)` from the curvature vector; `phi = 0` for a straight arc."""
    kappa = jnp.hypot(u[..., 0], u[..., 1])
    phi = jnp.arctan2(-u[..., 0], u[..., 1])
    return kappa, jnp.where(kappa > 0, phi, 0.0)


def arc_transform(u: Float[Array, "*b 2"], length) -> Float[Array, "*b 4 4"]:
    """The end frame of one CC segment relative to its base frame.

    **Arguments:**

    - `u`: `(..., 2)` curvature vector `(u_x, u_y)` [1/m] (see the module docstring).
    - `length`: the segment's arc length `L` [m] (broadcast against `u[..., 0]`).

    **Returns:**

    `(..., 4, 4)` homogeneous transforms [m]; exact and smooth at `u = 0`.
    """
    u = jnp.asarray(u)
    L = jnp.asarray(length, dtype=u.dtype)
    R, p = arc_frame(u * L[..., None], L)
    return transform(R, p)


def arc_transform_kappa_phi(kappa, phi, length) -> Float[Array, "*b 4 4"]:
    """`arc_transform` in arc parameters `(kappa [1/m], phi [rad], L [m])`."""
    return arc_transform(curvature_vector(kappa, phi), length)


def arc_components(ux, uy, length):
    """`arc_transform` written out entry by entry, `(R (3, 3) nested tuples, p (3,))` of
    scalars (or equally shaped arrays): no 3 x 3 matrix products, so that under `vmap`
    every operation is elementwise over the batch (XLA on the CPU pays per small matrix
    product; see DESIGN.md, "Performance")."""
    return arc_frame_components(ux * length, uy * length, length)


def tip_position_components(u_flat, lengths):
    """Tip position `(3,)` [m] of a CC robot from its stacked curvature vectors
    `(2 * segments,)` [1/m], by `arc_components` (same result as `compose`)."""
    n = len(lengths)
    R, p = arc_components(u_flat[0], u_flat[1], lengths[0])
    for k in range(1, n):
        Rk, pk = arc_components(u_flat[2 * k], u_flat[2 * k + 1], lengths[k])
        p = tuple(p[i] + sum(R[i][j] * pk[j] for j in range(3)) for i in range(3))
        R = tuple(tuple(sum(R[i][m] * Rk[m][j] for m in range(3)) for j in range(3)) for i in range(3))
    return jnp.stack(p)


def compose(u: Float[Array, "segments 2"], lengths: Float[Array, " segments"]):
    """Frames of a multi-segment CC robot, base disk first.

    **Arguments:**

    - `u`: `(segments, 2)` curvature vectors [1/m], base segment first.
    - `lengths`: `(segments,)` arc lengths [m].

    **Returns:**

    `(segments + 1, 4, 4)` frames of the base and of every segment's end, in the base
    frame (segment `k` starts where segment `k - 1` ends, tangent and unrotated about the
    tangent: the CC composition of Jones & Walker 2006).
    """
    local = arc_transform(u, lengths)
    frames = [jnp.eye(4, dtype=local.dtype)]
    for k in range(local.shape[0]):
        frames.append(frames[-1] @ local[k])
    return jnp.stack(frames)


def chord_angles(frames: Float[Array, "*b n 4 4"]) -> Float[Array, "*b n-1"]:
    """The angle [rad] between consecutive segments' chords: the bending angle as seed
    002 measures it (Figs. 8-10, "the relative angle of a vector formed by a robot
    segment with respect to the vector formed by its proximal segment").

    **Arguments:**

    - `frames`: `(..., segments + 1, 4, 4)` frames of the base and of every segment's end
      (`compose`, `MinirOutputs.disk_frames`); only their positions and the base frame's
      z axis are used.

    **Returns:**

    `(..., segments)`: for segment `k` the angle in `[0, pi]` between its chord
    `c_k = p_{k+1} - p_k` and `c_{k-1}`; for the base segment, between `c_1` and the base
    frame's z axis (the chord of a straight proximal segment). For planar arcs of arc
    angles `alpha_k` (a chord lies at half its arc's angle to the arc's start tangent) it
    is `|alpha_{k-1} + alpha_k| / 2` (`|alpha_1| / 2 = |theta_1|` for the base): a
    straight segment distal to a bent one reads half its neighbour's arc angle, the
    same as the bent one. Evaluated as `atan2(|c_{k-1} x c_k|, c_{k-1} . c_k)`; the
    derivative at a zero angle (a cone point) is taken as 0.
    """
    frames = jnp.asarray(frames)
    p = frames[..., :3, 3]
    chords = p[..., 1:, :] - p[..., :-1, :]
    prev = jnp.concatenate([frames[..., :1, :3, 2], chords[..., :-1, :]], axis=-2)
    cross2 = jnp.sum(jnp.cross(prev, chords) ** 2, axis=-1)
    positive = cross2 > 0
    sin = jnp.where(positive, jnp.sqrt(jnp.where(positive, cross2, 1.0)), 0.0)
    return jnp.arctan2(sin, jnp.sum(prev * chords, axis=-1))


def arc_points(u: Float[Array, "segments 2"], lengths, num: int = 20):
    """`(segments * num + 1, 3)` backbone points [m], for drawing."""
    s = jnp.linspace(0.0, 1.0, num + 1)[1:]
    frames = compose(u, lengths)
    pts = [frames[0, :3, 3][None]]
    for k in range(u.shape[0]):
        local = arc_transform(jnp.broadcast_to(u[k], (num, 2)), s * lengths[k])
        pts.append((frames[k] @ local)[:, :3, 3])
    return jnp.concatenate(pts)


# ---- peripheral tendon routing (Webster & Jones 2010, sec. 3.1) ------------------------


def peripheral_length_change(u: Float[Array, "segments 2"], lengths, radius, angles):
    """Shortening `L_j - l_j` [m] of peripherally routed tendons.

    A tendon at radius `d` and angle `sigma` from the base x axis runs parallel to the
    backbone through every segment up to its own, where it ends. On a CC arc it lies on
    the offset arc of curvature radius `1/kappa - d cos(sigma - phi)`, so in segment `k`
    it is shorter than the backbone by exactly

        L_k kappa_k d cos(sigma - phi_k) = L_k d (u_ky cos sigma - u_kx sin sigma),

    linear in `u`. Tendons of segment `j` pass through segments `1..j`.

    **Arguments:**

    - `u`: `(segments, 2)` curvature vectors [1/m]; `lengths`: `(segments,)` [m].
    - `radius`: distance `d` of the tendon holes from the backbone [m].
    - `angles`: `(tendons,)` hole angles `sigma` [rad] (the same in every segment).

    **Returns:**

    `(segments, tendons)` shortening [m] of the tendons that end at each segment
    (positive = pulled).
    """
    angles = jnp.asarray(angles)
    per_segment = lengths[:, None] * radius * (u[:, 1:2] * jnp.cos(angles) - u[:, 0:1] * jnp.sin(angles))
    return jnp.cumsum(per_segment, axis=0)


def peripheral_curvature(shortening: Float[Array, "segments tendons"], lengths, radius, angles):
    """The inverse of `peripheral_length_change` (least squares per segment, exact for
    `n >= 3` holes evenly spaced): tendon shortening [m] to curvature vectors [1/m]."""
    angles = jnp.asarray(angles)
    # Segment k's own bending is the difference of consecutive tendon sets.
    own = jnp.diff(shortening, axis=0, prepend=jnp.zeros_like(shortening[:1]))
    n = angles.shape[0]
    scale = 2.0 / (n * lengths * radius)
    uy = scale * (own @ jnp.cos(angles))
    ux = -scale * (own @ jnp.sin(angles))
    return jnp.stack([ux, uy], axis=-1)
