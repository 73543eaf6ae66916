"""Shooting a Cosserat rod robot: fixed-step Runge-Kutta integration of the
Rucker-Webster system through every segment, and the point loads at every interface.

The robot is integrated from the base, segment by segment (and, with discrete disk
gravity, disk by disk). At every *interface* (a disk, the end of a segment, a chain of
rigid segments, the tip) point loads change the internal wrench:

- each tendon that passes turns from its incoming tangent `t-` to its outgoing one `t+`
  and pushes on the structure with `tau (t+ - t-)` at its hole; a tendon that ends there
  pulls with `-tau t-` (its termination load, Rucker & Webster 2011);
- weights of disks, rigid segments and the tip body act at their centres of mass;

so that, going distally, `n+ = n- - sum F` and `m+ = m- - (p+ - p-) x n+ - sum x_k x F_k`.
The outgoing tangents depend on the strains after the interface, so the interface is a
small nonlinear problem in the outgoing wrench, solved by `interface_iterations` Newton
steps (two reach rounding: the tangents depend only weakly on the wrench).

The residual is the tip balance `n(L+) = F_tip`, `m(L+) = M_tip` after the tip interface,
divided by the force scale `sum tau + |F_tip| + |M_tip| / L + weight + EI / L^2` (L1 norms)
and by that times `L`.

The state along a segment is `(p, h, v - e3, u, l, l0)`: position [m], unit quaternion,
shear/extension strain minus its reference, curvature [1/m], and the deformed and
reference path lengths of the tendons [m].
"""

import diffrax as dfx
import equinox as eqx
import jax
import jax.lax as lax
import jax.numpy as jnp
import numpy as np

from .._lie import identity_quat, quat_to_rot, solve_blocks, transform
from ._loads import RodOutputs
from ._segment import FlexibleSegment, RigidSegment
from ._vector_field import rod_derivatives, rod_derivatives_components, tendon_tangents

_E3 = np.array([0.0, 0.0, 1.0])


class RK4(eqx.Module):
    """The classical fourth-order Runge-Kutta method, as a diffrax Butcher tableau."""

    tableau = dfx.ButcherTableau(
        c=np.array([0.5, 0.5, 1.0]),
        b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
        b_error=np.zeros(4),
        a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
    )


def check_solver(where: str, solver) -> None:
    """`ValueError` unless `solver` is an explicit Runge-Kutta method with a diffrax
    `ButcherTableau`: the fixed steps below evaluate its lower triangle only, so an
    implicit tableau's diagonal (e.g. `diffrax.Kvaerno5`) would silently be dropped."""
    tableau = getattr(solver, "tableau", None)
    name = type(solver).__name__
    if not isinstance(tableau, dfx.ButcherTableau):
        raise ValueError(
            f"{where} = {name}: expected an explicit Runge-Kutta method with a diffrax "
            "ButcherTableau `tableau` (e.g. RK4() or diffrax.Tsit5())."
        )
    diagonal = tableau.a_diagonal
    if (
        isinstance(solver, dfx.AbstractImplicitSolver)
        or getattr(tableau, "implicit", False)
        or (diagonal is not None and np.any(np.asarray(diagonal) != 0))
    ):
        raise ValueError(
            f"{where} = {name} is an implicit method (its tableau has a nonzero diagonal); "
            "the fixed-step integration takes explicit Runge-Kutta methods only (e.g. RK4() "
            "or diffrax.Tsit5())."
        )


_WRAP_SMOOTHING = 1e-2  # rad


def _bend_angle(h0, h1, eps=_WRAP_SMOOTHING):
    """Angle [rad] between the tangents (local z axes) of the frames of quaternions `h0`
    and `h1`, smoothed at zero: `atan2(sqrt(|z0 x z1|^2 + eps^2), z0 . z1) - atan2(eps, 1)`,
    within `eps` of the true angle and differentiable everywhere (a straight robot
    included, where the true angle has a kink)."""
    z0 = quat_to_rot(h0)[:, 2]
    z1 = quat_to_rot(h1)[:, 2]
    c = jnp.cross(z0, z1)
    sin = jnp.sqrt(jnp.sum(c * c) + eps**2)
    return jnp.arctan2(sin, jnp.dot(z0, z1)) - np.arctan2(eps, 1.0)


def _unit(x, eps=1e-300):
    n = jnp.linalg.norm(x, axis=-1, keepdims=True)
    return x / jnp.maximum(n, eps), n[..., 0]


def scales(robot, loads):
    """`(f_unknown [N], length [m], f_res [N])`: the scale of the base-force unknowns
    (`EI / L^2` of the first segment and the whole robot), the robot's length, and the
    residual's force scale (module docstring)."""
    first = robot.segments[0]
    length = robot.length
    ei = first.k_bt[0]
    f_unknown = ei / length**2
    weight = jnp.abs(robot.tip_mass)
    for seg in robot.segments:
        if isinstance(seg, FlexibleSegment):
            weight = weight + seg.density * seg.area * seg.length + seg.num_disks * seg.disk_mass
        else:
            weight = weight + seg.mass
    # L1 norms here: smooth enough for a scale, and differentiable at zero load.
    weight = weight * jnp.sum(jnp.abs(robot.gravity))
    f_res = (
        f_unknown
        + jnp.sum(jnp.abs(loads.tensions))
        + jnp.sum(jnp.abs(loads.tip_force))
        + jnp.sum(jnp.abs(loads.tip_moment)) / length
        + weight
    )
    return f_unknown, length, f_res


def fixed_steps(field, y, num_steps, record, solver):
    """`num_steps` fixed steps of `solver` (an explicit Runge-Kutta tableau) over the
    unit interval of `field(sigma, y, flag) -> dy/dsigma` from the pytree `y`; returns
    the last state and (if `record`) every step's state stacked."""
    # Fixed steps of the Butcher tableau of a diffrax explicit Runge-Kutta method
    # (classical RK4 by default) inside our own `lax.scan`. Newton differentiates this
    # integration in forward mode and the implicit function theorem transposes that
    # JVP (reverse mode); a scan supports both natively, and compiles and runs faster
    # here than `diffeqsolve` with `DirectAdjoint` or diffrax's `step` in a scan.
    #
    # The stages are a `lax.scan` of their own (one field in the loop body, the stage
    # derivatives stacked in the carry), and each field evaluation is a
    # `jax.checkpoint`: reverse mode stores the stage's input and recomputes the
    # field's intermediates inside the backward loop instead of stacking each of them
    # across all stages and steps (a smaller program, faster to compile and to
    # differentiate). The checkpoint does nothing in forward mode.
    tableau = solver.tableau
    b = [float(x) for x in tableau.b_sol]
    # Stages that feed neither the solution nor a later stage (the error-estimate
    # stage of FSAL methods) are skipped.
    num_stages = max(i for i, bi in enumerate(b) if bi != 0.0) + 1
    a = np.zeros((num_stages, num_stages))
    for i, row in enumerate(tableau.a_lower[: num_stages - 1]):
        a[i + 1, : len(row)] = np.asarray(row, dtype=float)[:num_stages]
    c = np.concatenate([[0.0], np.asarray(tableau.c, dtype=float)])[:num_stages]
    dtype = jax.tree_util.tree_leaves(y)[0].dtype
    a, b, c = (jnp.asarray(x, dtype) for x in (a, np.asarray(b[:num_stages]), c))
    dt = 1.0 / num_steps
    field_remat = jax.checkpoint(field)

    def combine(y, weights, ks):
        return jax.tree_util.tree_map(lambda y0, kk: y0 + dt * jnp.tensordot(weights, kk, axes=(0, 0)), y, ks)

    def step(y, k):
        t0 = k * dt
        # Always true, and never batched (the step counter): see `_materialize`.
        flag = k >= 0

        def stage(ks, i):
            k_i = field_remat(t0 + c[i] * dt, combine(y, a[i], ks), flag)
            return jax.tree_util.tree_map(lambda kk, x: kk.at[i].set(x), ks, k_i), None

        ks = jax.tree_util.tree_map(lambda x: jnp.zeros((num_stages,) + x.shape, x.dtype), y)
        ks, _ = lax.scan(stage, ks, jnp.arange(num_stages))
        y = combine(y, b, ks)
        return y, (y if record else None)

    last, ys = lax.scan(step, y, jnp.arange(num_steps, dtype=dtype))
    return last, (ys if record else None)


def integrate_segment(seg, s0, y, tensions, present, f_dist, length, num_steps, record, solver, vector_field):
    """Integrate `seg` over local arc length `[s0, s0 + length]` in `num_steps` fixed
    Runge-Kutta steps. Also integrates the deformed and reference path lengths of the
    tendons `present` in the segment."""

    def field(sigma, state, flag):
        p, h, strain, u, _, _ = state
        s = s0 + sigma * length
        if vector_field == "components":
            dp, dh, dv, du, q = rod_derivatives_components(seg, s, p, h, strain, u, tensions, f_dist, flag)
        else:
            dp, dh, dv, du, q = rod_derivatives(seg, s, p, h, strain, u, tensions, f_dist)
        if not record:
            # Path lengths are outputs only; the residual needs none of them.
            zero = jnp.zeros_like(state[4])
            return tuple(length * x for x in (dp, dh, dv, du)) + (zero, zero)
        r, dr, _ = seg.routing.derivatives(s)
        q0 = tendon_tangents(_E3.astype(strain.dtype), seg.precurvature, r, dr)
        dl = present * jnp.linalg.norm(q, axis=-1)
        dl0 = present * jnp.linalg.norm(q0, axis=-1)
        return tuple(length * x for x in (dp, dh, dv, du, dl, dl0))

    last, ys = fixed_steps(field, y, num_steps, record, solver)
    p, h, strain, u, lt, l0 = last
    # Re-normalise the quaternion at every piece end.
    last = (p, h / jnp.linalg.norm(h), strain, u, lt, l0)
    return last, ys


def interface(robot, y, seg_a, s_a, tens_before, tens_after, after, rigid, seg_b, s_b, tip_loads, weight):
    """Apply the point loads at an interface after segment `seg_a` (at its local arc
    length `s_a`), through the rigid segments `rigid` (possibly none), into `seg_b`
    at its local arc length `s_b` (or the tip if `seg_b is None`). Returns the new state, or the tip residual
    wrench `(n+ - F_tip, m+ - M_tip)` in world coordinates if at the tip.

    `tens_before`/`tens_after`: every tendon's tension just before and just after the
    interface [N] (zero where a tendon is absent; a drop is the load of a termination,
    or of friction at the interface); `after`: mask of the tendons present after it;
    `weight`: a point force at the backbone (a disk's weight) [N]; `robot` gives gravity,
    the tip body, `pass_through_loads` and the interface iterations.
    """
    p, h, strain, u, lt, l0 = y  # strain = v - e3
    dtype = strain.dtype
    e3 = _E3.astype(dtype)
    R = quat_to_rot(h)
    n_minus = R @ (seg_a.k_se * strain)
    m_minus = R @ (seg_a.k_bt * (u - seg_a.precurvature))
    r_a, dr_a, _ = seg_a.routing.derivatives(s_a)
    t_minus, _ = _unit((R @ tendon_tangents(e3 + strain, u, r_a, dr_a).T).T)
    x_a = (R @ r_a.T).T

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
    if seg_b is None:
        w = robot.tip_mass * g
        c = dp + R @ robot.tip_center_of_mass
        force = force + w + tip_loads[0]
        moment = moment + jnp.cross(c, w) + tip_loads[1] + jnp.cross(dp, tip_loads[0])
        r_b = r_a
        dr_b = jnp.zeros_like(r_a)
    else:
        r_b, dr_b, _ = seg_b.routing.derivatives(jnp.asarray(s_b, dtype))
    x_b = dp + (R @ r_b.T).T
    # Direction of each tendon through the rigid chain (zero if the chain has no
    # length and the holes coincide, where its terms cancel). The double `where`
    # keeps the derivative of the norm finite at zero.
    d = x_b - x_a
    sq = jnp.sum(d * d, axis=-1)
    nonzero = sq > 0
    root = jnp.sqrt(jnp.where(nonzero, sq, 1.0))
    chain = jnp.where(nonzero, root, 0.0)
    e = jnp.where(nonzero[:, None], d / root[:, None], 0.0)
    chain_length = jnp.where(after > 0, chain, 0.0)
    if robot.pass_through_loads:
        pass_through = tens_after
        f_a = pass_through[:, None] * e - tens_before[:, None] * t_minus
    else:
        # The convention of Rucker & Webster (2011) and tdcr-modeling: only tendons
        # that end here (or lose tension here) load the interface.
        pass_through = jnp.zeros_like(tens_after)
        f_a = -(tens_before - tens_after)[:, None] * t_minus
    force = force + jnp.sum(f_a, axis=0)
    moment = moment + jnp.sum(jnp.cross(x_a, f_a), axis=0)

    def wrench_after(t_plus):
        f_b = pass_through[:, None] * (t_plus - e)
        n_plus = n_minus - force - jnp.sum(f_b, axis=0)
        m_plus = m_minus - moment - jnp.sum(jnp.cross(x_b, f_b), axis=0) - jnp.cross(dp, n_plus)
        return n_plus, m_plus

    if seg_b is None:
        n_plus, m_plus = wrench_after(jnp.zeros_like(t_minus))
        return n_plus, m_plus

    def strains(z):
        v_b = R.T @ z[:3] / seg_b.k_se
        u_b = seg_b.precurvature + R.T @ z[3:] / seg_b.k_bt
        return v_b, u_b

    def wrench_map(z):
        v_b, u_b = strains(z)
        t_plus, _ = _unit((R @ tendon_tangents(e3 + v_b, u_b, r_b, dr_b).T).T)
        return jnp.concatenate(wrench_after(t_plus))

    # z = wrench_map(z) is the interface balance. One fixed-point sweep from the
    # incoming tangents, then Newton steps (the map is nearly constant, so two steps
    # reach rounding; plain sweeps contract only by about 0.1 each).
    z = wrench_map(jnp.concatenate(wrench_after(t_minus)))
    eye = jnp.eye(6, dtype=dtype)

    def newton_step(z, m):
        g = z - wrench_map(z)
        dz1, dz2 = solve_blocks(m[:3, :3], m[:3, 3:], m[3:, :3], m[3:, 3:], g[:3], g[3:])
        return z - jnp.concatenate([dz1, dz2])

    if robot.interface_derivative == "implicit" and robot.interface_iterations > 0:
        # The same iterates, but the derivative of the balance's root by the
        # implicit function theorem: the earlier iterates and the matrix of the last
        # step carry none, so the last step `z - M^-1 (z - f(z; x))` has the tangent
        # `M^-1 df/dx dx` (M = I - df/dz at the previous iterate, which is the root to
        # rounding). Forward and reverse mode then differentiate one evaluation of
        # `f`, not the Jacobians (`jacfwd`) inside each Newton step.
        z = lax.stop_gradient(z)
        for _ in range(robot.interface_iterations - 1):
            z = lax.stop_gradient(newton_step(z, eye - jax.jacfwd(wrench_map)(z)))
        z = newton_step(z, lax.stop_gradient(eye - jax.jacfwd(wrench_map)(z)))
    else:
        for _ in range(robot.interface_iterations):
            z = newton_step(z, eye - jax.jacfwd(wrench_map)(z))
    v_b, u_b = strains(z)
    y_new = (p + dp, h, v_b, u_b, lt + chain_length, l0 + chain_length)
    return y_new


def shoot_rod(robot, v0, phi, record, wrap_friction=None):
    """`TendonRobot.shoot` (see there): the base wrench unknowns `v0` integrated to the
    tip; the scaled tip residual and (if `record`) the `RodOutputs`. With `wrap_friction`,
    the bend angle of each flexible segment is smoothed over `_WRAP_SMOOTHING` at zero
    (`_bend_angle`)."""
    dtype = jnp.result_type(v0.dtype, float)
    f_unknown, length_total, f_res = scales(robot, phi)
    first = robot.segments[0]
    n0 = v0[:3] * f_unknown
    m0 = v0[3:] * f_unknown * length_total
    e3 = _E3.astype(dtype)
    num = robot.num_tendons
    zeros_t = jnp.zeros(num, dtype)
    y = (
        jnp.zeros(3, dtype),
        identity_quat(dtype),
        n0 / first.k_se,
        first.precurvature + m0 / first.k_bt,
        zeros_t,
        zeros_t,
    )
    r0, dr0, _ = first.routing.derivatives(jnp.zeros((), dtype))
    base_tangents, _ = _unit(tendon_tangents(e3 + y[2], y[3], r0, dr0))
    g = robot.gravity.astype(dtype)
    tensions = phi.tensions
    tip_loads = (phi.tip_force, phi.tip_moment)

    nodes_s, nodes_p, nodes_h, disks = [jnp.zeros(1, dtype)], [y[0][None]], [y[1][None]], [(y[0], y[1])]
    s_offset = jnp.zeros((), dtype)
    wrap = jnp.zeros((), dtype)  # bend angle of the flexible segments so far [rad]
    segs = robot.segments
    j = 0
    tip = None
    while j < len(segs):
        seg = segs[j]
        before = robot.tendon_mask(j)
        tens = tensions * before
        if wrap_friction is not None:
            tens = tens * jnp.exp(-wrap_friction * wrap)
            h_start = y[1]
        # Next flexible segment and the rigid ones in between.
        k = j + 1
        rigid = []
        while k < len(segs) and isinstance(segs[k], RigidSegment):
            rigid.append(segs[k])
            k += 1
        seg_b = segs[k] if k < len(segs) else None
        after = robot.tendon_mask(k) if seg_b is not None else jnp.zeros(num)

        line_weight = seg.density * seg.area
        disk_weight = seg.disk_mass
        if robot.disk_gravity == "averaged":
            line_weight = line_weight + seg.num_disks * seg.disk_mass / seg.length
            disk_weight = jnp.zeros_like(disk_weight)
        f_dist = line_weight * g

        if robot.disk_gravity == "averaged":
            y, ys = integrate_segment(
                seg,
                0.0,
                y,
                tens,
                before,
                f_dist,
                seg.length,
                seg.num_steps,
                record,
                robot.solver,
                robot.vector_field,
            )
        else:

            def piece(y, i, seg=seg, tens=tens, before=before, f_dist=f_dist, w=disk_weight):
                h_len = seg.length / seg.num_disks
                y, ys = integrate_segment(
                    seg,
                    i * h_len,
                    y,
                    tens,
                    before,
                    f_dist,
                    h_len,
                    seg.steps_per_disk,
                    record,
                    robot.solver,
                    robot.vector_field,
                )
                # The disk at the end of this piece: its weight, tendons pass through.
                y = interface(robot, y, seg, (i + 1) * h_len, tens, tens, before, (), seg, (i + 1) * h_len, None, w * g)
                return y, ys

            y, ys = lax.scan(piece, y, jnp.arange(seg.num_disks, dtype=dtype))
            if record:
                ys = jax.tree_util.tree_map(lambda x: x.reshape((-1,) + x.shape[2:]), ys)

        if record:
            steps = jnp.arange(1, seg.num_steps + 1, dtype=dtype)
            nodes_s.append(s_offset + seg.length * steps / seg.num_steps)
            nodes_p.append(ys[0])
            nodes_h.append(ys[1])
            idx = jnp.arange(1, seg.num_disks + 1) * seg.steps_per_disk - 1
            disks.append((ys[0][idx], ys[1][idx]))
        s_offset = s_offset + seg.length
        tens_after = tensions * after
        if wrap_friction is not None:
            # Capstan friction inside the robot, lumped at the segment's end: the
            # tendons leave it with exp(-c theta_j) of the tension they entered with,
            # theta_j its bend angle.
            wrap = wrap + _bend_angle(h_start, y[1])
            tens_after = tens_after * jnp.exp(-wrap_friction * wrap)
        res = interface(
            robot,
            y,
            seg,
            seg.length,
            tens,
            tens_after,
            after,
            rigid,
            seg_b,
            0.0,
            tip_loads,
            jnp.zeros(3, dtype),
        )
        chain = sum((rs.length for rs in rigid), jnp.zeros((), dtype))
        if seg_b is None:
            tip = res
        else:
            y = res
            if record and rigid:
                s_offset = s_offset + chain
                nodes_s.append(s_offset[None])
                nodes_p.append(y[0][None])
                nodes_h.append(y[1][None])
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
        tendon_lengths=y[4],
        tendon_displacements=y[5] - y[4],
        base_force=n0,
        base_moment=m0,
        base_tendon_tangents=base_tangents,
    )
    return residual, out
