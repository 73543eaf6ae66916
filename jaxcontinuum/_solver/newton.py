"""`solve`'s own Newton loop (for `optx.Newton` and `Broyden`) and one root-find attempt.

Other optimistix root finders and least-squares solvers run through `optx.root_find`;
every attempt reports an honest result: the residual norm at the point it returns.
"""

import jax.lax as lax
import jax.numpy as jnp
import lineax as lx
import optimistix as optx

from .._model import jacobian_of, residual_of, supplies
from .._solution import _inf_norm, _residual_norm
from .broyden import _forward_difference_jacobian, Broyden


def default_solver(tol: float) -> optx.Newton:
    """`solve`'s solver when none is given: Newton's method, its tolerances a tenth of
    `tol`."""
    return optx.Newton(rtol=0.1 * tol, atol=0.1 * tol)


def _residual_fn(v, args):
    model, phi = args
    return residual_of(model, v, phi)


def _runs_own_newton(solver) -> bool:
    return isinstance(solver, optx.Newton) and solver.cauchy_termination


def _own_loop(solver) -> bool:
    """Whether `solve` runs `solver` by its own loop (`_newton`), not by optimistix."""
    return _runs_own_newton(solver) or isinstance(solver, Broyden)


def _dw_dv(model, y, phi):
    return jacobian_of(model, y, phi)


def _newton(model, phi, y0, f0, solver, max_steps):
    """Newton's method as `solve` runs it for an `optx.Newton` solver (the default) or a
    `Broyden`: the step of `optx.Newton`, `y <- y - (dw/dv)^-1 w`, with `dw/dv` from the
    model's `residual_jacobian` (by default forward mode; for `Broyden`, only where it
    refreshes).

    It stops at the first iterate whose residual meets `atol` in `solver.norm`, and then
    takes one more step with the Jacobian it already has (a chord step, one residual).
    `optx.Newton`'s Cauchy test also asks for a small step, which costs a whole
    Jacobian at a point that has already converged. Near the root the chord step
    contracts the error by the Jacobian's change over the last step, so the returned
    point is as accurate as Newton's next iterate would be. Stops early on a non-finite
    iterate, which `_attempt` then reports as a failure.

    Returns `(y, w(y), steps)`: `steps` iterations (linear solves) were taken."""
    broyden = isinstance(solver, Broyden)

    def small(f):
        return solver.norm(jnp.abs(f) / solver.atol) < 1

    def step_from(jac, y, f):
        diff = lx.linear_solve(lx.MatrixLinearOperator(jac), f, solver.linear_solver, throw=False).value
        y_new = y - diff
        return y_new, residual_of(model, y_new, phi)

    def newton(f, step):
        return ~small(f) & (step < max_steps) & jnp.all(jnp.isfinite(f))

    # The chord step is the loop's last iteration (one residual in the program for both):
    # once Newton stops (converged, out of steps or not finite), one more iteration
    # reuses the Jacobian it has and keeps the result only where it lowers the residual.
    def cond(carry):
        y, f, _, step, chorded = carry
        return newton(f, step) | (~chorded & (step > 0))

    def body(carry):
        y, f, jac, step, chorded = carry
        is_newton = newton(f, step)
        if not broyden:
            jac = lax.cond(is_newton, lambda: _dw_dv(model, y, phi), lambda: jac)
        y_new, f_new = step_from(jac, y, f)
        if broyden:
            dv = y_new - y
            updated = jac + jnp.outer(f_new - f - jac @ dv, dv) / jnp.maximum(jnp.dot(dv, dv), 1e-300)
            jac = jnp.where(is_newton, updated, jac)
            if solver.refresh is not None:
                poor = jnp.max(jnp.abs(f_new)) > solver.refresh * jnp.max(jnp.abs(f))
                jac = lax.cond(is_newton & poor & ~small(f_new), lambda: _dw_dv(model, y_new, phi), lambda: jac)
        better = jnp.all(jnp.isfinite(f_new)) & (jnp.max(jnp.abs(f_new)) < jnp.max(jnp.abs(f)))
        take = is_newton | better
        y = jnp.where(take, y_new, y)
        f = jnp.where(take, f_new, f)
        return y, f, jac, step + is_newton.astype(step.dtype), chorded | ~is_newton

    # Broyden's first Jacobian is evaluated unconditionally (also where the start is
    # already a solution, whose attempt takes no step: a `lax.cond` here cannot hold the
    # forward differences' custom batching rule under `vmap`).
    if not broyden:
        jac0 = jnp.eye(y0.shape[0], dtype=y0.dtype)
    elif solver.initial_jacobian == "forward_difference" and not supplies(model, "residual_jacobian"):
        jac0 = _forward_difference_jacobian(model, y0, f0, phi)
    else:
        jac0 = _dw_dv(model, y0, phi)
    y, f, _, steps, _ = lax.while_loop(cond, body, (y0, f0, jac0, jnp.array(0), jnp.array(False)))
    return y, f, steps


def _attempt(model, phi, guess, f0, solver, max_steps, tol):
    """One root find from `guess`; returns (value, ok, steps, norm) with an honest `ok`:
    `norm` is the residual's infinity norm at `value` (inf if not finite). `f0` is the
    residual at `guess` under `phi` for a solver run by `_newton` (ignored otherwise)."""
    if _own_loop(solver):
        value, f, steps = _newton(model, phi, guess, f0, solver, max_steps)
        norm = _inf_norm(f)
    else:
        sol = optx.root_find(
            _residual_fn,
            solver,
            guess,
            args=(model, phi),
            max_steps=max_steps,
            throw=False,
            # The primal is never differentiated (gradients come from `_rewrite`), so
            # the adjoint here is irrelevant; the default one is cheapest to trace.
        )
        value, steps = sol.value, sol.stats["num_steps"]
        norm = _residual_norm(model, value, phi)
    ok = norm <= tol
    value = jnp.where(jnp.all(jnp.isfinite(value)), value, guess)
    return value, ok, steps, norm
