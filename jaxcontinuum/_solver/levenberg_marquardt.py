"""Levenberg-Marquardt for least squares `min_x |r(x)|^2`, bounded by projection.

From the Jacobian `J` and residual `r` at the accepted point `x`, the trial point is

    x_trial = P( x - (J^T J + lambda D)^-1 J^T r )                                  (1)

with `D` the identity (Levenberg) or a diagonal Marquardt scaling built from
`diag(J^T J)`, and `P` the projection onto the box `lower <= x <= upper` (none without
bounds). For a wide `J` (more unknowns than residuals, `D = I`) the same step is the
damped minimum-norm step `-J^T (J J^T + lambda I)^-1 r`, an `m x m` solve. A trial is
accepted when its cost is finite and lower; `lambda` is divided by `down` on acceptance
and multiplied by `up` on rejection, clipped to `[lambda_min, lambda_max]`.

`lm_step`, `lm_accept` and `lm_damping` are that rule; `levenberg_marquardt` is the
jittable `lax.while_loop` driver over them, and a host-side loop (whose evaluations
cannot be traced) calls the three functions itself. Optimistix's `LevenbergMarquardt`
takes no bounds and sets `lambda` from a trust radius, so it cannot reproduce the
projected iterations the callers rely on; this module is our own.
"""

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax.numpy as jnp
import jax.tree_util as jtu
from jax import lax
from jaxtyping import Array, Bool, Float, Int


def marquardt_relative(jtj: Float[Array, "n n"]) -> Float[Array, " n"]:
    """Marquardt scaling `diag(J^T J)`, floored at `1e-12` of its largest entry (a
    parameter without effect still gets a finite step)."""
    d = jnp.diag(jtj)
    return jnp.maximum(d, 1e-12 * jnp.maximum(jnp.max(d), 1e-300))


def marquardt_shifted(jtj: Float[Array, "n n"]) -> Float[Array, " n"]:
    """Marquardt scaling `diag(J^T J) + 1e-12 (1 + tr J^T J)` (positive even where
    `J = 0`, e.g. at a slack antagonistic pair)."""
    return jnp.diag(jtj) + 1e-12 * (1.0 + jnp.trace(jtj))


def cholesky_solve_unrolled(M: Float[Array, "n n"], b: Float[Array, " n"]) -> Float[Array, " n"]:
    """`M^-1 b` for a small symmetric positive definite `M` by a Cholesky factorisation
    written out elementwise: it vectorises under `vmap`, where batched LAPACK calls on
    tiny matrices are slow."""
    n = M.shape[0]
    Lc = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            acc = M[i, j] - sum(Lc[i][k] * Lc[j][k] for k in range(j))
            Lc[i][j] = jnp.sqrt(acc) if i == j else acc / Lc[j][j]
    y = []
    for i in range(n):
        y.append((b[i] - sum(Lc[i][k] * y[k] for k in range(i))) / Lc[i][i])
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(Lc[k][i] * x[k] for k in range(i + 1, n))) / Lc[i][i]
    return jnp.stack(x)


def lm_step(
    J: Float[Array, "m n"],
    r: Float[Array, " m"],
    lam,
    x: Float[Array, " n"],
    *,
    scaling: Callable | None = None,
    bounds: tuple | None = None,
    linear_solve: Callable = jnp.linalg.solve,
    wide: str = "primal",
) -> Float[Array, " n"]:
    """The trial point of eq. (1) from `x` with damping `lam`.

    **Arguments:**

    - `J`, `r`, `x`: Jacobian, residual and point (the accepted one).
    - `scaling`: `J^T J -> D` (e.g. `marquardt_relative`), or `None` for `D = I`.
    - `bounds`: `(lower, upper)` arrays of the box, or `None`.
    - `linear_solve`: `(M, b) -> M^-1 b` for the (symmetric positive definite) system.
    - `wide`: `"primal"` always solves the `n x n` system; `"auto"` solves the `m x m`
      one, `D^-1 J^T (J D^-1 J^T + lam I)^-1 r`, where `n >= m` (the same step).

    **Returns:** the trial point; a non-finite step is replaced by no step.
    """
    m, n = J.shape
    if wide not in ("primal", "auto"):
        raise ValueError(f"lm_step: wide must be 'primal' or 'auto', got {wide!r}.")
    jtj = J.T @ J
    d = jnp.ones(n, J.dtype) if scaling is None else scaling(jtj)
    if wide == "auto" and n >= m:
        JD = J / d if scaling is not None else J
        step = -(JD.T @ linear_solve(JD @ J.T + lam * jnp.eye(m, dtype=J.dtype), r))
    else:
        damping = lam * jnp.diag(d) if scaling is not None else lam * jnp.eye(n, dtype=J.dtype)
        step = -linear_solve(jtj + damping, J.T @ r)
    step = jnp.where(jnp.all(jnp.isfinite(step)), step, 0.0)
    trial = x + step
    if bounds is not None:
        trial = jnp.clip(trial, bounds[0], bounds[1])
    return trial


def lm_accept(cost_trial, cost):
    """Whether a trial is accepted: its cost is finite and below the current one."""
    return jnp.isfinite(cost_trial) & (cost_trial < cost)


def lm_damping(accepted, lam, *, down: float = 3.0, up: float = 4.0, lam_min: float = 1e-9, lam_max: float = jnp.inf):
    """The next damping: `lam / down` after an accepted trial, `lam * up` after a
    rejected one, clipped to `[lam_min, lam_max]`."""
    return jnp.clip(jnp.where(accepted, lam / down, lam * up), lam_min, lam_max)


class LevenbergMarquardtResult(eqx.Module):
    """What `levenberg_marquardt` returns.

    - `x`, `residual`, `jacobian`, `aux`, `ok`: the best accepted point and its
      evaluation (`ok` as the evaluation reported it).
    - `cost`: `|residual|^2` (`inf` when no evaluation was usable).
    - `damping`: the final `lambda`.
    - `iterations`: evaluations made inside the loop.
    - `converged`: `|residual| <= tol`; `False` when the loop stopped for any other
      reason (budget spent, stalled), whatever `x` is.
    - `stalled`: the loop stopped because the step vanished, the damping exceeded its
      limit or no evaluation was usable.
    """

    x: Float[Array, " n"]
    residual: Float[Array, " m"]
    jacobian: Float[Array, "m n"]
    aux: Any
    ok: Bool[Array, ""]
    cost: Float[Array, ""]
    damping: Float[Array, ""]
    iterations: Int[Array, ""]
    converged: Bool[Array, ""]
    stalled: Bool[Array, ""]


def levenberg_marquardt(
    evaluate: Callable,
    x0: Float[Array, " n"],
    aux0: Any,
    *,
    num_residuals: int,
    tol,
    max_iterations,
    lam0: float = 1e-3,
    down: float = 3.0,
    up: float = 4.0,
    lam_min: float = 1e-9,
    lam_max: float = jnp.inf,
    scaling: Callable | None = None,
    bounds: tuple | None = None,
    linear_solve: Callable = jnp.linalg.solve,
    wide: str = "primal",
    stall_step: float | None = None,
    stall_damping: float = jnp.inf,
    evaluate_start_in_loop: bool = False,
) -> LevenbergMarquardtResult:
    """Projected Levenberg-Marquardt as one `lax.while_loop` (eq. 1), jittable.

    **Arguments:**

    - `evaluate(x, aux) -> (r, J, aux, ok)`: residual (m,), Jacobian (m, n), any
      auxiliary pytree (e.g. a warm start) and whether the evaluation is valid; it
      receives the accepted point's `aux`. A trial is usable when `ok` and `r`, `J`
      are finite.
    - `x0`, `aux0`: the start (projected onto `bounds`) and its auxiliary value.
    - `num_residuals`: `m`.
    - `tol`: stop when `|r| <= tol`. `max_iterations`: evaluations in the loop.
    - `lam0`, `down`, `up`, `lam_min`, `lam_max`: the damping rule (`lm_damping`).
    - `scaling`, `bounds`, `linear_solve`, `wide`: the step (`lm_step`).
    - `stall_step`: stop when the next step moves every unknown by less than this,
      relative to the box width (or to `1 + |x|` without bounds); `None`: never.
    - `stall_damping`: stop when `lambda` exceeds this.
    - `evaluate_start_in_loop`: evaluate `x0` as the loop's first iteration (the
      evaluation is then traced once; the start is always accepted, so `lambda` is
      divided once before the first step) instead of before the loop.

    **Returns:** a `LevenbergMarquardtResult`.
    """
    if bounds is not None:
        x0 = jnp.clip(x0, bounds[0], bounds[1])
    dtype = x0.dtype
    n = x0.shape[0]
    lam0 = jnp.asarray(lam0, dtype)

    def usable_cost(r, J, ok):
        return jnp.where(ok & jnp.all(jnp.isfinite(r)) & jnp.all(jnp.isfinite(J)), jnp.sum(r * r), jnp.inf)

    def next_trial(x, r, J, lam):
        trial = lm_step(J, r, lam, x, scaling=scaling, bounds=bounds, linear_solve=linear_solve, wide=wide)
        if stall_step is None:
            tiny = jnp.array(False)
        else:
            width = bounds[1] - bounds[0] if bounds is not None else 1.0 + jnp.abs(x)
            tiny = jnp.max(jnp.abs(trial - x) / width) < stall_step
        return trial, tiny

    if evaluate_start_in_loop:
        init = (
            x0,
            aux0,
            jnp.zeros(num_residuals, dtype),
            jnp.zeros((num_residuals, n), dtype),
            jnp.array(False),
            jnp.asarray(jnp.inf, dtype),
            lam0,
            jnp.array(0),
            jnp.array(False),
            x0,
        )
    else:
        r0, J0, aux0, ok0 = evaluate(x0, aux0)
        cost0 = usable_cost(r0, J0, ok0)
        trial0, tiny0 = next_trial(x0, r0, J0, lam0)
        init = (x0, aux0, r0, J0, ok0, cost0, lam0, jnp.array(0), tiny0 | ~jnp.isfinite(cost0), trial0)

    def cond(c):
        cost, it, stalled = c[5], c[7], c[8]
        return (jnp.sqrt(cost) > tol) & (it < max_iterations) & ~stalled

    def body(c):
        x, aux, r, J, ok, cost, lam, it, _, trial = c
        r2, J2, aux2, ok2 = evaluate(trial, aux)
        cost2 = usable_cost(r2, J2, ok2)
        accept = lm_accept(cost2, cost)
        pick = lambda a, b: jnp.where(accept, a, b)
        x, r, J, ok, cost = pick(trial, x), pick(r2, r), pick(J2, J), pick(ok2, ok), pick(cost2, cost)
        aux = jtu.tree_map(pick, aux2, aux)
        lam = lm_damping(accept, lam, down=down, up=up, lam_min=lam_min, lam_max=lam_max)
        trial, tiny = next_trial(x, r, J, lam)
        stalled = tiny | (lam > stall_damping) | ~jnp.isfinite(cost)
        return x, aux, r, J, ok, cost, lam, it + 1, stalled, trial

    x, aux, r, J, ok, cost, lam, it, stalled, _ = lax.while_loop(cond, body, init)
    converged = jnp.sqrt(cost) <= tol
    return LevenbergMarquardtResult(
        x=x,
        residual=r,
        jacobian=J,
        aux=aux,
        ok=ok,
        cost=cost,
        damping=lam,
        iterations=it,
        converged=converged,
        stalled=stalled & ~converged,
    )


__all__ = [
    "LevenbergMarquardtResult",
    "cholesky_solve_unrolled",
    "levenberg_marquardt",
    "lm_accept",
    "lm_damping",
    "lm_step",
    "marquardt_relative",
    "marquardt_shifted",
]
