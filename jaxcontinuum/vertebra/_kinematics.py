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

from .._lie import (
    arc_frame,
    cosc_sq,
    cosc_sq_derivative,
    hat,
    rot_z,
    sinc3_sq,
    sinc_sq_derivative,
)


def arc_transform(u: Float[Array, " k"], length: Float[Array, ""]) -> tuple[Float[Array, "3 3"], Float[Array, "3"]]:
    """Rotation and position of the distal disk of one vertebra in its proximal frame.

    **Arguments:**

    - `u`: `(2,)` bending rotation vector `(ux, uy)` [rad], or `(3,)` with the twist
      `eps` [rad] last.
    - `length`: arc length of the vertebra [m].

    **Returns:**

    `(R (3, 3), d (3,) [m])`, eqs. 1 and 4 (the constant-curvature arc of `_lie.arc_frame`).
    """
    R, d = arc_frame(u[:2], length)
    if u.shape[0] == 3:
        R = R @ rot_z(u[2])
    return R, d


def arc_point(u: Float[Array, " k"], length: Float[Array, ""], s: float) -> Float[Array, "3"]:
    """The backbone point at the fraction `s` in [0, 1] of a vertebra's arc [m]."""
    return arc_transform(u[:2] * s, length * s)[1]


def arc_jacobians(u: Float[Array, " k"], length: Float[Array, ""]):
    """Closed-form Jacobians of `arc_transform` with respect to `u`.

    **Returns:** `(dd (3, k) [m/rad], jw (3, k))`: the derivative of the disk centre and
    the angular-velocity Jacobian, `dR/du_k R^T = hat(jw[:, k])`, both in the proximal
    frame. For the bending part `jw` is the left Jacobian of SO(3),
    `J_l(w) = I + b hat(w) + c hat(w)^2` with `b = (1 - cos t)/t^2`,
    `c = (t - sin t)/t^3 = (1 - a)/t^2`; a twist `eps` turns about the distal disk's
    axis, `Exp(w) e3`. (Hand-written because nested forward-mode Jacobians made the
    compiled Newton solve several times larger; `tests/models/test_snake_model.py` checks these
    against `jax.jacfwd`.)
    """
    ux, uy = u[0], u[1]
    theta2 = ux * ux + uy * uy
    b = cosc_sq(theta2)
    da, db = sinc_sq_derivative(theta2), cosc_sq_derivative(theta2)
    c = sinc3_sq(theta2)
    w = jnp.stack([ux, uy, jnp.zeros_like(ux)])
    W = hat(w)
    Jl = jnp.eye(3, dtype=u.dtype) + b * W + c * (W @ W)
    # d = l (b uy, -b ux, a); d(theta^2)/du = 2 (ux, uy).
    g = 2.0 * jnp.stack([ux, uy])
    dd = length * jnp.stack(
        [
            db * uy * g + jnp.stack([jnp.zeros_like(b), b]),
            -db * ux * g - jnp.stack([b, jnp.zeros_like(b)]),
            da * g,
        ]
    )  # (3, 2)
    jw = Jl[:, :2]
    if u.shape[0] == 3:
        R, _ = arc_frame(u[:2], length)
        dd = jnp.concatenate([dd, jnp.zeros((3, 1), u.dtype)], axis=1)
        jw = jnp.concatenate([jw, R[:, 2:3]], axis=1)
    return dd, jw
