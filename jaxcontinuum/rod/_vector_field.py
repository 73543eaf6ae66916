"""The Rucker-Webster (2011) vector field of a tendon-loaded Cosserat rod.

State: position `p`, orientation quaternion `h`, and in the body frame the
shear/extension strain `v` (stored as `v - e3`) and the curvature/twist `u`. With `n = R K_se (v - e3)` and
`m = R K_bt (u - u*)` the rod's internal force and moment (what the distal part exerts on
the proximal part), equilibrium of an element is `n' + f = 0`, `m' + p' x n + l = 0`.

Tendon i runs at body offset `r_i(s)`, with tangent `q_i = v + u x r_i + r_i'` (body frame)
and constant tension `tau_i` (frictionless). It pushes on the rod with the distributed force
`f_i = tau_i (p_i' / |p_i'|)'`, which expands (d/ds (x/|x|) = -hat(x)^2 x' / |x|^3) to

    f_i = A_i (u x q_i + u x r_i' + r_i'') + A_i v' - A_i hat(r_i) u',
    A_i = -tau_i hat(q_i)^2 / |q_i|^3,      l_i = r_i x f_i     (body frame).

The terms in `v'`, `u'` move to the left-hand side, giving the linear system of Rucker &
Webster (2011, eq. 14; seed 001 eq. 21):

    [K_se + A,  G      ] [v']   [d]      G = -sum A_i hat(r_i),    B = sum hat(r_i) A_i,
    [B,         K_bt + H] [u'] = [c],     H = -sum hat(r_i) A_i hat(r_i),

    d = -u x K_se (v - e3) - R^T f - a,
    c = -u x K_bt (u - u*) - v x K_se (v - e3) - R^T l - b,   a = sum a_i, b = sum r_i x a_i.
"""

import jax.numpy as jnp

from .._lie import hat, quat_derivative, quat_to_rot, solve_blocks


def tendon_tangents(v, u, r, dr):
    """Body-frame tendon tangents `q_i = v + u x r_i + r_i'`, shape (tendons, 3)."""
    return v + jnp.cross(u, r) + dr


def rod_derivatives(seg, s, p, h, strain, u, tensions, f_dist):
    """`(p', h', v', u', q)` at local arc length `s` of segment `seg`.

    The state holds `strain = v - e3` rather than `v`: the axial force `EA (v_z - 1)`
    would otherwise cancel catastrophically (in float32, v_z = 0.9999 resolves `n` only
    to ~EA 6e-8, 5 mN on rao2021).

    `tensions` are zero for tendons not active in `seg`; `f_dist` is the distributed force
    per unit reference length in the world frame (weight); no distributed moment.
    """
    del p
    v = strain + jnp.array([0.0, 0.0, 1.0], dtype=strain.dtype)
    R = quat_to_rot(h)
    r, dr, ddr = seg.routing.derivatives(s)
    k_se, k_bt = seg.k_se, seg.k_bt
    q = tendon_tangents(v, u, r, dr)
    qq = jnp.sum(q * q, axis=-1)
    qn = jnp.sqrt(qq)
    eye = jnp.eye(3, dtype=v.dtype)
    # A_i = tau_i (|q|^2 I - q q^T) / |q|^3, which is -tau_i hat(q)^2 / |q|^3.
    A_i = (tensions / (qq * qn))[:, None, None] * (
        qq[:, None, None] * eye - q[:, :, None] * q[:, None, :]
    )
    r_hat = hat(r)
    A = jnp.sum(A_i, axis=0)
    G = -jnp.sum(A_i @ r_hat, axis=0)
    B_i = r_hat @ A_i
    B = jnp.sum(B_i, axis=0)
    H = -jnp.sum(B_i @ r_hat, axis=0)
    w = jnp.cross(u, q) + jnp.cross(u, dr) + ddr
    a_i = jnp.einsum("tij,tj->ti", A_i, w)
    a = jnp.sum(a_i, axis=0)
    b = jnp.sum(jnp.cross(r, a_i), axis=0)
    n_b = k_se * strain
    m_b = k_bt * (u - seg.precurvature)
    d = -jnp.cross(u, n_b) - R.T @ f_dist - a
    c = -jnp.cross(u, m_b) - jnp.cross(v, n_b) - b
    # The 6 x 6 system by its 3 x 3 blocks, with explicit inverses (see `solve_blocks`):
    # a LAPACK call per evaluation dominated batched solves and could deadlock under vmap.
    dv, du = solve_blocks(jnp.diag(k_se) + A, G, B, jnp.diag(k_bt) + H, d, c)
    return R @ v, quat_derivative(h, u), dv, du, q
