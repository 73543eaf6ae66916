"""Rotations: hat/vee maps, unit quaternions and homogeneous transforms.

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
    bottom = jnp.broadcast_to(
        jnp.array([0.0, 0.0, 0.0, 1.0], dtype=R.dtype), top.shape[:-2] + (1, 4)
    )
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
    p: Float[Array, "3 3"], q: Float[Array, "3 3"], r: Float[Array, "3 3"], s: Float[Array, "3 3"],
    b1: Float[Array, "3"], b2: Float[Array, "3"],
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
