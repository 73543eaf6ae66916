"""Adaptive continuation: the direct solve from the guess and, where it fails, the
continuation of the load from the unloaded state or of the actuation from a start
actuation at which the guess is an equilibrium.

One loop holds both, so the root find is traced (and compiled) once.
"""

from typing import Any

import equinox as eqx
import jax.lax as lax
import jax.numpy as jnp
import jax.tree_util as jtu

from ._model import residual_of
from ._solution import _inf_norm
from ._solver.newton import _attempt, _own_loop


class _Static(eqx.Module):
    """The static options of a solve, `(solver, max_steps, max_continuation_steps, tol)`."""

    value: Any = eqx.field(static=True)


def _interpolate(phi_a, phi_b, lam):
    """The actuation `phi_a + lam (phi_b - phi_a)` on inexact leaves (exactly `phi_b` at
    `lam >= 1`); other leaves (flags, indices) are `phi_b`'s."""

    def mix(a, b):
        if not jnp.issubdtype(jnp.asarray(b).dtype, jnp.inexact):
            return b
        return jnp.where(lam >= 1.0, b, a + lam * (b - a))

    return jtu.tree_map(mix, phi_a, phi_b)


def _primal(inputs):
    """Direct solve from the guess, then, if it failed, adaptive continuation: of the
    load from the unloaded state, or, given a start actuation `phi_a` at which the guess
    is an equilibrium, of the actuation from `phi_a` to `phi`; one loop, so the root find
    is traced (and compiled) once."""
    model, phi, (guess, phi_a), static, _ = inputs
    solver, max_steps, max_continuation, tol = static.value
    dtype = guess.dtype
    zero = jnp.zeros((), dtype)
    if phi_a is None:
        path = lambda lam: model.homotopy(phi, lam)  # noqa: E731
        start = model.initial_guess(path(zero))
    else:
        path = lambda lam: _interpolate(phi_a, phi, lam)  # noqa: E731
        start = guess
    # State: (lam, step, y, done, steps, tries, accepted, direct). The first pass tries
    # the full load (lam = 1) from the guess; on failure we restart from lam = 0.
    # A guess that already satisfies the tolerance is the solution: no iteration runs
    # (0 steps). Under `vmap` the loop body runs while any element is not done, so a
    # batch that is solved at its guesses (warm starts at repeated actuations, a rod
    # with tendon loads only, whose guess is exact) costs one residual per element.
    # The residual norm at the full load is carried along where it is known (the guess;
    # the final, converged attempt), so that `solve` need not evaluate it again.
    # For a solver run by `_newton`, the residual at the start of the next attempt is
    # carried too: the first attempt reuses the residual of the guess, and each later one
    # the residual the previous body evaluated, only where the loop goes on (a `cond`;
    # under `vmap` a select, which costs what evaluating it in the attempt did). So a
    # direct solve costs one residual at its guess, not two.
    own = _own_loop(solver)
    f0 = residual_of(model, guess, phi)
    norm0 = _inf_norm(f0)
    solved = norm0 <= tol
    init = (
        zero,
        jnp.ones((), dtype),
        guess,
        solved,
        jnp.array(0),
        jnp.array(0),
        jnp.array(0),
        jnp.array(True),
        norm0,
        f0,
    )

    def keep_going(done, step, tries):
        return (~done) & (tries <= max_continuation) & (step > 1e-4)

    def cond(carry):
        _, step, _, done, _, tries, _, _, _, _ = carry
        return keep_going(done, step, tries)

    def body(carry):
        lam, step, y, done, nsteps, tries, accepted, direct, norm, f = carry
        lam_try = jnp.minimum(lam + step, 1.0)
        if own:
            # Under `vmap` the body also runs for elements whose loop has ended, and
            # their results are dropped; but their attempt would iterate, from a point
            # that does not match `f` (the residual where their last attempt began),
            # and keep the batch's inner loop going. With a zero `f` they take no step.
            f = jnp.where(keep_going(done, step, tries), f, jnp.zeros_like(f))
        y_new, good, k, norm_new = _attempt(model, path(lam_try), y, f, solver, max_steps, tol)
        done = good & (lam_try >= 1.0)
        norm = jnp.where(done, norm_new, norm)
        # After a failed direct attempt: back to the start (the unloaded state, or `phi_a`
        # and the guess) with a quarter step.
        restart = direct & ~good
        lam = jnp.where(good, lam_try, jnp.where(restart, zero, lam))
        y = jnp.where(good, y_new, jnp.where(restart, start, y))
        step = jnp.where(good, 2.0 * step, jnp.where(restart, 0.25, 0.5 * step))
        accepted = accepted + (good & ~direct).astype(int)
        tries = tries + 1
        if own and max_continuation > 0:
            f = lax.cond(
                keep_going(done, step, tries),
                lambda: residual_of(model, y, path(jnp.minimum(lam + step, 1.0))),
                lambda: f,
            )
        return lam, step, y, done, nsteps + k, tries, accepted, jnp.array(False), norm, f

    _, _, value, converged, steps, _, accepted, _, norm, _ = lax.while_loop(cond, body, init)
    # `norm` is the residual at `value` only where the solve converged (see `solve`).
    return value, (converged, steps, accepted, norm)
