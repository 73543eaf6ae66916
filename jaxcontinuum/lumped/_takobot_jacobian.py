"""The TakoBot residual's Jacobian, assembled from its structure (no forward mode).

The residual is `-grad V / (k L^2)` in the unknowns (see `_takobot.py`), so its Jacobian
is `-S H S / (k L^2)`, with `H` the Hessian of the potential energy in the physical
coordinates `q` (joint angles [rad], disc twists [rad], slides [m]) and `S` the scale of
each unknown (`L` for a slide, 1 for an angle). The energy splits three ways:

1. **Springs, the wires' path lengths, twist springs: local.** A chord between disc
   `j - 1` and disc `j`, expressed in the frame `R_{j-1}` of rod `j - 1`, is

       c_w = (L - l_{j-1}) e_z + l_j Q e_z + Q R_z(psi_j) r_w - R_z(psi_{j-1}) r_w,
       Q = R_y(theta_y,j) R_x(theta_x,j)

   (for `j = 1`: `L - l_0` is the base offset and `psi_0 = 0`). Lengths do not change
   under rotation, so every spring energy and every wire's path length in gap `j`
   depends only on `z_j = (theta_x,j, theta_y,j, l_{j-1}, l_j, psi_{j-1}, psi_j)`. Their
   Hessian is the sum over gaps of one 6 x 6 block each (`jax.hessian` of a 6-variable
   function, vmapped over the gaps), scattered into place: a banded matrix in the
   per-unit ordering.
2. **Wires: banded plus rank 8.** The pretension energy `k_p c_w^2 / 2` with
   `c_w = u_p0 + (+-s + P_w - P_w0) / 2` has the Hessian
   `f_w d^2 P_w + (k_p / 4) grad P_w grad P_w^T` (`f_w = k_p c_w / 2` the tension): the
   first is local (part 1, with the tension as a weight), the second is `(k_p/4) G^T G`
   with `G` the `8 x n` gradients of the path lengths, assembled from the same blocks.
3. **Gravity: dense, rank-structured.** `V_g = -sum_k m_k g . x_k` over disc centres,
   rod midpoints and the payload. For revolute axes `alpha` before `beta` in the chain
   (unit vectors `w`, through the joint `u_beta`) and a point distal of both,
   `d^2 x / dq_alpha dq_beta = w_alpha x (w_beta x (x - u_beta))`, so
   `H_ab = -(g x w_alpha) . (w_beta x D_beta)` with `D_beta = sum_{k distal} m_k (x_k -
   u_beta)` the first mass moment distal of the joint (reverse cumulative sums). A slide
   moves only its disc: `d^2 x / dq_alpha dl_j = w_alpha x z_j` for the joints up to `j`,
   and `d^2 x / dl^2 = 0`.

Everything is O(n) vectorised work except the O(n^2) outer products of part 3 and the
`8 x n` product of part 2; checked against `jax.jacfwd` of the residual in the tests.
"""

import jax
import jax.numpy as jnp
import numpy as np

from .._lie import rot_x, rot_y, rot_z
from ._wires import WIRE_ANGLES


def _local_indices(model) -> np.ndarray:
    """(n, 6) index of each local variable of gap j in the unknowns; `N` (dropped in
    the scatter) where the variable is fixed."""
    n = model.num_units
    big = model.num_unknowns
    nt = int(model._twist_free.sum())
    twist_idx = np.full(n, big)
    twist_idx[model._twist_free] = 2 * n + np.arange(nt)
    slide_idx = np.full(n, big)
    slide_idx[model._slide_free] = 2 * n + nt + np.arange(int(model._slide_free.sum()))
    j = np.arange(n)
    prev_slide = np.concatenate([[big], slide_idx[:-1]])
    prev_twist = np.concatenate([[big], twist_idx[:-1]])
    return np.stack([j, n + j, prev_slide, slide_idx, prev_twist, twist_idx], -1)


def _scales(model, dtype):
    n = model.num_units
    nt = int(model._twist_free.sum())
    ns = int(model._slide_free.sum())
    return jnp.concatenate([jnp.ones(2 * n + nt, dtype), jnp.full(ns, model.segment_length, dtype)])


def _local_lengths(z, model):
    """(8,) eyelet-to-eyelet lengths of one gap from its local variables z (6,)."""
    tx, ty, l_prev, l, psi_prev, psi = z
    dtype = z.dtype
    r = model.eyelet_radius * jnp.stack([jnp.cos(WIRE_ANGLES), jnp.sin(WIRE_ANGLES), jnp.zeros(8)], -1).astype(dtype)
    q = rot_y(ty) @ rot_x(tx)
    ez = jnp.array([0.0, 0.0, 1.0], dtype)
    chords = (model.segment_length - l_prev) * ez + l * q[:, 2] + r @ (q @ rot_z(psi)).T - r @ rot_z(psi_prev).T
    return jnp.sqrt(jnp.sum(chords**2, -1))


def _local_energy(z, model, spring, wire_weight):
    """Spring energy, tension-weighted path length and twist spring of one gap [J]."""
    g = _local_lengths(z, model)
    e = 0.5 * model.spring_stiffness * jnp.sum(jnp.where(spring, (model.spring_free_length - g) ** 2, 0.0))
    return e + jnp.sum(wire_weight * g) + 0.5 * model.twist_stiffness * (z[5] - z[4]) ** 2


def residual_jacobian(model, v, phi):
    """`d residual / d v` of a `TakoBot` (see the module docstring), `(N, N)`."""
    n = model.num_units
    big = model.num_unknowns
    dtype = v.dtype
    st = model._state(v)
    tension, _, _, _ = model._wire_forces(st, phi)
    tx, ty, twists, slides = model._unpack(v)
    first_prev = (model.segment_length - model.base_offset).astype(dtype)
    z = jnp.stack(
        [
            tx,
            ty,
            jnp.concatenate([first_prev[None], slides[:-1]]),
            slides,
            jnp.concatenate([jnp.zeros(1, dtype), twists[:-1]]),
            twists,
        ],
        -1,
    )
    present = jnp.asarray(model._wire_present)
    spring = jnp.asarray(model._spring_mask)
    weight = jnp.where(present, tension[None, :], 0.0)  # (n, 8)

    # Parts 1 and 2 (local blocks): 6 x 6 Hessians and 8 x 6 length gradients per gap.
    blocks = jax.vmap(jax.hessian(_local_energy), (0, None, 0, 0))(z, model, spring, weight)
    dlen = jax.vmap(jax.jacfwd(_local_lengths), (0, None))(z, model)  # (n, 8, 6)
    idx = _local_indices(model)
    hess = jnp.zeros((big, big), dtype).at[idx[:, :, None], idx[:, None, :]].add(blocks, mode="drop")
    grads = (
        jnp.zeros((8, big), dtype)
        .at[np.arange(8)[None, :, None], idx[:, None, :]]
        .add(jnp.where(present[..., None], dlen, 0.0), mode="drop")
    )
    hess = hess + 0.25 * model.pretension_stiffness * grads.T @ grads

    # Part 3 (gravity): revolute axes in chain order y_1, x_1, y_2, x_2, ...
    g = model.gravity.astype(dtype)
    axis_y = st.prev[:, :, 1]
    axis_x = (st.prev @ rot_y(st.theta_y))[:, :, 0]
    axes = jnp.stack([axis_y, axis_x], 1).reshape(2 * n, 3)
    z_axes = st.rods[:, :, 2]
    mids = st.joints + 0.5 * model.segment_length * z_axes
    moments = model.disc_mass * st.centres[1:] + model.rod_mass * mids
    moments = moments.at[-1].add(model.payload * st.centres[-1])
    upper = jnp.asarray(np.triu(np.ones((n, n))), dtype)
    mass = upper @ jnp.full(n, model.disc_mass + model.rod_mass, dtype).at[-1].add(model.payload)
    first_moment = upper @ moments - mass[:, None] * st.joints  # D_i about u_i, (n, 3)
    a = jnp.cross(g, axes)  # (2n, 3)
    b = jnp.cross(axes, jnp.repeat(first_moment, 2, 0))
    chain = np.arange(2 * n)
    h_ang = jnp.where(chain[:, None] <= chain[None, :], -(a @ b.T), 0.0)
    h_ang = h_ang + jnp.triu(h_ang, 1).T
    # Slides: H[alpha, l_j] = -m_d (g x w_alpha) . z_j for the axes of joints 1..j.
    joint_of = chain // 2
    h_slide = jnp.where(joint_of[:, None] <= np.arange(n)[None, :], -model.disc_mass * (a @ z_axes.T), 0.0)  # (2n, n)
    # From chain order to the unknowns' order (theta_x block, then theta_y block).
    perm = np.concatenate([2 * np.arange(n) + 1, 2 * np.arange(n)])
    h_ang = h_ang[perm][:, perm]
    h_slide = h_slide[perm] @ jnp.asarray(model._selection(model._slide_free), dtype)
    nt = int(model._twist_free.sum())
    grav = jnp.zeros((big, big), dtype).at[: 2 * n, : 2 * n].set(h_ang)
    grav = grav.at[: 2 * n, 2 * n + nt :].set(h_slide).at[2 * n + nt :, : 2 * n].set(h_slide.T)
    hess = hess + grav

    scale = _scales(model, dtype)
    return -(scale[:, None] * hess * scale[None, :]) / (model.spring_stiffness * model.segment_length**2)
