"""Tendons as straight chords between disks: the subsegment Cosserat rod (Rao et al.
2021, tdcr-modeling's `SubsegmentCosseratRodModel`), shot from the base.

A real tendon runs straight from the hole of one disk to the hole of the next. Between
disks the backbone then carries no tendon load: it is a plain Cosserat rod (Kirchhoff
with shear and extension, `free_derivatives`) under its own weight. At a disk `k` with
holes at `x_k = p_k + R_k r(s_k)`, a tendon of tension `tau` arriving along the unit chord
`d_in = (x_k - x_{k-1}) / |x_k - x_{k-1}|` and leaving along `d_out` (to the next disk)
pulls the disk with

    f = tau_out d_out - tau_in d_in,        moment (x_k - p_k) x f  about the backbone,

(`tau_out = 0` where it ends, `tau_out < tau_in` where friction inside the robot is
lumped), so that across the disk `n+ = n- - sum f - w`, `m+ = m- - sum (x_k - p_k) x f`.
With `pass_through_loads=False` a passing tendon's force loses its component along the
disk normal `z_k = R_k e3`, `f = P (tau_out d_out - tau_in d_in) - (tau_in - tau_out)
z_k z_k^T d_in` with `P = I - z_k z_k^T` (tdcr-modeling's convention: a frictionless hole
in a thin disk pushes in the disk's plane only; a tendon that ends keeps its full pull).

`d_out` depends on where the next disk lands, i.e. on the wrench after this disk: each
disk is a small fixed point `z = F(z)` in the outgoing wrench `z = (n+, m+)`, where `F`
integrates the next piece from `z` and recomputes the loads. It starts from `d_out` the
mirror image of `d_in` in the disk plane (exact on a circular arc, where the chords on
both sides are symmetric), and takes `interface_iterations` Newton steps with the
Jacobian of `F` by forward mode (the map contracts by about `tau r h / EI` per sweep;
two Newton steps reach rounding). Derivatives: as at the interfaces of the continuous
path (`_integrate.interface`), by the implicit function theorem at each disk's balance or
through every step.

A segment boundary is a disk like the others: the last disk of segment `j` (holes at
`r_j(L_j)`) sends chords to the first disk of segment `j+1` (holes at `r_{j+1}(h_{j+1})`).
A chain of rigid segments between is one rigid body with the last disk: tendons cross
it straight from the disk's holes to the entry holes `r_{j+1}(0)` at its far end.

Tendon path lengths are sums of chord lengths; the reference lengths are the same chords
on the unloaded robot (strains `v = e3`, `u = u*`, the pieces' exact relative transforms).
"""

import equinox as eqx
import jax
import jax.lax as lax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

from .._lie import hat, identity_quat, quat_derivative, quat_to_rot, solve_blocks, transform
from ._integrate import _bend_angle, _unit, fixed_steps, scales
from ._loads import RodOutputs
from ._segment import RigidSegment

_E3 = np.array([0.0, 0.0, 1.0])


def free_derivatives(seg, h, strain, u, f_dist):
    """`(p', h', v', u')` of a rod without tendon loads: `n' + f = 0`, `m' + p' x n = 0`
    (Rucker & Webster 2011, eqs. 5-8 with no tendon terms), in the body frame
    `K_se v' = -u x K_se (v - e3) - R^T f`, `K_bt u' = -u x K_bt (u - u*) - v x K_se (v - e3)`."""
    v = strain + jnp.asarray(_E3, strain.dtype)
    R = quat_to_rot(h)
    n_b = seg.k_se * strain
    m_b = seg.k_bt * (u - seg.precurvature)
    dv = (-jnp.cross(u, n_b) - R.T @ f_dist) / seg.k_se
    du = (-jnp.cross(u, m_b) - jnp.cross(v, n_b)) / seg.k_bt
    return R @ v, quat_derivative(h, u), dv, du


def integrate_piece(seg, y, f_dist, length, num_steps, record, solver):
    """Integrate the rod state `y = (p, h, v - e3, u)` of `seg` over a piece of `length`
    between two disks in `num_steps` fixed steps of `solver`."""

    def field(sigma, state, flag):
        del sigma, flag
        _, h, strain, u = state
        return tuple(length * x for x in free_derivatives(seg, h, strain, u, f_dist))

    last, ys = fixed_steps(field, y, num_steps, record, solver)
    p, h, strain, u = last
    return (p, h / jnp.linalg.norm(h), strain, u), ys


def reference_transform(seg, length):
    """`(R, p)` of the unloaded piece of `seg` of `length` (v = e3, u = u*): the
    exponential of the constant twist."""
    dtype = jnp.result_type(seg.length.dtype, float)
    twist = jnp.zeros((4, 4), dtype)
    twist = twist.at[:3, :3].set(hat(seg.precurvature.astype(dtype)))
    twist = twist.at[:3, 3].set(jnp.asarray(_E3, dtype))
    g = jsl.expm(length * twist)
    return g[:3, :3], g[:3, 3]


def _chain_directions(d):
    """Unit vectors along `d` (tendons, 3), zero where `d` is zero, and the lengths (the
    double `where` keeps the derivative of the norm finite at zero)."""
    sq = jnp.sum(d * d, axis=-1)
    nonzero = sq > 0
    root = jnp.sqrt(jnp.where(nonzero, sq, 1.0))
    return jnp.where(nonzero[:, None], d / root[:, None], 0.0), jnp.where(nonzero, root, 0.0)


def _project(robot, f, z, d_in, tens_before, tens_after):
    """The disk load of every tendon under `pass_through_loads` (module docstring)."""
    if robot.pass_through_loads:
        return f
    zz = jnp.sum(f * z, axis=-1, keepdims=True) * z
    axial = (tens_before - tens_after)[:, None] * jnp.sum(d_in * z, axis=-1, keepdims=True) * z
    return f - zz - axial


def _fixed_loads(robot, y, x_prev, seg_a, s_a, tens_before, tens_after, masks, rigid, nxt, tip_loads, weight):
    """Everything at a disk that does not depend on the outgoing chords: the wrench just
    before it, the loads of the incoming and rigid-chain chords, of weights and of the
    tip, their sum, and the geometry of the holes (`disk_node`)."""
    p, h, strain, u = y
    dtype = strain.dtype
    e3 = jnp.asarray(_E3, dtype)
    R = quat_to_rot(h)
    z_disk = R @ e3
    n_minus = R @ (seg_a.k_se * strain)
    m_minus = R @ (seg_a.k_bt * (u - seg_a.precurvature))
    xr_a = (R @ seg_a.routing.offsets(jnp.asarray(s_a, dtype)).T).T
    d_in, l_in = _unit(p + xr_a - x_prev)

    # Rigid chain: straight along the local z axis, frames unrotated.
    length = jnp.zeros((), dtype)
    force = weight  # sum of point forces
    moment = jnp.zeros(3, dtype)  # sum of their moments about p
    g = robot.gravity.astype(dtype)
    for rs in rigid:
        w = rs.mass * g
        c = R @ (rs.center_of_mass + length * e3)
        force = force + w
        moment = moment + jnp.cross(c, w)
        length = length + rs.length
    dp = R @ (length * e3)
    if nxt is None:
        w = robot.tip_mass * g
        c = dp + R @ robot.tip_center_of_mass
        force = force + w + tip_loads[0]
        moment = moment + jnp.cross(c, w) + tip_loads[1] + jnp.cross(dp, tip_loads[0])
        xr_b = xr_a
    else:
        seg_b, s0 = nxt[0], nxt[1]
        xr_b = dp + (R @ seg_b.routing.offsets(jnp.asarray(s0, dtype)).T).T
    e, chain = _chain_directions(xr_b - xr_a)
    f_a = _project(robot, tens_after[:, None] * e - tens_before[:, None] * d_in, z_disk, d_in, tens_before, tens_after)
    force = force + jnp.sum(f_a, axis=0)
    moment = moment + jnp.sum(jnp.cross(xr_a, f_a), axis=0)
    before, after = masks
    lengths = before * l_in + after * chain
    return dict(
        p=p, h=h, R=R, z=z_disk, n=n_minus, m=m_minus, d_in=d_in, e=e, chain=chain, dp=dp, xr_b=xr_b,
        force=force, moment=moment, lengths=lengths, tens_after=tens_after,
    )  # fmt: skip


def _wrench_after(robot, fx, d_out):
    """`(n+, m+)` after the disk for outgoing chord directions `d_out` (world)."""
    zeros = jnp.zeros_like(fx["tens_after"])
    f_b = _project(robot, fx["tens_after"][:, None] * (d_out - fx["e"]), fx["z"], fx["e"], zeros, zeros)
    n_plus = fx["n"] - fx["force"] - jnp.sum(f_b, axis=0)
    m_plus = fx["m"] - fx["moment"] - jnp.sum(jnp.cross(fx["xr_b"], f_b), axis=0) - jnp.cross(fx["dp"], n_plus)
    return n_plus, m_plus


def _piece_start(fx, seg_b, z):
    """The rod state where the next piece starts, for the outgoing wrench `z` (world)."""
    R = fx["R"]
    return (fx["p"] + fx["dp"], fx["h"], R.T @ z[:3] / seg_b.k_se, seg_b.precurvature + R.T @ z[3:] / seg_b.k_bt)


def _balance(robot, fx, nxt, z):
    """`F(z)`: the outgoing wrench that the loads give once the next piece, integrated
    from `z`, has placed the next disk's holes (the disk balance is `z = F(z)`)."""
    seg_b, s0, piece, f_dist, num_steps = nxt
    dtype = z.dtype
    y1, _ = integrate_piece(seg_b, _piece_start(fx, seg_b, z), f_dist, piece, num_steps, False, robot.solver)
    r_next = seg_b.routing.offsets(jnp.asarray(s0, dtype) + piece)
    x_next = y1[0] + (quat_to_rot(y1[1]) @ r_next.T).T
    d_out, _ = _unit(x_next - (fx["p"] + fx["xr_b"]))
    return jnp.concatenate(_wrench_after(robot, fx, d_out))


def _first_guess(robot, fx):
    """The outgoing wrench for chords leaving as the mirror image of the incoming ones in
    the disk plane (exact on a circular arc)."""
    z = fx["z"]
    d_ref = jnp.where(fx["chain"][:, None] > 0, fx["e"], fx["d_in"])
    return jnp.concatenate(_wrench_after(robot, fx, 2 * jnp.sum(d_ref * z, -1, keepdims=True) * z - d_ref))


def _newton(robot, fx, nxt, z, m):
    r = z - _balance(robot, fx, nxt, z)
    dz1, dz2 = solve_blocks(m[:3, :3], m[:3, 3:], m[3:, :3], m[3:, 3:], r[:3], r[3:])
    return z - jnp.concatenate([dz1, dz2])


def _jacobian(robot, fx, nxt, z):
    """`I - dF/dz` by forward mode."""
    return jnp.eye(6, dtype=z.dtype) - jax.jacfwd(lambda z: _balance(robot, fx, nxt, z))(z)


def _iterate(args):
    """The Newton iterates of the disk balance without derivatives: `(z, M)`, the
    next-to-last iterate and `M = I - dF/dz` there (the last step is taken by the
    caller, with the implicit-function tangent). One traced loop body."""
    robot, fx, nxt = args
    z0 = _first_guess(robot, fx)

    def body(_, carry):
        _, z, _ = carry
        m = _jacobian(robot, fx, nxt, z)
        return z, _newton(robot, fx, nxt, z, m), m

    eye = jnp.eye(6, dtype=z0.dtype)
    z_prev, _, m = lax.fori_loop(0, robot.interface_iterations, body, (z0, z0, eye))
    return z_prev, m


def disk_node(robot, y, x_prev, seg_a, s_a, tens_before, tens_after, masks, rigid, nxt, tip_loads, weight, record):
    """The disk at the end of a piece of `seg_a` (local arc length `s_a`), the rigid
    segments `rigid` after it, and the next piece `nxt`.

    `y`: the rod state arriving at the disk; `x_prev`: `(tendons, 3)` the holes of the
    previous disk (world) where the incoming chords start; `tens_before`/`tens_after`:
    tensions in the incoming and outgoing chords (zero where absent); `masks`: 1.0 for
    the tendons present before and after the disk (`(tendons,)` each); `nxt`: `None` at
    the tip, else `(seg_b, s0, length, f_dist, num_steps)`, the next piece of `seg_b`
    from its local arc length `s0`; `weight`: a point force at the disk centre [N].

    Returns `(out, lengths)`, `lengths` the deformed lengths of the incoming and
    rigid-chain chords (masked), and `out` at the tip the wrench `(n+ - F_tip, m+ - M_tip)`,
    else `(y_next, x_start, p_start, ys)`: the state arriving at the next disk, the holes
    where the outgoing chords start, the backbone point where the next piece starts, and
    the recorded steps of the next piece.
    """
    fx = _fixed_loads(robot, y, x_prev, seg_a, s_a, tens_before, tens_after, masks, rigid, nxt, tip_loads, weight)
    if nxt is None:
        return _wrench_after(robot, fx, jnp.zeros_like(fx["d_in"])), fx["lengths"]
    seg_b = nxt[0]
    if robot.interface_derivative == "implicit":
        # The iterates and the last step's matrix carry no derivative (their inputs are
        # cut from the tangents, so forward mode traces none through the Jacobians); the
        # last step `z - M^-1 (z - F(z; x))` has the implicit-function tangent
        # `M^-1 dF/dx dx`, as at the interfaces of the continuous path.
        dyn, static = eqx.partition((robot, fx, nxt), eqx.is_array)
        z_prev, m = _iterate(eqx.combine(lax.stop_gradient(dyn), static))
        z = _newton(robot, fx, nxt, z_prev, m)
    else:
        z = _first_guess(robot, fx)
        for _ in range(robot.interface_iterations):
            z = _newton(robot, fx, nxt, z, _jacobian(robot, fx, nxt, z))
    _, _, piece, f_dist, num_steps = nxt
    y_next, ys = integrate_piece(seg_b, _piece_start(fx, seg_b, z), f_dist, piece, num_steps, record, robot.solver)
    return (y_next, fx["p"] + fx["xr_b"], fx["p"] + fx["dp"], ys), fx["lengths"]


def _weights(robot, seg, g):
    """`(f_dist, disk weight)` of `seg` [N/m, N] under `disk_gravity`."""
    line = seg.density * seg.area
    disk = seg.disk_mass
    if robot.disk_gravity == "averaged":
        line = line + seg.num_disks * seg.disk_mass / seg.length
        disk = jnp.zeros_like(disk)
    return line * g, disk * g


def _reference_chord(seg, piece, r_from, s_to, dtype):
    """Length of the chords of a piece of `seg` on the unloaded robot, from holes at
    body offsets `r_from` (frame at the piece's start) to the holes `r(s_to)`."""
    R0, p0 = reference_transform(seg, piece)
    r_to = seg.routing.offsets(jnp.asarray(s_to, dtype))
    return jnp.linalg.norm(p0 + (R0 @ r_to.T).T - r_from, axis=-1)


def shoot_chords(robot, v0, phi, record, wrap_friction=None):
    """`TendonRobot.shoot` with `tendon_path="chords"` (module docstring): the base wrench
    `v0` integrated piece by piece, each disk's chord loads balanced on the way. Same
    arguments, results and node grid as `_integrate.shoot_rod`."""
    dtype = jnp.result_type(v0.dtype, float)
    f_unknown, length_total, f_res = scales(robot, phi)
    first = robot.segments[0]
    n0 = v0[:3] * f_unknown
    m0 = v0[3:] * f_unknown * length_total
    e3 = jnp.asarray(_E3, dtype)
    num = robot.num_tendons
    g = robot.gravity.astype(dtype)
    tensions = phi.tensions
    tip_loads = (phi.tip_force, phi.tip_moment)
    q0 = identity_quat(dtype)
    y = (jnp.zeros(3, dtype), q0, n0 / first.k_se, first.precurvature + m0 / first.k_bt)
    x_prev = first.routing.offsets(jnp.zeros((), dtype))  # base holes (base frame)
    segs = robot.segments

    # The first piece, from the base disk.
    f_dist, _ = _weights(robot, first, g)
    h0 = first.length / first.num_disks
    y, ys_first = integrate_piece(first, y, f_dist, h0, first.steps_per_disk, record, robot.solver)
    x_first = y[0] + (quat_to_rot(y[1]) @ first.routing.offsets(h0.astype(dtype)).T).T
    base_tangents, _ = _unit(x_first - x_prev)
    lengths = jnp.zeros(num, dtype)
    ref = robot.tendon_mask(0).astype(dtype) * _reference_chord(first, h0, x_prev, h0, dtype)

    nodes_s, nodes_p, nodes_h = [jnp.zeros(1, dtype)], [jnp.zeros((1, 3), dtype)], [q0[None]]
    disks = [(jnp.zeros(3, dtype), q0)]
    s_offset = jnp.zeros((), dtype)
    wrap = jnp.zeros((), dtype)  # bend angle of the flexible segments so far [rad]
    h_start = q0
    chain = jnp.zeros((), dtype)
    j = 0
    tip = None
    while j < len(segs):
        seg = segs[j]
        mask = robot.tendon_mask(j).astype(dtype)
        tens = tensions * mask
        if wrap_friction is not None:
            tens = tens * jnp.exp(-wrap_friction * wrap)
        piece = seg.length / seg.num_disks
        f_dist, w_disk = _weights(robot, seg, g)
        ys_seg = ys_first
        if seg.num_disks > 1:
            # The segment's inner disks, each with the piece after it.
            def body(carry, s, seg=seg, tens=tens, f_dist=f_dist, w_disk=w_disk, piece=piece, mask=mask):
                y, x_prev = carry
                nxt = (seg, s, piece, f_dist, seg.steps_per_disk)
                (y, x_prev, _, ys), dl = disk_node(
                    robot, y, x_prev, seg, s, tens, tens, (mask, mask), (), nxt, None, w_disk, record
                )
                return (y, x_prev), (dl, ys)

            s_inner = piece * jnp.arange(1, seg.num_disks, dtype=dtype)
            (y, x_prev), (dl, ys_rest) = lax.scan(body, (y, x_prev), s_inner)
            lengths = lengths + jnp.sum(dl, axis=0)
            r_inner = jax.vmap(seg.routing.offsets)(s_inner)
            R0, p0 = reference_transform(seg, piece)
            r_outer = jax.vmap(seg.routing.offsets)(s_inner + piece)
            ref_inner = jnp.linalg.norm(p0 + jnp.einsum("ij,ktj->kti", R0, r_outer) - r_inner, axis=-1)
            ref = ref + mask * jnp.sum(ref_inner, axis=0)
            if record:
                ys_seg = jax.tree_util.tree_map(
                    lambda a, b: jnp.concatenate([a, b.reshape((-1,) + b.shape[2:])]), ys_first, ys_rest
                )
        if record:
            steps = jnp.arange(1, seg.num_steps + 1, dtype=dtype)
            nodes_s.append(s_offset + seg.length * steps / seg.num_steps)
            nodes_p.append(ys_seg[0])
            nodes_h.append(ys_seg[1])
            idx = jnp.arange(1, seg.num_disks + 1) * seg.steps_per_disk - 1
            disks.append((ys_seg[0][idx], ys_seg[1][idx]))
        s_offset = s_offset + seg.length

        # The segment's last disk, the rigid segments after it, and the next segment.
        k = j + 1
        rigid = []
        while k < len(segs) and isinstance(segs[k], RigidSegment):
            rigid.append(segs[k])
            k += 1
        seg_b = segs[k] if k < len(segs) else None
        after = robot.tendon_mask(k).astype(dtype) if seg_b is not None else jnp.zeros(num, dtype)
        tens_after = tensions * after
        if wrap_friction is not None:
            # Capstan friction inside the robot, lumped at the segment's last disk (as
            # on the continuous path).
            wrap = wrap + _bend_angle(h_start, y[1])
            tens_after = tens_after * jnp.exp(-wrap_friction * wrap)
        chain = sum((rs.length for rs in rigid), jnp.zeros((), dtype))
        h_end = y[1]
        if seg_b is None:
            tip, dl = disk_node(
                robot,
                y,
                x_prev,
                seg,
                seg.length,
                tens,
                tens_after,
                (mask, after),
                rigid,
                None,
                tip_loads,
                w_disk,
                record,
            )
            lengths = lengths + dl
        else:
            f_b, _ = _weights(robot, seg_b, g)
            piece_b = seg_b.length / seg_b.num_disks
            nxt = (seg_b, 0.0, piece_b, f_b, seg_b.steps_per_disk)
            (y, x_prev, p_start, ys_first), dl = disk_node(
                robot, y, x_prev, seg, seg.length, tens, tens_after, (mask, after), rigid, nxt, None, w_disk, record
            )
            lengths = lengths + dl
            h_start = h_end
            # Reference lengths: the chords through the rigid chain and the first piece of seg_b.
            r_a = seg.routing.offsets(jnp.asarray(seg.length, dtype))
            r_b0 = seg_b.routing.offsets(jnp.zeros((), dtype))
            if rigid:
                ref = ref + after * jnp.linalg.norm(chain * e3 + r_b0 - r_a, axis=-1)
            ref = ref + after * _reference_chord(seg_b, piece_b, r_b0 if rigid else r_a, piece_b, dtype)
            if record and rigid:
                s_offset = s_offset + chain
                nodes_s.append(s_offset[None])
                nodes_p.append(p_start[None])
                nodes_h.append(h_end[None])
        j = k

    n_tip, m_tip = tip
    residual = jnp.concatenate([n_tip / f_res, m_tip / (f_res * length_total)])
    if not record:
        return residual, None
    R_tip = quat_to_rot(y[1])
    p_tip = y[0] + R_tip @ (chain * e3)
    node_s = jnp.concatenate(nodes_s)
    node_p = jnp.concatenate(nodes_p)
    node_R = quat_to_rot(jnp.concatenate(nodes_h))
    if rigid:
        node_s = jnp.concatenate([node_s, (s_offset + chain)[None]])
        node_p = jnp.concatenate([node_p, p_tip[None]])
        node_R = jnp.concatenate([node_R, R_tip[None]])
    disk_p = jnp.concatenate([jnp.atleast_2d(d[0]) for d in disks])
    disk_R = quat_to_rot(jnp.concatenate([jnp.atleast_2d(d[1]) for d in disks]))
    out = RodOutputs(
        tip_position=p_tip,
        tip_rotation=R_tip,
        node_arclength=node_s,
        node_positions=node_p,
        node_rotations=node_R,
        disk_frames=transform(disk_R, disk_p),
        tendon_lengths=lengths,
        tendon_displacements=ref - lengths,
        base_force=n0,
        base_moment=m0,
        base_tendon_tangents=base_tangents,
    )
    return residual, out
