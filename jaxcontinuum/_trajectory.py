"""Actuation trajectory optimisation through the equilibrium, for any model.

Given goal values `p*_j` of some output (e.g. the tip's x and y) at `n` points of a
trajectory, find actuations `tau_j` within bounds such that `p(v(tau_j), tau_j) = p*_j`,
where `v(tau)` is the model's equilibrium. This replaces the genetic algorithm of seed 003
(section 3.2, eqs. 45-54) by a projected Levenberg-Marquardt
iteration per goal point, with the Jacobian `dp/dtau` from the implicit function theorem
(`equilibrium_jacobian` at the solved equilibrium, never through the solver's
iterations):

- **bounds** `lower <= tau <= upper` (eq. 54) by projection of every step onto the box;
- **the antagonistic rule** (eqs. 49-50: a tendon and its antagonist never pull
  together) by construction: each pair `(a, b)` is one signed variable `s`,
  `tau_a = max(s, 0)`, `tau_b = max(-s, 0)`, `-upper_b <= s <= upper_a`; the seed's
  penalties `C1, C2` (eqs. 51-53) are then never needed;
- **warm starts**: each point starts from the previous point's actuation and equilibrium;
- **restarts**: a point whose error stays above `tol` is restarted from a fixed set of
  starting actuations (from the unloaded equilibrium, with load continuation), and the
  best result is kept;
- **unreachable points** are never silent: every point reports the closest output found
  (`achieved`), its `error` and `reachable = error <= tol`.

The seed weights the x and y errors by `alpha_f` and `1 - alpha_f` (eq. 46); `weights`
generalises this (default equal weights, `alpha_f = 1/2`).
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.lax as lax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int, PyTree

from . import _scheduling
from ._jacobian import equilibrium_jacobian
from ._model import AbstractEquilibriumModel
from ._solve import solve
from ._solver.levenberg_marquardt import levenberg_marquardt, marquardt_shifted


class TrajectoryResult(eqx.Module):
    """The optimised actuation of a trajectory (`n` goal points, `k` actuators).

    - `actuation` (n, k): the actuation per point (e.g. tendon tensions [N]).
    - `achieved` (n, m): the output at that actuation: the goal where reachable, else the
      closest point found.
    - `error` (n,): weighted Euclidean distance `|W^(1/2) (achieved - goal)|`, in the
      output's units.
    - `reachable` (n,): `error <= tol`.
    - `converged` (n,): whether the equilibrium at `actuation` converged.
    - `iterations` (n,): Levenberg-Marquardt iterations over all starts.
    - `restarts` (n,): starts used beyond the warm start.
    - `equilibrium` (n, dim v): the equilibrium unknowns at each point (warm starts for a
      later solve).
    """

    actuation: Float[Array, "n k"]
    achieved: Float[Array, "n m"]
    error: Float[Array, " n"]
    reachable: Bool[Array, " n"]
    converged: Bool[Array, " n"]
    iterations: Int[Array, " n"]
    restarts: Int[Array, " n"]
    equilibrium: Float[Array, "n dim"]


class _Problem(eqx.Module):
    """The map from optimisation variables to actuation (static structure)."""

    num_actuators: int = eqx.field(static=True)
    pairs: tuple = eqx.field(static=True)
    singles: tuple = eqx.field(static=True)
    lower: Float[Array, " k"]
    upper: Float[Array, " k"]

    @property
    def num_variables(self) -> int:
        return len(self.pairs) + len(self.singles)

    def bounds(self):
        lo = [-self.upper[b] for _, b in self.pairs] + [self.lower[i] for i in self.singles]
        hi = [self.upper[a] for a, _ in self.pairs] + [self.upper[i] for i in self.singles]
        return jnp.stack(lo), jnp.stack(hi)

    def actuation(self, x):
        tau = jnp.zeros(self.num_actuators, x.dtype)
        for k, (a, b) in enumerate(self.pairs):
            tau = tau.at[a].set(jnp.maximum(x[k], 0.0)).at[b].set(jnp.maximum(-x[k], 0.0))
        for k, i in enumerate(self.singles):
            tau = tau.at[i].set(x[len(self.pairs) + k])
        return tau

    def variables(self, tau):
        xs = [tau[a] - tau[b] for a, b in self.pairs] + [tau[i] for i in self.singles]
        return jnp.stack(xs)


def _problem(num_actuators, lower, upper, pairs):
    lower = np.broadcast_to(np.asarray(lower, float), (num_actuators,))
    upper = np.broadcast_to(np.asarray(upper, float), (num_actuators,))
    if np.any(~np.isfinite(upper)) or np.any(upper <= lower):
        raise ValueError(
            f"optimise_trajectory: bounds need finite upper > lower for every actuator; got "
            f"lower={lower}, upper={upper}."
        )
    pairs = tuple((int(a), int(b)) for a, b in pairs)
    used = [i for p in pairs for i in p]
    if len(set(used)) != len(used) or not all(0 <= i < num_actuators for i in used):
        raise ValueError(
            f"optimise_trajectory: pairs must use distinct actuator indices in [0, {num_actuators}); got {pairs}."
        )
    if any(lower[i] != 0 for i in used):
        raise ValueError(
            "optimise_trajectory: paired (antagonistic) actuators need lower bound 0 (the released tendon is slack)."
        )
    singles = tuple(i for i in range(num_actuators) if i not in used)
    return _Problem(num_actuators, pairs, singles, jnp.asarray(lower), jnp.asarray(upper))


def _evaluate(model, problem, make_actuation, output, x, v, target, sqrt_w, max_steps):
    """Residual, its Jacobian in `x` (implicit function theorem at the solved
    equilibrium, `equilibrium_jacobian`), the output, the equilibrium and whether it
    converged."""

    def build(x):
        return model, model.check_actuation(make_actuation(problem.actuation(x)))

    sol = solve(model, build(x)[1], guess=v, max_steps=max_steps, max_continuation_steps=8)
    p = output(sol.outputs)
    J = sqrt_w[:, None] * equilibrium_jacobian(build, sol.value, x, lambda out, _: output(out))
    r = sqrt_w * (p - target)
    return r, J, p, sol.value, sol.converged


def _lm(model, problem, make_actuation, output, x, v, target, sqrt_w, tol, max_iterations, max_steps):
    """Projected Levenberg-Marquardt from `(x, v)` (`levenberg_marquardt` with Marquardt
    scaling, the box of `problem.bounds()`, and a stop when the step stalls or the
    damping explodes: a bound or a local minimum). The start is evaluated as the first
    iteration, so the solve is traced once."""

    def evaluate(x, aux):
        v, _ = aux
        r, J, p, v2, ok = _evaluate(model, problem, make_actuation, output, x, v, target, sqrt_w, max_steps)
        return r, J, (v2, p), ok

    m = target.shape[0]
    res = levenberg_marquardt(
        evaluate,
        x,
        (v, jnp.zeros(m, x.dtype)),
        num_residuals=m,
        tol=tol,
        max_iterations=max_iterations,
        scaling=marquardt_shifted,
        bounds=problem.bounds(),
        stall_step=1e-12,
        stall_damping=1e10,
        evaluate_start_in_loop=True,
        **_DAMPING,
    )
    v, p = res.aux
    return res.x, v, p, jnp.sqrt(res.cost), res.ok, res.iterations


# The damping rule (`lm_damping`): start 1e-3, / 3 on an accepted trial, x 4 on a
# rejected one.
_DAMPING = {"lam0": 1e-3, "down": 3.0, "up": 4.0, "lam_min": 1e-9}


def _run(model, problem, make_actuation, output, targets, x0, v0, starts, sqrt_w, tol, max_iterations, max_steps):
    """One chunk of goal points, jitted, through the runner now in use
    (`_scheduling.set_runner`; a caching runner may key on `make_actuation` and `output`,
    so they should be picklable: module-level functions or modules)."""
    return _scheduling.run(
        _run_jit,
        "jaxcontinuum._trajectory.run",
        (model, problem, make_actuation, output, targets, x0, v0, starts, sqrt_w, tol),
        (max_iterations, max_steps),
    )


def _run_impl(model, problem, make_actuation, output, targets, x0, v0, starts, sqrt_w, tol, max_iterations, max_steps):
    def point(carry, target):
        x_prev, v_prev = carry
        # Restarts begin from the unloaded equilibrium (the solve continues the load).
        v_start = model.initial_guess(make_actuation(problem.actuation(x_prev)))
        candidates = jnp.concatenate([x_prev[None], starts])
        nan = jnp.asarray(jnp.inf, x_prev.dtype)
        best0 = (x_prev, v_prev, jnp.full(targets.shape[1], jnp.nan, x_prev.dtype), nan, jnp.array(False), jnp.array(0))

        def cond(c):
            k, best = c
            return (k < candidates.shape[0]) & ~(best[3] <= tol)

        def body(c):
            k, best = c
            guess = jnp.where(k == 0, v_prev, v_start)
            new = _lm(
                model,
                problem,
                make_actuation,
                output,
                candidates[k],
                guess,
                target,
                sqrt_w,
                tol,
                max_iterations,
                max_steps,
            )
            better = new[3] < best[3]
            merged = jax.tree_util.tree_map(lambda a, b: jnp.where(better, a, b), new[:5], best[:5])
            return k + 1, merged + (best[5] + new[5],)

        k, best = lax.while_loop(cond, body, (jnp.array(0), best0))
        x, v, p, err, ok, it = best
        # Warm-start the next point from this one only where it converged.
        carry = (jnp.where(ok, x, x_prev), jnp.where(ok, v, v_prev))
        return carry, (problem.actuation(x), p, err, ok, it, k - 1, v)

    _, out = lax.scan(point, (x0, v0), targets)
    return out


_run_jit = eqx.filter_jit(_run_impl)


def optimise_trajectory(
    model: AbstractEquilibriumModel,
    targets: Float[Array, "n m"],
    make_actuation: Callable[[Float[Array, " k"]], PyTree],
    output: Callable[[PyTree], Float[Array, " m"]],
    *,
    num_actuators: int,
    upper,
    lower=0.0,
    pairs=(),
    weights=None,
    tol: float = 1e-6,
    initial=None,
    starts=None,
    num_starts: int = 6,
    max_iterations: int = 40,
    max_steps: int = 16,
    seed: int = 0,
    chunk_size: int = 16,
) -> TrajectoryResult:
    """Optimise the actuation at every goal point of a trajectory (see module docstring).

    **Arguments:**

    - `model`: any `AbstractEquilibriumModel`.
    - `targets`: `(n, m)` goal values of `output`, one row per trajectory point, in order.
    - `make_actuation`: `tau (k,) -> phi`, the model's actuation from the optimised values
      (e.g. `VertebraLoads`). It and `output` are static: pass the same function objects
      (module-level functions, not fresh lambdas) to reuse the compiled optimiser.
    - `output`: `outputs -> (m,)`, the optimised output (e.g. `lambda o: o.tip_position[:2]`).
    - `num_actuators`: `k`.
    - `upper`, `lower`: bounds, scalars or `(k,)` (eq. 54: 0 and 2.5 N for the snake).
    - `pairs`: antagonistic pairs of actuator indices (eqs. 49-50); never both nonzero.
    - `weights`: `(m,)` error weights (eq. 46's `alpha_f, 1 - alpha_f`), default ones.
    - `tol`: error below which a point is reached (output units; 1e-6 m by default),
      positive and finite.
    - `initial`: `(k,)` actuation to start the first point from; default a small pull.
    - `starts`: `(r, k)` restart actuations; default `num_starts` reproducible random ones
      in the bounds (`seed`), respecting the pairs.
    - `max_iterations`: Levenberg-Marquardt iterations per start; `max_steps`: Newton
      steps per equilibrium solve (warm started).
    - `chunk_size`: goal points per compiled call (any `n` reuses one compilation).

    **Returns:**

    A `TrajectoryResult` (NumPy arrays). Unreachable points have `reachable = False`,
    `achieved` the closest output found and `error` its distance.
    """
    targets = jnp.asarray(targets, dtype=float)
    if targets.ndim != 2 or targets.shape[0] == 0:
        raise ValueError(f"optimise_trajectory: targets must be (n, m) with n >= 1, got {targets.shape}.")
    if not bool(jnp.all(jnp.isfinite(targets))):
        raise ValueError("optimise_trajectory: targets contain NaN or inf.")
    # Checked before compiling: a NaN tolerance would only show once every point ran.
    if np.ndim(tol) != 0 or not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"optimise_trajectory: tol must be a positive finite number, got {tol!r}.")
    problem = _problem(num_actuators, lower, upper, pairs)
    lo, hi = (np.asarray(b) for b in problem.bounds())
    m = targets.shape[1]
    w = jnp.ones(m) if weights is None else jnp.broadcast_to(jnp.asarray(weights, float), (m,))
    if bool(jnp.any(w < 0)) or not bool(jnp.any(w > 0)):
        raise ValueError(f"optimise_trajectory: weights must be >= 0, not all 0; got {w}.")
    if initial is None:
        x0 = 0.02 * jnp.asarray(hi)
    else:
        x0 = problem.variables(jnp.asarray(initial, float))
    if starts is None:
        rng = np.random.default_rng(seed)
        xs = lo + (hi - lo) * rng.uniform(0.1, 0.9, (num_starts, problem.num_variables))
    else:
        xs = np.stack([np.asarray(problem.variables(jnp.asarray(s, float))) for s in starts])
    v0 = model.initial_guess(make_actuation(problem.actuation(x0)))
    # Fixed-size chunks (the last padded by repeating its final goal), carrying the warm
    # start across: every trajectory length reuses one compiled optimiser.
    n = targets.shape[0]
    pieces = []
    for start in range(0, n, chunk_size):
        chunk = targets[start : start + chunk_size]
        real = chunk.shape[0]
        if real < chunk_size:
            chunk = jnp.concatenate([chunk, jnp.repeat(chunk[-1:], chunk_size - real, 0)])
        out = jax.device_get(
            _run(
                model,
                problem,
                make_actuation,
                output,
                chunk,
                x0,
                v0,
                jnp.asarray(xs),
                jnp.sqrt(w),
                jnp.asarray(tol, float),
                max_iterations,
                max_steps,
            )
        )
        out = [np.asarray(o)[:real] for o in out]
        pieces.append(out)
        ok_any = np.nonzero(out[3])[0]
        if ok_any.size:
            j = ok_any[-1]
            x0 = problem.variables(jnp.asarray(out[0][j]))
            v0 = jnp.asarray(out[6][j])
    tau, p, err, ok, it, k, v = (np.concatenate(parts) for parts in zip(*pieces))
    return TrajectoryResult(
        actuation=np.asarray(tau),
        achieved=np.asarray(p),
        error=np.asarray(err),
        reachable=np.asarray(err) <= tol,
        converged=np.asarray(ok),
        iterations=np.asarray(it),
        restarts=np.asarray(k),
        equilibrium=np.asarray(v),
    )


__all__ = ["optimise_trajectory", "TrajectoryResult"]
