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

import jax
import jax.lax as lax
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
    A_i = (tensions / (qq * qn))[:, None, None] * (qq[:, None, None] * eye - q[:, :, None] * q[:, None, :])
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


# ---- the same field, written component by component (for batches) ----------------------
#
# Under `vmap` the 3 x 3 products of `rod_derivatives` become batched dots of tiny matrices,
# separate kernels over arrays whose minor axis has 3 entries. Written with explicit
# components, every quantity is one number per element (under `vmap`, one contiguous
# array over the batch; the tendon sums are `(tendons,)` arrays), and the whole field is
# elementwise arithmetic.
#
# XLA's CPU loop fusion then duplicates: a value used by many consumers is recomputed
# inside each consumer's fused kernel, and the duplicates compound through the field
# (the optimised program can do many times the source's multiplications, and be slower
# than the matrix form). `_materialize` stops that at four points of the field: a
# `lax.cond` on an unbatched predicate that is always true stays a conditional under
# `vmap`, and its operands are computed into buffers once (`lax.optimization_barrier` is
# removed by XLA on the CPU before fusion). The false branch, never taken, gives NaN, so
# that a predicate that were ever false could not give a silent wrong result.


def _materialize(flag, tree):
    """`tree`, computed into buffers: a fusion barrier for XLA on the CPU (see above).
    `flag` must be True and must not be batched under `vmap` (an iteration counter)."""
    return lax.cond(flag, lambda t: t, lambda t: jax.tree_util.tree_map(lambda x: jnp.full_like(x, jnp.nan), t), tree)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _sym_inverse(a00, a01, a02, a11, a12, a22):
    """Inverse of the symmetric 3 x 3 matrix with upper entries `a..`, by its adjugate
    (`_lie.inv3` on separate components, which the component form keeps unstacked)."""
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    inv = 1.0 / (a00 * c00 + a01 * c01 + a02 * c02)
    return (c00 * inv, c01 * inv, c02 * inv, c11 * inv, c12 * inv, c22 * inv)


def _sym_apply(s, x):
    s00, s01, s02, s11, s12, s22 = s
    return (
        s00 * x[0] + s01 * x[1] + s02 * x[2],
        s01 * x[0] + s11 * x[1] + s12 * x[2],
        s02 * x[0] + s12 * x[1] + s22 * x[2],
    )


def rod_derivatives_components(seg, s, p, h, strain, u, tensions, f_dist, flag):
    """`rod_derivatives` (same arguments and results, equal to rounding), written with
    explicit components for speed under `vmap`; `flag`: see `_materialize`.

    The blocks of the linear system have structure that the matrix form does not use:
    `A_i` is symmetric, so `B_i = hat(r_i) A_i = -(A_i hat(r_i))^T` and `B = G^T`, and
    `H = -sum hat(r_i) A_i hat(r_i)` is symmetric. The 6 x 6 system is therefore
    symmetric and is solved by the Schur complement of `P = K_se + A`:
    `S = K_bt + H - G^T P^-1 G`, `u' = S^-1 (c - G^T P^-1 d)`, `v' = P^-1 (d - G u')`.
    """
    del p
    k_se, k_bt, u_star = seg.k_se, seg.k_bt, seg.precurvature
    r, dr, ddr = seg.routing.derivatives(s)
    r = (r[:, 0], r[:, 1], r[:, 2])
    dr = (dr[:, 0], dr[:, 1], dr[:, 2])
    ddr = (ddr[:, 0], ddr[:, 1], ddr[:, 2])
    v = (strain[0], strain[1], strain[2] + 1.0)
    u = (u[0], u[1], u[2])
    # Tendon tangents q_i = v + u x r_i + r_i' and A_i = tau_i (|q|^2 I - q q^T) / |q|^3.
    uxr = _cross(u, r)
    q = tuple(v[i] + uxr[i] + dr[i] for i in range(3))
    qq = q[0] * q[0] + q[1] * q[1] + q[2] * q[2]
    coef = tensions / (qq * jnp.sqrt(qq))
    q, qq, coef = _materialize(flag, (q, qq, coef))
    a00 = coef * (qq - q[0] * q[0])
    a11 = coef * (qq - q[1] * q[1])
    a22 = coef * (qq - q[2] * q[2])
    a01 = -coef * q[0] * q[1]
    a02 = -coef * q[0] * q[2]
    a12 = -coef * q[1] * q[2]
    rx, ry, rz = r
    # M_i = A_i hat(r_i), column k = A_i (r_i x e_k); G = -sum M_i.
    m = (
        (a01 * rz - a02 * ry, a02 * rx - a00 * rz, a00 * ry - a01 * rx),
        (a11 * rz - a12 * ry, a12 * rx - a01 * rz, a01 * ry - a11 * rx),
        (a12 * rz - a22 * ry, a22 * rx - a02 * rz, a02 * ry - a12 * rx),
    )
    # H_i = -hat(r_i) M_i (symmetric; its upper entries).
    h00 = rz * m[1][0] - ry * m[2][0]
    h01 = rz * m[1][1] - ry * m[2][1]
    h02 = rz * m[1][2] - ry * m[2][2]
    h11 = rx * m[2][1] - rz * m[0][1]
    h12 = rx * m[2][2] - rz * m[0][2]
    h22 = ry * m[0][2] - rx * m[1][2]
    # a_i = A_i w_i with w_i = u x q_i + u x r_i' + r_i''; b = sum r_i x a_i.
    uxw = _cross(u, tuple(q[i] + dr[i] for i in range(3)))
    w = tuple(uxw[i] + ddr[i] for i in range(3))
    qw = q[0] * w[0] + q[1] * w[1] + q[2] * w[2]
    a_i = tuple(coef * (qq * w[i] - q[i] * qw) for i in range(3))
    b_i = _cross(r, a_i)

    def total(x):
        return jnp.sum(x, axis=-1)

    A = tuple(total(x) for x in (a00, a01, a02, a11, a12, a22))
    G = tuple(tuple(-total(x) for x in row) for row in m)
    H = tuple(total(x) for x in (h00, h01, h02, h11, h12, h22))
    a = tuple(total(x) for x in a_i)
    b = tuple(total(x) for x in b_i)
    A, G, H, a, b = _materialize(flag, (A, G, H, a, b))

    R = quat_to_rot(h)
    n_b = (k_se[0] * strain[0], k_se[1] * strain[1], k_se[2] * strain[2])
    m_b = tuple(k_bt[i] * (u[i] - u_star[i]) for i in range(3))
    rt_f = tuple(R[0, i] * f_dist[0] + R[1, i] * f_dist[1] + R[2, i] * f_dist[2] for i in range(3))
    u_n, u_m, v_n = _cross(u, n_b), _cross(u, m_b), _cross(v, n_b)
    d = tuple(-u_n[i] - rt_f[i] - a[i] for i in range(3))
    c = tuple(-u_m[i] - v_n[i] - b[i] for i in range(3))
    d, c = _materialize(flag, (d, c))

    p_inv = _sym_inverse(k_se[0] + A[0], A[1], A[2], k_se[1] + A[3], A[4], k_se[2] + A[5])
    # Columns of P^-1 G, and G^T x.
    pg = [_sym_apply(p_inv, (G[0][k], G[1][k], G[2][k])) for k in range(3)]
    pd = _sym_apply(p_inv, d)

    def gt(j, x):
        return G[0][j] * x[0] + G[1][j] * x[1] + G[2][j] * x[2]

    schur = (
        k_bt[0] + H[0] - gt(0, pg[0]),
        H[1] - gt(0, pg[1]),
        H[2] - gt(0, pg[2]),
        k_bt[1] + H[3] - gt(1, pg[1]),
        H[4] - gt(1, pg[2]),
        k_bt[2] + H[5] - gt(2, pg[2]),
    )
    rhs = tuple(c[j] - gt(j, pd) for j in range(3))
    pg, pd, schur, rhs = _materialize(flag, (pg, pd, schur, rhs))
    du = _sym_apply(_sym_inverse(*schur), rhs)
    dv = tuple(pd[i] - (pg[0][i] * du[0] + pg[1][i] * du[1] + pg[2][i] * du[2]) for i in range(3))
    dp = tuple(R[i, 0] * v[0] + R[i, 1] * v[1] + R[i, 2] * v[2] for i in range(3))
    return (
        jnp.stack(dp),
        quat_derivative(h, jnp.stack(u)),
        jnp.stack(dv),
        jnp.stack(du),
        jnp.stack(q, axis=-1),
    )
