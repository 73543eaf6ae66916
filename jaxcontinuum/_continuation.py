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
    """The static options of a solve, `(solver, max_steps, max_continuation_steps, tol,
    failure_residual)`."""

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
    is traced (and compiled) once.

    Returns `(value, (converged, steps, accepted, norm))`: `norm` is the residual's
    infinity norm at `value` where it converged; where it did not, for a solver run by
    `_newton` with `failure_residual` (the last entry of the static options), the norm
    at `(value, phi)`, else `inf`."""
    model, phi, (guess, phi_a), static, _ = inputs
    solver, max_steps, max_continuation, tol, failure_residual = static.value
    dtype = guess.dtype
    zero = jnp.zeros((), dtype)
    if phi_a is None:
        path = lambda lam: model.homotopy(phi, lam)  # noqa: E731
        start = model.initial_guess(path(zero))
    else:
        path = lambda lam: _interpolate(phi_a, phi, lam)  # noqa: E731
        start = guess
    # State: (lam, step, y, done, steps, tries, accepted, direct, norm, final). The first
    # pass tries the full load (lam = 1) from the guess; on failure we restart from
    # lam = 0. Each pass begins with the residual at its start point and load (for a
    # solver run by `_newton`; one residual in the program for every pass, the guess's
    # included): a guess that already satisfies the tolerance is the solution, and its
    # attempt takes no iteration (0 steps). Under `vmap` the loop body runs while any
    # element is not done, so a batch that is solved at its guesses (warm starts at
    # repeated actuations, a rod with tendon loads only, whose guess is exact) costs one
    # residual per element. Where a solve fails and `failure_residual` asks for its
    # residual, one last pass evaluates it at `(value, phi)` and attempts nothing.
    own = _own_loop(solver)
    failure = own and failure_residual
    init = (
        zero,
        jnp.ones((), dtype),
        guess,
        jnp.array(False),
        jnp.array(0),
        jnp.array(0),
        jnp.array(0),
        jnp.array(True),
        jnp.array(jnp.inf, dtype),
        jnp.array(False),
    )

    def keep_going(done, step, tries):
        return (~done) & (tries <= max_continuation) & (step > 1e-4)

    def cond(carry):
        _, step, _, done, _, tries, _, _, _, final = carry
        go = keep_going(done, step, tries)
        return go | (~done & ~final) if failure else go

    def body(carry):
        lam, step, y, done, nsteps, tries, accepted, direct, norm, final = carry
        going = keep_going(done, step, tries)
        lam_try = jnp.minimum(lam + step, 1.0)
        if failure:
            lam_try = jnp.where(going, lam_try, 1.0)
        phi_try = path(lam_try)
        if own:
            f = residual_of(model, y, phi_try)
            # An element that is not going on (under `vmap` the body also runs for
            # elements whose loop has ended, and their results are dropped; and the last
            # pass of a failed solve) takes no step: with a zero residual its attempt
            # does not iterate.
            f_attempt = jnp.where(going, f, jnp.zeros_like(f))
        else:
            f_attempt = None
        y_new, good, k, norm_new = _attempt(model, phi_try, y, f_attempt, solver, max_steps, tol)
        good = good & going
        newly_done = good & (lam_try >= 1.0)
        norm = jnp.where(newly_done, norm_new, norm)
        if failure:
            norm = jnp.where(going, norm, _inf_norm(f).astype(norm.dtype))
            final = final | ~going
        # After a failed direct attempt: back to the start (the unloaded state, or `phi_a`
        # and the guess) with a quarter step.
        restart = direct & ~good & going
        lam = jnp.where(good, lam_try, jnp.where(restart, zero, lam))
        y = jnp.where(good, y_new, jnp.where(restart, start, y))
        step = jnp.where(good, 2.0 * step, jnp.where(restart, 0.25, jnp.where(going, 0.5 * step, step)))
        accepted = accepted + (good & ~direct).astype(int)
        tries = tries + going.astype(int)
        nsteps = nsteps + jnp.where(going, k, 0)
        return lam, step, y, done | newly_done, nsteps, tries, accepted, direct & ~going, norm, final

    _, _, value, converged, steps, _, accepted, _, norm, _ = lax.while_loop(cond, body, init)
    return value, (converged, steps, accepted, norm)
