"""Batched inverse kinematics of constant-curvature robots: tip targets to arc parameters
(and tendon displacements), by damped Gauss-Newton (Levenberg-Marquardt), `vmap`ped.

Per target: minimise `|p(x) - p*|^2 / L^2` over the configuration `x` (curvature vectors
or arc angles, smooth at the straight robot), with the Jacobian by forward-mode autodiff
of the exact CC transforms, Levenberg's damping `lambda I` (the damped minimum-norm step
where the robot is redundant), the damping divided by 3 on an accepted step and doubled
on a rejected one (`jaxcontinuum._solver.levenberg_marquardt`). Each target stops at its
tolerance or its iteration budget; under `vmap` the whole batch is one fused XLA loop.
Several starting points are tried per target and the best kept.

A target is *solved* when the tip error is below `tol` [m] and the configuration is
within the robot's limits; an unreachable target (beyond the robot's reach or outside the
limits) is reported `success = False` with its best configuration and error, never as a
solution.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from .._solver.levenberg_marquardt import cholesky_solve_unrolled, levenberg_marquardt
from ._cc import peripheral_length_change, tip_position_components


class IKSolution(eqx.Module):
    """Batched IK result.

    - `x` (batch, n): the configuration found.
    - `error` (batch,) [m]: tip position error at `x`.
    - `within_limits` (batch,): `x` respects the robot's limits.
    - `success` (batch,): `error <= tol` and `within_limits`.
    - `iterations` (): LM iterations run (the same for the whole batch).
    """

    x: Float[Array, "batch n"]
    error: Float[Array, " batch"]
    within_limits: Bool[Array, " batch"]
    success: Bool[Array, " batch"]
    iterations: int = eqx.field(static=True)


def _lm_single(fk, target, x0, scale, iterations, tol, excess):
    # The limits enter as a penalty residual `max(0, |x_k| - max_bend)` (zero inside,
    # C^1 at the boundary): a target reachable within the limits has a zero-residual
    # solution, and LM walks along the redundant directions to it. (Projecting every
    # iterate instead stalled at the boundary for some targets.)
    def res(x):
        return jnp.concatenate([(fk(x) - target) / scale, excess(x)])

    def with_value(x):
        r = res(x)
        return r, r

    def evaluate(x, aux):
        J, r = jax.jacfwd(with_value, has_aux=True)(x)
        return r, J, aux, jnp.array(True)

    m = jax.eval_shape(res, x0).shape[0]
    # Levenberg's damping `lam I` (no Marquardt scaling), the damped minimum-norm step
    # `-J^T (J J^T + lam I)^-1 r` where the robot is redundant, solved by an unrolled
    # Cholesky factorisation (elementwise under `vmap`).
    out = levenberg_marquardt(
        evaluate,
        x0,
        None,
        num_residuals=m,
        tol=0.1 * tol / scale,
        max_iterations=iterations,
        lam0=1e-3,
        down=3.0,
        up=2.0,
        lam_min=1e-12,
        lam_max=1e6,
        linear_solve=cholesky_solve_unrolled,
        wide="auto",
    )
    return out.x


class CCKinematics(eqx.Module):
    """Tip position of a multi-segment CC robot from its arc-angle vectors
    `x_k = L_k u_k` [rad] (the curvature vector times the length: every unknown of
    order one, the LM damping the same for every segment), with the bend of every
    segment limited to `|x_k| <= max_bend` [rad]."""

    lengths: Float[Array, " segments"] = eqx.field(converter=jnp.asarray)
    max_bend: Float[Array, ""] = eqx.field(converter=jnp.asarray)

    def tip(self, x):
        u = x / jnp.repeat(self.lengths, 2)
        return tip_position_components(u, self.lengths)

    def project(self, x):
        return _project(x, self.max_bend)

    def excess(self, x):
        return _excess(x, self.max_bend)


class MinirKinematics(eqx.Module):
    """Tip position of MINIR-II from its arc angles `alpha` (see `MinirII`), each
    segment's arc angle (twice the seed's bending angle) at most `max_bend` [rad]."""

    model: eqx.Module
    max_bend: Float[Array, ""] = eqx.field(converter=jnp.asarray)

    def tip(self, x):
        return self.model.frames(x.reshape(-1, 2))[-1, :3, 3]

    def project(self, x):
        return _project(x, self.max_bend)

    def excess(self, x):
        return _excess(x, self.max_bend)


def _excess(x, max_bend):
    a = x.reshape(-1, 2)
    sq = a[:, 0] ** 2 + a[:, 1] ** 2
    # |x_k| written safely at 0 (its gradient there is never needed: the excess is 0).
    n = jnp.sqrt(jnp.where(sq > 0, sq, 1.0)) * (sq > 0)
    return jnp.maximum(n - max_bend, 0.0)


def _project(x, max_bend):
    a = x.reshape(-1, 2)
    n = jnp.hypot(a[:, 0], a[:, 1])
    f = jnp.where(n > max_bend, max_bend / jnp.where(n > 0, n, 1.0), 1.0)
    return (a * f[:, None]).reshape(-1)


@eqx.filter_jit
def _attempt(kin, targets, x0, scale, tol, iterations):
    def one(t, x):
        # The result is projected onto the limits (it is at most 0.1 tol / scale
        # outside), and its error measured there: every configuration is admissible.
        x = kin.project(_lm_single(kin.tip, t, x, scale, iterations, tol, kin.excess))
        return x, jnp.linalg.norm(kin.tip(x) - t)

    return jax.vmap(one)(targets, x0)


def default_starts(num_segments: int, bend: float = 0.6, num: int = 8):
    """Starting arc-angle vectors [rad], `(num, 2 * segments)`. The straight robot is a
    saddle of the tip error (rank-2 Jacobian), so every start is bent, by `bend` per
    segment: first all segments towards one of four directions, then alternate
    segments opposite (S shapes)."""
    rows = []
    for i in range(num):
        phi = (i % 4) * 0.5 * np.pi + 0.25 * np.pi
        sign = np.where(np.arange(num_segments) % 2 == 1, -1.0, 1.0) if i >= 4 else np.ones(num_segments)
        a = bend * np.stack([np.cos(phi) * sign, np.sin(phi) * sign], -1)
        rows.append(a.reshape(-1))
    return np.stack(rows)


def solve_ik(
    kin,
    targets,
    *,
    scale=None,
    tol: float = 1e-6,
    iterations: int = 40,
    first_iterations: int = 8,
    starts=None,
    chunk: int = 8192,
) -> IKSolution:
    """Batched Levenberg-Marquardt from tip targets to configurations.

    **Arguments:**

    - `kin`: `CCKinematics` or `MinirKinematics` (anything with `tip(x)`, `project(x)`
      and `lengths` or `model.lengths`).
    - `targets`: `(batch, 3)` tip targets [m].
    - `scale`: length scale [m] of the residual; default the robot's length.
    - `tol`: tip error [m] below which a target is solved (its iterations stop).
    - `iterations`: at most this many LM iterations per start.
    - `first_iterations`: iterations of the first pass over all targets (the unsolved
      ones then go on for `iterations` more).
    - `starts`: `(starts, n)` starting configurations; default `default_starts`. All
      targets run from the first; only the unsolved ones go on to the next (on the
      host, padded to powers of two so few shapes compile).
    - `chunk`: targets per compiled call.

    **Returns:**

    An `IKSolution` (NumPy arrays): for each target the first start that solves it,
    else the configuration with the smallest error. Every configuration is admissible
    (the iterates are projected onto the limits).
    """
    lengths = kin.lengths if hasattr(kin, "lengths") else kin.model.lengths
    if scale is None:
        scale = float(np.sum(np.asarray(lengths)))
    targets = np.asarray(targets, dtype=float)
    if targets.ndim != 2 or targets.shape[1] != 3:
        raise ValueError(f"targets must have shape (batch, 3) [m], got {targets.shape}.")
    n = 2 * int(np.asarray(lengths).shape[0])
    starts = default_starts(n // 2) if starts is None else np.asarray(starts, dtype=float)
    num = targets.shape[0]
    x = np.zeros((num, n))
    err = np.full(num, np.inf)
    todo = np.arange(num)
    # Under `vmap` a chunk iterates until its slowest target is done, so the first pass
    # is short (most targets converge in a few iterations) and the stragglers go on from
    # where they stopped, then from the other starts, in small chunks of their own.
    schedule = [(0, first_iterations, False), (0, iterations, True)]
    schedule += [(i, iterations, False) for i in range(1, starts.shape[0])]
    for i, its, warm in schedule:
        if todo.size == 0:
            break
        for lo in range(0, todo.size, chunk):
            idx = todo[lo : lo + chunk]
            size = chunk if idx.size == chunk else max(64, 1 << (idx.size - 1).bit_length())
            size = min(size, chunk)
            fill = np.concatenate([idx, np.repeat(idx[-1:], size - idx.size)])
            x0 = x[fill] if warm else np.broadcast_to(starts[i], (size, n))
            # Budgets and tolerances as arrays: one compilation serves every pass.
            xi, ei = _attempt(
                kin,
                jnp.asarray(targets[fill]),
                jnp.asarray(x0),
                jnp.asarray(scale, float),
                jnp.asarray(tol, float),
                jnp.asarray(its),
            )
            xi, ei = np.asarray(xi)[: idx.size], np.asarray(ei)[: idx.size]
            better = ei < err[idx]
            x[idx[better]] = xi[better]
            err[idx[better]] = ei[better]
        todo = todo[err[todo] > tol]
    ok = np.ones(num, bool)
    return IKSolution(x=x, error=err, within_limits=ok, success=err <= tol, iterations=iterations)


def cc_inverse_kinematics(targets, lengths, max_bend=np.pi, **kwargs):
    """Batched IK of a multi-segment CC robot: tip targets `(batch, 3)` [m] to arc-angle
    vectors `x_k = L_k u_k` (batch, 2 * segments) [rad], each segment's bend
    `|x_k| <= max_bend` [rad]. Convert with `x / L` to curvature vectors, then
    `arc_parameters` or `peripheral_length_change`. Keyword arguments go to
    `solve_ik`."""
    lengths = np.asarray(lengths, dtype=float)
    if lengths.ndim != 1 or not np.all(lengths > 0):
        raise ValueError(f"lengths must be a 1-D array of positive lengths [m], got {lengths}.")
    return solve_ik(CCKinematics(jnp.asarray(lengths), max_bend), targets, **kwargs)


def minir_inverse_kinematics(model, targets, max_bend=0.5 * np.pi, **kwargs):
    """Batched IK of MINIR-II: tip targets `(batch, 3)` [m] to arc angles (batch, 6)
    [rad] and tendon displacements (batch, 12) [m] (`MinirII.displacements`), each
    segment's arc angle (twice the seed's bending angle) at most `max_bend` [rad].
    Returns `(IKSolution, displacements)`; displacements of failed targets are those of
    the best configuration found, flagged by `success`."""
    sol = solve_ik(MinirKinematics(model, max_bend), targets, **kwargs)
    disp = jax.vmap(lambda a: model.displacements(a.reshape(-1, 2)))(jnp.asarray(sol.x))
    return sol, np.asarray(disp)


def cc_tendon_displacements(x, lengths, radius, angles):
    """Tendon displacements [m] (positive = pulled) of a peripherally routed CC robot
    for IK configurations `x` (batch, 2 * segments) [rad] from `cc_inverse_kinematics`:
    `(batch, segments, tendons)`, the Webster-Jones mapping `peripheral_length_change`
    (tendons of segment `j` through segments `1..j`, holes at `radius` [m] and `angles`
    [rad])."""
    lengths = jnp.asarray(lengths, dtype=float)
    u = jnp.asarray(x).reshape(len(x), -1, 2) / lengths[None, :, None]
    return np.asarray(jax.vmap(lambda v: peripheral_length_change(v, lengths, radius, angles))(u))
