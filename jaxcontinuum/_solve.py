"""`solve`: the equilibrium of any model, `w(v, phi; theta) = 0`, with honest result codes.

Newton (or any optimistix root finder / least-squares solver) from a warm start, falling
back to adaptive load continuation when the direct solve fails; gradients with respect to
the actuation and every parameter by the implicit function theorem (the solver iterations
are never differentiated). A solution is `successful` only when the model's dimensionless
residual is below `tol` at the returned point, whatever the solver said.
"""

import equinox as eqx
import jax
import jax.flatten_util
import jax.lax as lax
import jax.numpy as jnp
import jax.tree_util as jtu
import optimistix as optx
from jaxtyping import Array, Float, PyTree

from . import _cache
from ._adjoint import _solve_implicit, _solve_joint
from ._checks import compiled_checks, compiled_checks_mode, is_concrete
from ._continuation import _Static
from ._model import AbstractEquilibriumModel, supplies
from ._solution import _residual_norm, default_tol, RESULTS, Solution
from ._solver.broyden import Broyden
from ._solver.newton import _own_loop, default_solver


def solve(
    model: AbstractEquilibriumModel,
    phi: PyTree,
    *,
    guess: Float[Array, " n"] | None = None,
    solver: optx.AbstractRootFinder | optx.AbstractLeastSquaresSolver | None = None,
    tol: float | None = None,
    max_steps: int = 32,
    max_continuation_steps: int = 24,
    continuation_start: PyTree | str | None = None,
    outputs: bool = True,
    throw: bool = False,
    failure_residual: bool = True,
) -> Solution:
    """Solve a model's equilibrium `w(v, phi; theta) = 0`.

    **Arguments:**

    - `model`: an `AbstractEquilibriumModel` (its array fields are the parameters).
    - `phi`: the actuation and loads, in the model's own pytree form.
    - `guess`: a warm start for `v` (e.g. `previous_solution.value`); default: the
      model's unloaded state.
    - `solver`: `optx.Newton` (default, with tolerances a tenth of `tol`), `Broyden`
      (Jacobian reuse: fewer forward-mode Jacobians, more but cheaper iterations), or
      any other optimistix root finder or least-squares solver. For the first two,
      `solve` runs its own loop (see `_newton`): it stops at the first iterate whose
      residual meets the solver's `atol` (`optx.Newton`'s `rtol`, a step-size test, is
      not used) and polishes it by one chord step, so `num_steps` counts the iterations
      actually needed (for Newton, its Jacobians).
    - `tol`: the convergence tolerance on the infinity norm of the dimensionless residual;
      default `default_tol` of the working precision (1e-9 in float64).
    - `max_steps`: iterations per solver attempt.
    - `max_continuation_steps`: continuation attempts if the direct solve fails.
    - `continuation_start`: an actuation `phi_a` (the same pytree structure and shapes
      as `phi`) at which `guess` is an equilibrium, e.g. the previous sample of a
      recording or the previous point of a path. If the direct solve fails, the
      continuation then follows the actuation `phi_a + lam (phi - phi_a)` from
      `(phi_a, guess)` at `lam = 0` to `phi` at `lam = 1` (inexact leaves interpolated,
      others `phi`'s), instead of the load from the unloaded state: it stays on the
      branch of equilibria through `guess` (a bistable model, or a strongly bent robot
      whose load continuation from straight would need far more steps). Requires
      `guess`. The result is checked at `phi` as always, so a `guess` that is not an
      equilibrium at `phi_a` costs iterations but not honesty; gradients do not depend
      on `phi_a`. `continuation_start="model"` takes `phi_a` from the model's
      `continuation_start(phi)` hook and starts from the model's `initial_guess` there
      (which the hook makes an equilibrium, or close to one), so it needs no `guess`.
      On a rod robot with a tip load that is the tendon-only shape, which its guess
      solves exactly without gravity.
    - `outputs`: whether to evaluate `model.outputs` at the solution.
    - `throw`: raise if the solve failed. Leave `False` under `vmap`, where one failure
      would fail the whole batch; each element then carries its own `result`.
    - `failure_residual`: evaluate the residual of a *failed* solve at its returned
      value for `Solution.residual` (a converged solve reports the residual its last
      iteration computed, at no extra cost). For `optx.Newton` and `Broyden` it is
      one last pass of the solve's loop, which only failed solves take; for other
      solvers a separate evaluation, which under `vmap` every element pays (a batched
      `lax.cond` runs both branches). With `False` a failed solve reports `inf`
      instead, which `solve_batch` uses for its direct pass (whose failures it solves
      again).

    **Returns:**

    A `Solution`. Gradients of `value` and `outputs` with respect to `phi` and to the
    model's parameters come from the implicit function theorem,
    `dv/dx = -(dw/dv)^-1 dw/dx`, evaluated at the solution. A model that overrides
    `residual_jacobian(v, phi)` has it used for `dw/dv`, in Newton and in these
    gradients (see `AbstractEquilibriumModel`). Where the solve did not converge, every
    derivative of `value` and `outputs` (forward or reverse mode, each element of a
    `vmap` on its own) is NaN: the theorem needs a root, and a finite number there would
    look like a derivative. It reaches whatever the failed solve's inputs feed, even
    through a weight of 0 or a `jnp.where(sol.converged, x, 0.0)` (`0 * NaN` is NaN): a
    loss over several solves that share parameters needs every solve converged, or the
    failed ones left out before differentiating (`equilibrium_jacobian(..., valid=...)`
    gives failed rows of 0 instead). With `throw=True` a failed solve raises its result's
    message instead, under `jax.grad` too.
    """
    # With the caches on (`enable_cache`), inputs whose values are known are checked
    # now, before anything compiles (a bad input fails at once, with a `ValueError`
    # naming it), and the program then holds no checks: no host callback, so that it
    # can be stored. It is then called through the cache of exported programs, which
    # skips tracing in a later process. Traced inputs (under the caller's `jit`, `vmap`
    # or `grad`) are checked in the program, as they are with the caches off.
    concrete = _cache.enabled() and is_concrete(*jtu.tree_leaves((model, phi, guess, continuation_start)))
    if concrete:
        model.check_actuation(phi)
        if continuation_start is not None and not isinstance(continuation_start, str):
            model.check_actuation(continuation_start)
    static = (solver, tol, max_steps, max_continuation_steps, outputs, throw and not concrete, failure_residual)
    static = static + ("off" if concrete else compiled_checks_mode(),)
    args = (model, phi, guess, continuation_start)
    sol = _cache.call(_solve_positional, "jaxcontinuum.solve", args, static) if concrete else None
    if sol is None:
        sol = _solve_positional(*args, *static)
    if throw and concrete and not bool(sol.result == RESULTS.successful):
        raise RuntimeError(RESULTS[sol.result])
    return sol


def _solve_positional(
    model,
    phi,
    guess,
    continuation_start,
    solver,
    tol,
    max_steps,
    max_continuation_steps,
    outputs,
    throw,
    failure,
    checks,
):
    return _solve(
        model,
        phi,
        guess=guess,
        solver=solver,
        tol=tol,
        max_steps=max_steps,
        max_continuation_steps=max_continuation_steps,
        continuation_start=continuation_start,
        outputs=outputs,
        throw=throw,
        failure_residual=failure,
        checks=checks,
    )


@eqx.filter_jit
def _solve(
    model,
    phi,
    *,
    guess,
    solver,
    tol,
    max_steps,
    max_continuation_steps,
    continuation_start,
    outputs,
    throw,
    failure_residual,
    checks,
) -> Solution:
    """`solve`'s program; `checks` is the mode of its compiled input checks."""
    with compiled_checks(checks):
        return _solve_body(
            model,
            phi,
            guess,
            solver,
            tol,
            max_steps,
            max_continuation_steps,
            continuation_start,
            outputs,
            throw,
            failure_residual,
        )


def _solve_body(
    model,
    phi,
    guess,
    solver,
    tol,
    max_steps,
    max_continuation_steps,
    continuation_start,
    outputs,
    throw,
    failure_residual,
):
    phi = model.check_actuation(phi)
    if isinstance(continuation_start, str):
        if continuation_start != "model":
            raise ValueError(
                f"solve: continuation_start must be an actuation, 'model' or None, got {continuation_start!r}."
            )
        if not supplies(model, "continuation_start"):
            raise ValueError(
                f"solve: continuation_start='model' needs the model's continuation_start(phi) "
                f"hook, which {type(model).__name__} does not have."
            )
        if guess is not None:
            raise ValueError(
                "solve: continuation_start='model' starts from the model's guess at its start "
                "actuation; pass no guess with it."
            )
        continuation_start = model.continuation_start(phi)
        guess = model.initial_guess(model.check_actuation(continuation_start))
    if continuation_start is not None:
        if guess is None:
            raise ValueError(
                "solve: continuation_start needs guess, the equilibrium at that actuation "
                "(e.g. the previous solution's value)."
            )
        phi_a = model.check_actuation(continuation_start)
        struct_a, struct = jtu.tree_structure(phi_a), jtu.tree_structure(phi)
        shapes_a = [jnp.shape(x) for x in jtu.tree_leaves(phi_a)]
        shapes = [jnp.shape(x) for x in jtu.tree_leaves(phi)]
        if struct_a != struct or shapes_a != shapes:
            raise ValueError(
                "solve: continuation_start must have the structure and shapes of phi, got "
                f"{struct_a} with shapes {shapes_a} against {struct} with shapes {shapes}."
            )
        phi_a = lax.stop_gradient(phi_a)
    else:
        phi_a = None
    if guess is None:
        guess = model.initial_guess(phi)
    guess = jnp.asarray(guess)
    dtype = guess.dtype
    if tol is None:
        tol = default_tol(dtype)
    if solver is None:
        solver = default_solver(tol)
    static = _Static((solver, max_steps, max_continuation_steps, tol, failure_residual))
    out = None
    inputs = (model, phi, (guess, phi_a), static)
    jacobian = supplies(model, "residual_jacobian")
    if outputs and supplies(model, "residual_and_outputs") and not jacobian:
        value, (converged, steps, used, norm), out = _solve_joint(inputs)
    else:
        value, (converged, steps, used, norm) = _solve_implicit(inputs)
    norm = lax.stop_gradient(norm)
    if failure_residual and not _own_loop(solver):
        # (`_primal` evaluates it for the solvers it runs by `_newton`.)
        norm = lax.cond(
            converged,
            lambda: norm,
            lambda: _residual_norm(model, lax.stop_gradient(value), phi).astype(norm.dtype),
        )
    elif not failure_residual:
        norm = jnp.where(converged, norm, jnp.inf)
    result = RESULTS.where(converged, RESULTS.successful, RESULTS.continuation_failed)
    if throw:
        value = result.error_if(value, result != RESULTS.successful)
    if outputs and out is None:
        out = model.outputs(value, phi)
    return Solution(
        value=value,
        outputs=out,
        result=result,
        residual=norm,
        num_steps=steps,
        num_continuation_steps=used,
    )


def residual_jacobians(model: AbstractEquilibriumModel, v, phi):
    """`(dw/dv, dw/dphi)` at `(v, phi)`, with `phi` flattened to a vector; `dw/dv` from
    the model's `residual_jacobian` (by default forward mode)."""
    flat, unravel = jax.flatten_util.ravel_pytree(phi)
    dw_dv = model.residual_jacobian(v, phi)
    dw_dphi = jax.jacfwd(lambda f: model.residual(v, unravel(f)))(flat)
    return dw_dv, dw_dphi


def batch_solver(kind: str, model=None):
    """The root finder of `solve_batch`'s vmapped solves, by name:

    - `"broyden"`: Broyden's method without refreshes (`Broyden(refresh=None)`, see
      there why not under `vmap`), from a forward-difference first Jacobian (exact where
      the model has its own `residual_jacobian`);
    - `"newton"`: `solve`'s default Newton;
    - `"auto"` (the default of `solve_batch`): `"newton"` for a model with its own
      `residual_jacobian` (an exact Jacobian that is cheap), else `"broyden"`, whose
      iterations cost one residual where forward mode's Jacobian costs one JVP per
      unknown.

    Returns `None` for Newton (`solve`'s default solver), else the solver."""
    if kind == "auto":
        kind = "newton" if model is not None and supplies(model, "residual_jacobian") else "broyden"
    if kind == "newton":
        return None
    if kind == "broyden":
        # Broyden's last (chord) step uses its approximate Jacobian, so its point is only
        # about as accurate as its stopping test: in float64 that test is a thousandth of
        # the tolerance (superlinear convergence makes the extra digits cost about one
        # residual), in float32 a tenth (a thousandth would be near rounding).
        dtype = jnp.result_type(float)
        factor = 0.1 if jnp.finfo(dtype).bits < 64 else 1e-3
        # Its first Jacobian by forward differences: under `vmap` one residual per
        # unknown, cheaper than forward mode's JVPs.
        return Broyden(atol=factor * default_tol(dtype), refresh=None, initial_jacobian="forward_difference")
    raise ValueError(f"solver must be 'auto', 'broyden' or 'newton', got {kind!r}.")
