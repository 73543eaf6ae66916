"""Product of exponentials (Murray, Li & Sastry) for the MINIR-II segment (seed 002,
eqs. 8-22).

Frames. The seed puts the backbone along its y axis (Fig. 5); the library puts it along
z. We use the seed's frame rotated by +90 deg about x: `x = x_seed`, `y = -z_seed`,
`z = y_seed`. Then the seed's joints become, for one segment,

- joint 1: revolute about `-y` (seed: z) through the centre of disk a, angle `theta_1`;
- joint 2: revolute about `x` through the centre of disk a, angle `theta_2`;
- joint 3: prismatic along `z` (seed: y), `d_3` (the chord from disk a to disk b);
- joints 4, 5: as 1, 2 but through the centre of disk b, with `theta_4 = theta_1`,
  `theta_5 = theta_2` (the virtual joints that give disk b its CC orientation);

and the seed's bending-plane angle `delta` (eqs. 4-6; the bending direction is
`(cos delta, -sin delta)` in the seed's (x, z)) is our `phi` exactly. With the reference
configuration `g_st(0) = Trans(d_3 e_z)` (eq. 15, the prismatic variable set to 0 as the
seed does in eq. 12), eq. 8 gives `g = G Trans(d_3 e_z) G` with `G = R_y(-theta_1)
R_x(theta_2)`, whose entries are those of eq. 16 in the new axes.

Joint variables from the arc (eqs. 5-7). Disk b lies on the chord at half the bending
angle, `theta = S kappa / 2`: chord direction `(sin theta cos delta, sin theta sin delta,
cos theta)` and `G e_z = (-sin theta_1 cos theta_2, -sin theta_2, cos theta_1 cos
theta_2)`; equating them,

    theta_2 = asin(-sin theta sin delta)                       (eq. 6)
    theta_1 = atan2(-sin theta cos delta, cos theta)           (eq. 5, branch-corrected)
    d_3 = 2 R sin theta = S sin(theta) / theta                 (eq. 7)

Eq. 5 as printed, `atan(1 / (tan theta cos delta)) - pi/2`, equals this only for
`cos delta > 0`; for `cos delta < 0` it is off by `-pi` (the Fig. 6 sweep needs every
`delta`). We evaluate `sin theta cos delta = sinc(theta) * S kappa_x / 2` (and likewise
for `y`) from the curvature components, so nothing divides by `kappa` and the joints are
smooth at `kappa = 0`.

The position of disk b is exactly that of the CC arc. Its orientation `G^2` equals the CC
rotation (about the bending axis by `2 theta`) only for `delta` a multiple of 90 deg; in
between `G^2` carries a twist about the tangent of order `theta^2 sin(2 delta)` (measured
in the tests and the notebook). The seed's model is the product of exponentials;
`MinirII(kinematics="arc")` uses the CC rotation instead.
"""

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._lie import hat, rot_x, rot_y, sinc_sq, transform

_EX = jnp.array([1.0, 0.0, 0.0])
_MY = jnp.array([0.0, -1.0, 0.0])
_EZ = jnp.array([0.0, 0.0, 1.0])


def twist_exp(omega: Float[Array, "3"], v: Float[Array, "3"], theta) -> Float[Array, "4 4"]:
    """`exp(hat(xi) theta)` of a unit-rotation twist `xi = (v, omega)` (eq. 9) or, with
    `omega = 0`, of a prismatic one (eq. 10)."""
    W = hat(omega)
    R = jnp.eye(3) + jnp.sin(theta) * W + (1 - jnp.cos(theta)) * (W @ W)
    rotational = jnp.dot(omega, omega) > 0
    p_rev = (jnp.eye(3) - R) @ jnp.cross(omega, v) + omega * jnp.dot(omega, v) * theta
    p = jnp.where(rotational, p_rev, v * theta)
    return transform(R, p)


def revolute_twist(omega, q) -> Float[Array, "6"]:
    """`xi = (-omega x q, omega)` of a revolute joint through the point `q` (eq. 13)."""
    omega, q = jnp.asarray(omega), jnp.asarray(q)
    return jnp.concatenate([-jnp.cross(omega, q), omega])


def adjoint(g: Float[Array, "4 4"]) -> Float[Array, "6 6"]:
    """`Ad_g` acting on twists `(v, omega)`."""
    R, p = g[:3, :3], g[:3, 3]
    top = jnp.concatenate([R, hat(p) @ R], axis=1)
    bottom = jnp.concatenate([jnp.zeros((3, 3)), R], axis=1)
    return jnp.concatenate([top, bottom], axis=0)


def segment_joints(alpha: Float[Array, "2"], length) -> Float[Array, "3"]:
    """`(theta_1, theta_2, d_3)` [rad, rad, m] of one segment from its arc-angle vector
    `alpha = S (kappa_x, kappa_y)` [rad] (eqs. 5-7, see the module docstring)."""
    t = 0.25 * (alpha[0] ** 2 + alpha[1] ** 2)  # theta^2, theta = S kappa / 2
    sc = sinc_sq(t)
    cos_theta = jnp.cos(jnp.sqrt(jnp.where(t > 0, t, 1.0)))
    cos_theta = jnp.where(t > 0, cos_theta, 1.0 - 0.5 * t)
    sx, sy = 0.5 * sc * alpha[0], 0.5 * sc * alpha[1]  # sin(theta) cos/sin(delta)
    theta1 = jnp.arctan2(-sx, cos_theta)
    theta2 = jnp.arcsin(-sy)
    return jnp.stack([theta1, theta2, length * sc])


def joint_twists(d3: Float[Array, " segments"]) -> Float[Array, "joints 6"]:
    """The `5 * segments` twists of the whole robot in its reference configuration
    (eqs. 11-13 and 18-20): per segment, joints 1, 2 at the centre of disk a, the
    prismatic joint 3, joints 4, 5 at the centre of disk b, the disks stacked along z."""
    zero = jnp.zeros(3)
    rows = []
    base = jnp.zeros(())
    for k in range(d3.shape[0]):
        qa = base * _EZ
        qb = (base + d3[k]) * _EZ
        rows += [
            revolute_twist(_MY, qa),
            revolute_twist(_EX, qa),
            jnp.concatenate([_EZ, zero]),
            revolute_twist(_MY, qb),
            revolute_twist(_EX, qb),
        ]
        base = base + d3[k]
    return jnp.stack(rows)


def _joint_values(psi: Float[Array, "segments 3"]) -> Float[Array, " joints"]:
    # The prismatic variable is 0: d_3 sits in the reference configuration (eq. 12).
    t1, t2 = psi[:, 0], psi[:, 1]
    return jnp.stack([t1, t2, jnp.zeros_like(t1), t1, t2], axis=1).reshape(-1)


def poe_frames(psi: Float[Array, "segments 3"]) -> Float[Array, "disks 4 4"]:
    """Disk frames `(segments + 1, 4, 4)` [m] by the product of exponentials (eq. 8),
    from the joint variables `psi[k] = (theta_1, theta_2, d_3)` of every segment."""
    d3 = psi[:, 2]
    xis = joint_twists(d3)
    values = _joint_values(psi)
    g = jnp.eye(4)
    frames = [g]
    offset = jnp.zeros(())
    for k in range(psi.shape[0]):
        for j in range(5):
            i = 5 * k + j
            g = g @ twist_exp(xis[i, 3:], xis[i, :3], values[i])
        offset = offset + d3[k]
        # g_st(0) of disk b of segment k: the disks stacked along z (eq. 15).
        frames.append(g @ transform(jnp.eye(3), offset * _EZ))
    return jnp.stack(frames)


def segment_transforms(psi: Float[Array, "segments 3"]) -> Float[Array, "disks 4 4"]:
    """The same disk frames as `poe_frames`, from the closed form of eq. 16,
    `g = G Trans(d_3 e_z) G`, `G = R_y(-theta_1) R_x(theta_2)`: a much smaller graph
    (faster to compile and to differentiate), tested against the product of
    exponentials."""
    t1, t2, d3 = psi[:, 0], psi[:, 1], psi[:, 2]
    G = rot_y(-t1) @ rot_x(t2)
    local = transform(G @ G, d3[:, None] * G[:, :, 2])
    frames = [jnp.eye(4, dtype=psi.dtype)]
    for k in range(psi.shape[0]):
        frames.append(frames[-1] @ local[k])
    return jnp.stack(frames)


def spatial_jacobian(psi: Float[Array, "segments 3"]) -> Float[Array, "6 dofs"]:
    """The spatial Jacobian `(6, 3 * segments)` of the tip with respect to
    `psi = (theta_1, theta_2, d_3)` of every segment (eqs. 17-22).

    Column `i` of the 15-joint Jacobian is `xi'_i = Ad_{exp(xi_1 th_1) ... exp(xi_{i-1}
    th_{i-1})} xi_i` (eq. 17); as `theta_4 = theta_1` and `theta_5 = theta_2`, the
    columns of joints 1 and 4 (2 and 5) add up (eq. 22). The prismatic column is the
    translation along the current chord, `(G e_z, 0)`. Twists are `(v, omega)` with
    `v = dp/dt - omega x p` (spatial velocity), so the wrench dual to it is
    `(F, p x F + M)` for a force `F` and moment `M` at the tip `p`.
    """
    d3 = psi[:, 2]
    xis = joint_twists(d3)
    values = _joint_values(psi)
    g = jnp.eye(4)
    cols = []
    for i in range(xis.shape[0]):
        cols.append(adjoint(g) @ xis[i])
        g = g @ twist_exp(xis[i, 3:], xis[i, :3], values[i])
    cols = jnp.stack(cols, axis=1).reshape(6, -1, 5)
    return jnp.stack([cols[:, :, 0] + cols[:, :, 3], cols[:, :, 1] + cols[:, :, 4], cols[:, :, 2]], axis=2).reshape(
        6, -1
    )


def bending_angle_sq(psi_k: Float[Array, "3"]) -> Float[Array, ""]:
    """`theta^2` of one segment from `(theta_1, theta_2)`: `cos theta = cos theta_1 cos
    theta_2` (the chord's angle to the tangent), written smoothly at 0."""
    s1, c1, s2, c2 = jnp.sin(psi_k[0]), jnp.cos(psi_k[0]), jnp.sin(psi_k[1]), jnp.cos(psi_k[1])
    n2 = (s1 * c2) ** 2 + s2**2  # sin^2 theta
    c = c1 * c2
    small = n2 < 1e-12
    s = jnp.sqrt(jnp.where(small, 1.0, n2))
    ratio = jnp.where(small, 1.0 + n2 / 6.0, jnp.arctan2(s, c) / s)  # theta / sin theta
    return n2 * ratio**2


def elastic_energy(psi: Float[Array, "segments 3"], rigidity, lengths) -> Float[Array, ""]:
    """`E_e = sum_k int beta/2 (d(2 theta)/ds)^2 ds = sum_k 2 beta_k theta_k^2 / S_k` [J]
    (section V: the tangent turns by `2 theta` over the arc length `S` at a constant
    rate); `dE/dtheta_1 = 4 beta theta_1 / S` in planar bending (eq. 23)."""
    th2 = jax.vmap(bending_angle_sq)(psi)
    return jnp.sum(2.0 * rigidity * th2 / lengths)


def tip_generalized_forces(psi, tip_force, tip_moment, rigidity, lengths):
    """`tau = J^T W + grad E_e` (eq. 23): the joint efforts `(segments, 3)` [N m, N m, N]
    that hold the robot at `psi` against a tip force `F` [N] and moment `M` [N m] (base
    frame) and its own elasticity. `W = (F, p x F + M)` is the spatial wrench dual to
    `spatial_jacobian` (see there); the `d_3` entry of `grad E_e` is 0, the arc length
    being constant (section III)."""
    J = spatial_jacobian(psi)
    p = poe_frames(psi)[-1, :3, 3]
    wrench = jnp.concatenate([tip_force, jnp.cross(p, tip_force) + tip_moment])
    grad_e = jax.grad(elastic_energy)(psi, rigidity, lengths).at[:, 2].set(0.0)
    return (J.T @ wrench).reshape(psi.shape) + grad_e
