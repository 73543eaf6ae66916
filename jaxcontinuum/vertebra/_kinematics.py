"""Constant-curvature kinematics of one vertebra (seed 003, eqs. 1-4).

A vertebra of length `l` bends with constant curvature. We describe its bending by the
rotation vector `u = (ux, uy, 0)` of its distal disk relative to its proximal disk (in
the proximal frame): the arc bends towards the direction `(cos phi, sin phi, 0)` with

    theta = |u|,   (cos phi, sin phi) = (uy, -ux) / theta,

so that `Exp(u) = Rz(phi) Ry(theta) Rz(-phi)` (eq. 4) and the disk centre is

    d = l [ (1 - cos theta) / theta^2 (uy, -ux),  sin theta / theta ]            (eq. 1)

which is eq. 1 with `r = l / theta`. The seed's curvatures (beta "along x", Gamma
"along y", eqs. 2-3, `phi = atan2(Gamma, beta)`) are `beta = uy / l`, `Gamma = -ux / l`.
Written with `sin(theta)/theta` and `(1 - cos theta)/theta^2` the map is smooth at the
straight configuration (eq. 1 itself divides by the curvature), which Newton and the
implicit function theorem need: the straight robot is the start of every solve.

An optional twist `eps` about the distal disk's axis (eq. 33) is applied after the
bending: `R = Exp(ux, uy, 0) Rz(eps)`; it does not move the disk centre.
"""

import jax.numpy as jnp
from jaxtyping import Array, Float

# Below this theta^2 the Taylor series (to theta^4) is exact to rounding in float64.
_SMALL = 1e-6


def _sinc_and_versine(theta2):
    """`sin(t)/t` and `(1 - cos t)/t^2` of `t = sqrt(theta2)`, smooth at 0."""
    small = theta2 < _SMALL
    safe = jnp.where(small, 1.0, theta2)
    t = jnp.sqrt(safe)
    a = jnp.where(small, 1.0 - theta2 / 6.0 + theta2**2 / 120.0, jnp.sin(t) / t)
    b = jnp.where(small, 0.5 - theta2 / 24.0 + theta2**2 / 720.0, (1.0 - jnp.cos(t)) / safe)
    return a, b


def hat(w: Float[Array, "3"]) -> Float[Array, "3 3"]:
    z = jnp.zeros_like(w[0])
    return jnp.array([[z, -w[2], w[1]], [w[2], z, -w[0]], [-w[1], w[0], z]])


def arc_transform(
    u: Float[Array, " k"], length: Float[Array, ""]
) -> tuple[Float[Array, "3 3"], Float[Array, "3"]]:
    """Rotation and position of the distal disk of one vertebra in its proximal frame.

    **Arguments:**

    - `u`: `(2,)` bending rotation vector `(ux, uy)` [rad], or `(3,)` with the twist
      `eps` [rad] last.
    - `length`: arc length of the vertebra [m].

    **Returns:**

    `(R (3, 3), d (3,) [m])`, eqs. 1 and 4.
    """
    ux, uy = u[0], u[1]
    theta2 = ux * ux + uy * uy
    a, b = _sinc_and_versine(theta2)
    w = jnp.stack([ux, uy, jnp.zeros_like(ux)])
    W = hat(w)
    R = jnp.eye(3, dtype=u.dtype) + a * W + b * (W @ W)
    if u.shape[0] == 3:
        c, s = jnp.cos(u[2]), jnp.sin(u[2])
        z, o = jnp.zeros_like(c), jnp.ones_like(c)
        R = R @ jnp.array([[c, -s, z], [s, c, z], [z, z, o]])
    d = length * jnp.stack([b * uy, -b * ux, a])
    return R, d


def arc_point(u: Float[Array, " k"], length: Float[Array, ""], s: float) -> Float[Array, "3"]:
    """The backbone point at the fraction `s` in [0, 1] of a vertebra's arc [m]."""
    return arc_transform(u[:2] * s, length * s)[1]


def _derivatives(theta2):
    """d/d(theta^2) of `sin(t)/t` and `(1 - cos t)/t^2`, smooth at 0."""
    small = theta2 < _SMALL
    safe = jnp.where(small, 1.0, theta2)
    t = jnp.sqrt(safe)
    s, c = jnp.sin(t), jnp.cos(t)
    da = jnp.where(small, -1.0 / 6.0 + theta2 / 60.0, (t * c - s) / (2.0 * safe * t))
    db = jnp.where(small, -1.0 / 24.0 + theta2 / 360.0,
                   (t * s - 2.0 * (1.0 - c)) / (2.0 * safe * safe))
    return da, db


def arc_jacobians(u: Float[Array, " k"], length: Float[Array, ""]):
    """Closed-form Jacobians of `arc_transform` with respect to `u`.

    **Returns:** `(dd (3, k) [m/rad], jw (3, k))`: the derivative of the disk centre and
    the angular-velocity Jacobian, `dR/du_k R^T = hat(jw[:, k])`, both in the proximal
    frame. For the bending part `jw` is the left Jacobian of SO(3),
    `J_l(w) = I + b hat(w) + c hat(w)^2` with `b = (1 - cos t)/t^2`,
    `c = (t - sin t)/t^3 = (1 - a)/t^2`; a twist `eps` turns about the distal disk's
    axis, `Exp(w) e3`. (Hand-written because nested forward-mode Jacobians made the
    compiled Newton solve several times larger; `tests/test_snake_model.py` checks these
    against `jax.jacfwd`.)
    """
    ux, uy = u[0], u[1]
    theta2 = ux * ux + uy * uy
    a, b = _sinc_and_versine(theta2)
    da, db = _derivatives(theta2)
    # c = (1 - a) / theta^2 = 1/6 - theta^2/120 + ..., smooth at 0.
    small = theta2 < _SMALL
    c = jnp.where(small, 1.0 / 6.0 - theta2 / 120.0 + theta2**2 / 5040.0,
                  (1.0 - a) / jnp.where(small, 1.0, theta2))
    w = jnp.stack([ux, uy, jnp.zeros_like(ux)])
    W = hat(w)
    Jl = jnp.eye(3, dtype=u.dtype) + b * W + c * (W @ W)
    # d = l (b uy, -b ux, a); d(theta^2)/du = 2 (ux, uy).
    g = 2.0 * jnp.stack([ux, uy])
    dd = length * jnp.stack([
        db * uy * g + jnp.stack([jnp.zeros_like(b), b]),
        -db * ux * g - jnp.stack([b, jnp.zeros_like(b)]),
        da * g,
    ])  # (3, 2)
    jw = Jl[:, :2]
    if u.shape[0] == 3:
        R = jnp.eye(3, dtype=u.dtype) + a * W + b * (W @ W)
        dd = jnp.concatenate([dd, jnp.zeros((3, 1), u.dtype)], axis=1)
        jw = jnp.concatenate([jw, R[:, 2:3]], axis=1)
    return dd, jw
