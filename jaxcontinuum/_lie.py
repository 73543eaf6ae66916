"""Rotations, once for the whole package: hat/vee maps, elementary rotations, unit
quaternions, homogeneous transforms, the coefficients of the SO(3) exponential (sinc
series) and the constant-curvature arc frame.

Quaternions are stored scalar-first, `(w, x, y, z)`, and act on body-frame vectors
so that `R(h) @ x_body = x_world`.
"""

import jax.numpy as jnp
from jaxtyping import Array, Float


def hat(x: Float[Array, "*batch 3"]) -> Float[Array, "*batch 3 3"]:
    """The skew-symmetric matrix with `hat(x) @ y == cross(x, y)`."""
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    zero = jnp.zeros_like(x0)
    return jnp.stack(
        [
            jnp.stack([zero, -x2, x1], axis=-1),
            jnp.stack([x2, zero, -x0], axis=-1),
            jnp.stack([-x1, x0, zero], axis=-1),
        ],
        axis=-2,
    )


def vee(m: Float[Array, "*batch 3 3"]) -> Float[Array, "*batch 3"]:
    """Inverse of `hat` (of the skew part of `m`)."""
    return 0.5 * jnp.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )


def quat_to_rot(h: Float[Array, "*batch 4"]) -> Float[Array, "*batch 3 3"]:
    """Rotation matrix of a quaternion, normalising it first (so that integration drift
    of |h| never reaches the frames)."""
    h = h / jnp.linalg.norm(h, axis=-1, keepdims=True)
    w, x, y, z = h[..., 0], h[..., 1], h[..., 2], h[..., 3]
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def quat_derivative(h: Float[Array, "4"], u: Float[Array, "3"]) -> Float[Array, "4"]:
    """`h' = h ⊗ (0, u) / 2`: the quaternion form of `R' = R hat(u)` (u in the body frame)."""
    w, x, y, z = h[0], h[1], h[2], h[3]
    u0, u1, u2 = u[0], u[1], u[2]
    return 0.5 * jnp.stack(
        [
            -x * u0 - y * u1 - z * u2,
            w * u0 + y * u2 - z * u1,
            w * u1 + z * u0 - x * u2,
            w * u2 + x * u1 - y * u0,
        ]
    )


def identity_quat(dtype=None) -> Float[Array, "4"]:
    return jnp.array([1.0, 0.0, 0.0, 0.0], dtype=dtype)


def transform(R: Float[Array, "*batch 3 3"], p: Float[Array, "*batch 3"]) -> Float[Array, "*batch 4 4"]:
    """Homogeneous 4 x 4 transforms from rotations and positions."""
    top = jnp.concatenate([R, p[..., :, None]], axis=-1)
    bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0], dtype=R.dtype), top.shape[:-2] + (1, 4))
    return jnp.concatenate([top, bottom], axis=-2)


def inv3(m: Float[Array, "*batch 3 3"]) -> Float[Array, "*batch 3 3"]:
    """Inverse of 3 x 3 matrices by the adjugate: elementwise arithmetic only.

    Used instead of `jnp.linalg.solve` inside the rod's vector field: under `vmap`, LAPACK
    solves of many tiny matrices are a batched library call per vector-field evaluation,
    while this fuses with the surrounding arithmetic across the batch.
    """
    a, b, c = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    d, e, f = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    g, h, i = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    adj = jnp.stack(
        [
            jnp.stack([A, c * h - b * i, b * f - c * e], axis=-1),
            jnp.stack([B, a * i - c * g, c * d - a * f], axis=-1),
            jnp.stack([C, b * g - a * h, a * e - b * d], axis=-1),
        ],
        axis=-2,
    )
    return adj / det[..., None, None]


def solve_blocks(
    p: Float[Array, "3 3"],
    q: Float[Array, "3 3"],
    r: Float[Array, "3 3"],
    s: Float[Array, "3 3"],
    b1: Float[Array, "3"],
    b2: Float[Array, "3"],
) -> tuple[Float[Array, "3"], Float[Array, "3"]]:
    """Solve `[[p, q], [r, s]] [x1; x2] = [b1; b2]` by the Schur complement of `p`.

    Exact in exact arithmetic; numerically sound when `p` is well conditioned and
    dominates the coupling, as for the rod's `K_se + A` (shear/extension stiffness,
    ~1e4-1e5 N, against tendon terms of ~tau) and for `I - dz/dz` at an interface.
    """
    p_inv = inv3(p)
    pq = p_inv @ q
    pb = p_inv @ b1
    x2 = inv3(s - r @ pq) @ (b2 - r @ pb)
    x1 = pb - pq @ x2
    return x1, x2


# ---- elementary rotations ------------------------------------------------------------


def _rotation(t, rows):
    c, s = jnp.cos(t), jnp.sin(t)
    o, z = jnp.ones_like(t), jnp.zeros_like(t)
    names = {"c": c, "s": s, "-s": -s, "1": o, "0": z}
    return jnp.stack([jnp.stack([names[e] for e in row], -1) for row in rows], -2)


def rot_x(t: Float[Array, "*batch"]) -> Float[Array, "*batch 3 3"]:
    """Rotation by `t` [rad] about the x axis."""
    return _rotation(t, (("1", "0", "0"), ("0", "c", "-s"), ("0", "s", "c")))


def rot_y(t: Float[Array, "*batch"]) -> Float[Array, "*batch 3 3"]:
    """Rotation by `t` [rad] about the y axis."""
    return _rotation(t, (("c", "0", "s"), ("0", "1", "0"), ("-s", "0", "c")))


def rot_z(t: Float[Array, "*batch"]) -> Float[Array, "*batch 3 3"]:
    """Rotation by `t` [rad] about the z axis."""
    return _rotation(t, (("c", "-s", "0"), ("s", "c", "0"), ("0", "0", "1")))


# ---- the coefficients of the SO(3) exponential, as functions of t = x^2 ---------------
#
# Each is evaluated by its Taylor series below a switch and by its closed form above it,
# with the "double where" (the closed form sees only safe arguments), so that values and
# derivatives of every order are finite at x = 0.


def _series(t, c0, c1, c2, c3):
    return c0 + t * (c1 + t * (c2 + t * c3))


def _safe(t, exact, series, switch):
    small = t < switch
    # Evaluate the exact branch only where it is safe, so its gradient never sees 0/0.
    t_safe = jnp.where(small, 1.0, t)
    return jnp.where(small, series(t), exact(t_safe))


# Below t = 1e-4 the series to t^3 is exact to rounding in float64 (the first neglected
# term, t^4 / 9!, is below 3e-22); the closed forms of sinc and cosc do not cancel there.
_SMALL = 1e-4


def sinc_sq(t: Float[Array, "*b"]) -> Float[Array, "*b"]:
    """`sin(x) / x` as a function of `t = x^2` (smooth at 0)."""
    return _safe(
        t,
        lambda t: jnp.sin(jnp.sqrt(t)) / jnp.sqrt(t),
        lambda t: _series(t, 1.0, -1 / 6, 1 / 120, -1 / 5040),
        _SMALL,
    )


def cosc_sq(t: Float[Array, "*b"]) -> Float[Array, "*b"]:
    """`(1 - cos x) / x^2` as a function of `t = x^2`; written as `2 sin^2(x/2) / x^2`
    to avoid cancellation."""
    return _safe(
        t,
        lambda t: 2.0 * jnp.sin(0.5 * jnp.sqrt(t)) ** 2 / t,
        lambda t: _series(t, 0.5, -1 / 24, 1 / 720, -1 / 40320),
        _SMALL,
    )


def sinc3_sq(t: Float[Array, "*b"]) -> Float[Array, "*b"]:
    """`(x - sin x) / x^3 = (1 - sinc x) / x^2` as a function of `t = x^2`."""
    return _safe(
        t,
        lambda t: (jnp.sqrt(t) - jnp.sin(jnp.sqrt(t))) / (t * jnp.sqrt(t)),
        lambda t: _series(t, 1 / 6, -1 / 120, 1 / 5040, -1 / 362880),
        # The exact form cancels (relative error ~6 eps / x^2), so switch later: at
        # x^2 = 1e-2 the first neglected term, x^8 / 11!, is 2.5e-16 of the value.
        1e-2,
    )


# The derivatives' closed forms cancel (relative error ~3 eps / t and ~12 eps / t), so
# they switch at t = 1e-2 too, where their series to t^3 are exact to rounding (the
# first neglected terms, 5 t^4 / 11! and 5 t^4 / 12!, are below 1e-14 of the values).


def sinc_sq_derivative(t: Float[Array, "*b"]) -> Float[Array, "*b"]:
    """`d sinc_sq / dt`: `(x cos x - sin x) / (2 x^3)` with `t = x^2`."""

    def exact(t):
        x = jnp.sqrt(t)
        return (x * jnp.cos(x) - jnp.sin(x)) / (2.0 * t * x)

    return _safe(t, exact, lambda t: _series(t, -1 / 6, 2 / 120, -3 / 5040, 4 / 362880), 1e-2)


def cosc_sq_derivative(t: Float[Array, "*b"]) -> Float[Array, "*b"]:
    """`d cosc_sq / dt`: `(x sin x - 2 (1 - cos x)) / (2 x^4)` with `t = x^2`."""

    def exact(t):
        x = jnp.sqrt(t)
        return (x * jnp.sin(x) - 4.0 * jnp.sin(0.5 * x) ** 2) / (2.0 * t * t)

    return _safe(t, exact, lambda t: _series(t, -1 / 24, 2 / 720, -3 / 40320, 4 / 3628800), 1e-2)


# ---- the constant-curvature arc ------------------------------------------------------


def arc_frame_components(wx, wy, length):
    """The end frame of a constant-curvature arc, entry by entry.

    The arc of length `length` [m] starts along z and turns its frame by the rotation
    vector `w = (wx, wy, 0)` [rad] (`w = L u` for the curvature vector `u` [1/m]); its end
    frame is `exp(L [hat(u), e3])` (Webster & Jones 2010):

        R = I + A W + B W^2,   p = L (B wy, -B wx, A),   W = hat(w), x = |w|,
        A = sin x / x,   B = (1 - cos x) / x^2.

    **Returns:** `(R, p)` as nested tuples `((R00, R01, R02), ...)` and `(p0, p1, p2)` of
    arrays shaped like `wx`: no 3 x 3 products, so that under `vmap` every operation is
    elementwise over the batch.
    """
    t = wx * wx + wy * wy
    A, B = sinc_sq(t), cosc_sq(t)
    Bxy = B * wx * wy
    R = (
        (1.0 - B * wy * wy, Bxy, A * wy),
        (Bxy, 1.0 - B * wx * wx, -A * wx),
        (-A * wy, A * wx, 1.0 - B * t),
    )
    p = (length * B * wy, -length * B * wx, length * A)
    return R, p


def arc_frame(w: Float[Array, "*batch 2"], length) -> tuple[Float[Array, "*batch 3 3"], Float[Array, "*batch 3"]]:
    """`arc_frame_components` as arrays: `(R (..., 3, 3), p (..., 3) [m])` of the arcs with
    rotation vectors `w = (wx, wy)` [rad] and lengths `length` [m] (broadcast)."""
    w = jnp.asarray(w)
    length = jnp.asarray(length, dtype=w.dtype)
    R, p = arc_frame_components(w[..., 0], w[..., 1], length)
    R = jnp.stack([jnp.stack(jnp.broadcast_arrays(*row), -1) for row in R], -2)
    return R, jnp.stack(jnp.broadcast_arrays(*p), -1)
