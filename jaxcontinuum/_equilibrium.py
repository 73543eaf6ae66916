"""The generic equilibrium layer: every model is a root-finding problem `w(v, phi; theta) = 0`.

A model is an `eqx.Module` whose array fields are its physical parameters `theta`. It
supplies a *dimensionless* residual (forces divided by a force scale, moments by a moment
scale, chosen by the model from its loads and stiffness), the initial guess for the zero
load, and its outputs. This module gives every model:

- `solve`: Newton (or any optimistix root finder / least-squares solver) from a warm start,
  falling back to adaptive load continuation when the direct solve fails; gradients with
  respect to the actuation and every parameter by the implicit function theorem (the solver
  iterations are never differentiated);
- honest result codes: a solution is `successful` only when the model's dimensionless
  residual is below `tol` at the returned point, whatever the solver said.
"""

import abc
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.flatten_util
import jax.lax as lax
import jax.numpy as jnp
import jax.tree_util as jtu
import lineax as lx
import optimistix as optx
from jaxtyping import Array, Bool, Float, Int, PyTree


class RESULTS(optx.RESULTS):  # pyright: ignore
    """Result codes of `jaxcontinuum.solve`; `RESULTS[code]` gives the message."""

    continuation_failed = (
        "The equilibrium solve did not converge, neither directly nor by load "
        "continuation. Try a closer `guess` (e.g. the solution of a nearby actuation), "
        "more `max_steps` or `max_continuation_steps`, or check that the loads are "
        "physically attainable (e.g. a tendon robot bent past a full circle)."
    )


class AbstractEquilibriumModel(eqx.Module):
    """A model of the form `w(v, phi; theta) = 0` with outputs `p(v, phi; theta)`.

    Subclasses hold their parameters `theta` as array fields and implement:

    - `residual(v, phi)`: the dimensionless equilibrium residual, same size as `v`;
    - `initial_guess(phi)`: the unknowns of the unloaded robot (the start of continuation);
    - `outputs(v, phi)`: any pytree of outputs (tip pose, node frames, ...);
    - optionally `homotopy(phi, lam)`: the load at continuation parameter `lam` in [0, 1]
      (default: every array leaf of `phi` times `lam`);
    - optionally `check_actuation(phi)`: validation of the actuation, returning `phi`;
    - optionally `residual_jacobian(v, phi)`: the `(n, n)` matrix `dw/dv` (dimensionless,
      same scaling as `residual`), e.g. hand-derived or assembled from a banded/block
      structure. Only define it where it is cheaper than forward mode and exact: when it
      exists, `solve`'s Newton iteration (the default solver, or any `optx.Newton` with
      Cauchy termination) and `Broyden` use it instead of `jax.jacfwd(residual)`, the
      implicit-function-theorem tangents of `solve` use it for `dw/dv`, and so does
      `residual_jacobians` (hence `actuation_jacobian`, IK, trajectories). Result
      codes, continuation, `max_steps` and tolerances are unchanged; other solvers
      (Levenberg-Marquardt, ...) run through optimistix. Check it against
      `jax.jacfwd(residual)` in a test.
    - optionally `residual_and_outputs(v, phi)`: `(residual(v, phi), outputs(v, phi))`
      from one evaluation (a rod integrates once for both). When it exists (and
      `residual_jacobian` does not), `solve` differentiates the solve and its outputs
      under one tangent rule, so that reverse mode makes one reverse pass through it
      instead of one through `residual` and one through `outputs`; every output leaf
      must then be floating point. It must agree with the two methods.
    - optionally `continuation_start(phi)`: an actuation near `phi` at which
      `initial_guess` is an equilibrium, or close to one (the rod: the same tendon
      tensions without the tip force and moment, where the guess is exact without
      gravity), for `solve(..., continuation_start="model")`: `phi` is then solved from
      that guess, continuing along the actuation from there where the direct solve
      fails. `solve_batch` re-solves the failures of its direct pass this way before
      it tries the load continuation from the unloaded state.
    - optionally `for_batches()`: the same model written in the form that is faster
      under `vmap` (same equations, results equal to rounding), which `solve_batch`,
      `sweep` and the command line's batched solves use. The Cosserat rod writes its
      vector field with explicit components there (`TendonRobot.vector_field`).
    """

    @abc.abstractmethod
    def residual(self, v: Float[Array, " n"], phi: PyTree) -> Float[Array, " n"]:
        raise NotImplementedError

    @abc.abstractmethod
    def initial_guess(self, phi: PyTree) -> Float[Array, " n"]:
        raise NotImplementedError

    @abc.abstractmethod
    def outputs(self, v: Float[Array, " n"], phi: PyTree) -> PyTree:
        raise NotImplementedError

    def homotopy(self, phi: PyTree, lam: Float[Array, ""]) -> PyTree:
        return jtu.tree_map(lambda x: lam * x, phi)

    def check_actuation(self, phi: PyTree) -> PyTree:
        return phi


class ForwardModeJacobian(AbstractEquilibriumModel):
    """`model` with its `residual_jacobian` and `residual_and_outputs` hooks hidden:
    `solve` then takes the default path (forward-mode `dw/dv` in Newton, optimistix's
    implicit adjoint for gradients, outputs differentiated on their own). For checking
    or timing a hook against the path that needs none. It forwards the residual, the
    guess, the outputs, `homotopy` and `check_actuation`; the optional hooks
    `continuation_start` and `for_batches` are not forwarded either.
    """

    model: AbstractEquilibriumModel

    def residual(self, v, phi):
        return self.model.residual(v, phi)

    def initial_guess(self, phi):
        return self.model.initial_guess(phi)

    def outputs(self, v, phi):
        return self.model.outputs(v, phi)

    def homotopy(self, phi, lam):
        return self.model.homotopy(phi, lam)

    def check_actuation(self, phi):
        return self.model.check_actuation(phi)


class Solution(eqx.Module):
    """An equilibrium.

    **Attributes:**

    - `value`: the unknowns `v` at equilibrium (model specific; for the rod, the
      dimensionless base wrench).
    - `outputs`: the model's outputs at `value`, or `None` if not requested.
    - `result`: a `RESULTS` code; `RESULTS[sol.result]` is its message.
    - `residual`: the infinity norm of the dimensionless residual at `value`.
    - `num_steps`: solver iterations spent, over all attempts.
    - `num_continuation_steps`: accepted continuation steps (0 if the direct solve
      converged).
    """

    value: Float[Array, "*batch n"]
    outputs: PyTree
    result: RESULTS
    residual: Float[Array, "*batch"]
    num_steps: Int[Array, "*batch"]
    num_continuation_steps: Int[Array, "*batch"]

    @property
    def converged(self) -> Bool[Array, "*batch"]:
        return self.result == RESULTS.successful


def default_tol(dtype) -> float:
    """Residual tolerance used when none is given: 1e-9 in float64, 1e-4 in float32."""
    return 1e-9 if jnp.dtype(dtype) == jnp.float64 else 1e-4


def default_solver(tol: float) -> optx.Newton:
    """`solve`'s solver when none is given: Newton's method, its tolerances a tenth of
    `tol`."""
    return optx.Newton(rtol=0.1 * tol, atol=0.1 * tol)


def _residual_fn(v, args):
    model, phi = args
    return model.residual(v, phi)


def _residual_norm(model, v, phi):
    return _inf_norm(model.residual(v, phi))


def has_residual_jacobian(model) -> bool:
    """Whether `model` supplies the optional `residual_jacobian(v, phi)` hook."""
    return callable(getattr(model, "residual_jacobian", None))


def has_residual_and_outputs(model) -> bool:
    """Whether `model` supplies the optional `residual_and_outputs(v, phi)` hook."""
    return callable(getattr(model, "residual_and_outputs", None))


def has_continuation_start(model) -> bool:
    """Whether `model` supplies the optional `continuation_start(phi)` hook."""
    return callable(getattr(model, "continuation_start", None))


def batch_form(model):
    """`model.for_batches()` where the model has that hook, else `model`."""
    hook = getattr(model, "for_batches", None)
    return hook() if callable(hook) else model


def joint_residual_outputs(model, v, phi):
    """`(residual, outputs)` at `(v, phi)`: by the model's `residual_and_outputs` hook
    where it has one (one evaluation), else by its two methods."""
    if has_residual_and_outputs(model):
        return model.residual_and_outputs(v, phi)
    return model.residual(v, phi), model.outputs(v, phi)


def _runs_own_newton(solver) -> bool:
    return isinstance(solver, optx.Newton) and solver.cauchy_termination


def _dw_dv(model, y, phi):
    if has_residual_jacobian(model):
        return model.residual_jacobian(y, phi)
    return jax.jacfwd(model.residual)(y, phi)


class Broyden(eqx.Module):
    """Newton's method with Jacobian reuse, as a `solver` for `jaxcontinuum.solve`.

    The first step of each attempt uses the exact `dw/dv` (the model's
    `residual_jacobian`, else forward mode; or forward differences, see
    `initial_jacobian`); later steps update it by Broyden's
    ("good") rank-one formula, `J += (dw - J dv) dv^T / (dv^T dv)`, which costs nothing
    next to a residual, where a new forward-mode Jacobian of an `n`-unknown model costs
    `n` JVPs (about 6 residuals for the Cosserat rod; 13 under `vmap`). It converges
    superlinearly instead of quadratically, so it takes more, much cheaper, iterations.

    **Arguments:**

    - `atol`: stop at the first iterate whose residual meets `atol` in `norm`.
    - `refresh`: re-evaluate the exact Jacobian after a step that reduced the residual
      norm by less than this factor (default 0.5), or `None` never to. Under `vmap` a
      data-dependent refresh is evaluated for every element of the batch at every step
      (both branches of a batched `lax.cond` run), so for batched solves `None` is the
      fast choice: an element that stalls fails its attempt and goes on to load
      continuation, each of whose attempts starts from an exact Jacobian again.
    - `norm`: the norm of the stopping test (default the infinity norm).
    - `linear_solver`: the `lineax` solver of each step (default LU).
    - `initial_jacobian`: `"exact"` (default: the model's `residual_jacobian`, else
      forward mode) or `"forward_difference"`: one residual per unknown at steps
      `sqrt(eps) max(1, |v_j|)` (the unknowns are dimensionless), for a model without
      the hook. Broyden's updates start from an approximation anyway, and a difference
      quotient's relative error (~1e-8 in float64) is far below what they correct, while
      under `vmap` it costs `n` residuals where forward mode costs more (the rod: 6
      residuals against 13.6), evaluated as one flat batch of `n` times the batch's
      size (see `_residuals_at`). Refreshes, where enabled, stay exact. The result codes
      and gradients do not depend on it.
    """

    atol: float
    refresh: float | None = 0.5
    norm: Callable = eqx.field(static=True, default=optx.max_norm)
    linear_solver: lx.AbstractLinearSolver = eqx.field(static=True, default=lx.LU())
    initial_jacobian: str = eqx.field(static=True, default="exact")

    def __check_init__(self):
        if self.initial_jacobian not in ("exact", "forward_difference"):
            raise ValueError(
                "Broyden.initial_jacobian must be 'exact' or 'forward_difference', got "
                f"{self.initial_jacobian!r}."
            )


def _forward_difference_jacobian(model, y, f, phi):
    """`dw/dv` at `y` (where the residual is `f`) by forward differences, one residual
    per unknown (vmapped over the columns)."""
    eps = jnp.finfo(y.dtype).eps
    h = jnp.sqrt(eps) * jnp.maximum(1.0, jnp.abs(y))
    # The step actually taken, after rounding of y + h.
    h = (y + h) - y
    cols = _residuals_at(model, phi, y[None, :] + jnp.diag(h))
    return ((cols - f[None, :]) / h[:, None]).T


def _residuals_at(model, phi, ys):
    """`model.residual(y, phi)` at each row `y` of `ys` `(k, n)`, as one batch of `k`.

    Under `vmap` over a batch of `B` problems (`solve_batch`'s vmapped solves), a `vmap`
    over the rows nested in it gives every operation of the residual two batch axes,
    `(B, k)`; XLA's CPU code for those is much slower than for one flat batch of `B k`
    (rao2021's component form, `B` = 64, `k` = 6: 20-23 against 13-15 ms, one flat
    batch of 384 residuals 12-13 ms). So the batching rule folds the rows into the
    outer batch: the inputs repeated `k` times, one `vmap` over all `B k`, the result
    unfolded; the same residuals, to the rounding of another vectorisation. (The direct
    pass of `solve_batch`, 1024 rao2021 cases in chunks of 256 on one core, calls
    alternating in one process: 0.572 against 0.734 s, medians of 7, the same
    failures and iterations, tips within 1e-13 m.) Only Broyden's first Jacobian uses
    it, which is never differentiated (gradients come from the implicit function
    theorem); `jax.custom_batching.custom_vmap` has no reverse mode."""
    dynamic, static = eqx.partition((model, phi), eqx.is_array)

    def evaluate(dynamic, ys, axes=None):
        def one(d, y):
            m, p = eqx.combine(d, static)
            return m.residual(y, p)
        return jax.vmap(one, in_axes=(axes, 0))(dynamic, ys)

    @jax.custom_batching.custom_vmap
    def rows(dynamic, ys):
        return evaluate(dynamic, ys)

    @rows.def_vmap
    def _(axis_size, in_batched, dynamic, ys):
        dynamic_batched, ys_batched = in_batched
        k, n = ys.shape[-2:]
        if not ys_batched:
            ys = jnp.broadcast_to(ys, (axis_size, k, n))
        folded = jtu.tree_map(
            lambda x, b: jnp.repeat(x, k, axis=0) if b else x, dynamic, dynamic_batched)
        axes = jtu.tree_map(lambda b: 0 if b else None, dynamic_batched)
        out = evaluate(folded, ys.reshape(axis_size * k, n), axes)
        return out.reshape(axis_size, k, *out.shape[1:]), True

    return rows(dynamic, ys)


def _newton(model, phi, y0, f0, solver, max_steps):
    """Newton's method as `solve` runs it for an `optx.Newton` solver (the default) or a
    `Broyden`: the step of `optx.Newton`, `y <- y - (dw/dv)^-1 w`, with `dw/dv` from the
    model's `residual_jacobian` where it has one, else by forward mode (for `Broyden`,
    only where it refreshes).

    It stops at the first iterate whose residual meets `atol` in `solver.norm`, and then
    takes one more step with the Jacobian it already has (a chord step, one residual).
    `optx.Newton`'s Cauchy test also asks for a small step, which costs a whole
    Jacobian at a point that has already converged (measured on rao2021: a residual
    0.7 ms, its 6-column forward-mode Jacobian 4.8 ms, so that confirmation was a
    third of a typical solve). Near the root the chord step contracts the error by
    the Jacobian's change over the last step, so the returned point is as accurate as
    Newton's next iterate would be. Stops early on a non-finite iterate, which
    `_attempt` then reports as a failure.

    Returns `(y, w(y), steps)`: `steps` iterations (linear solves) were taken."""
    broyden = isinstance(solver, Broyden)

    def small(f):
        return solver.norm(jnp.abs(f) / solver.atol) < 1

    def step_from(jac, y, f):
        diff = lx.linear_solve(lx.MatrixLinearOperator(jac), f, solver.linear_solver,
                               throw=False).value
        y_new = y - diff
        return y_new, model.residual(y_new, phi)

    def cond(carry):
        y, f, _, step = carry
        return ~small(f) & (step < max_steps) & jnp.all(jnp.isfinite(f))

    def body(carry):
        y, f, jac, step = carry
        if not broyden:
            jac = _dw_dv(model, y, phi)
        y_new, f_new = step_from(jac, y, f)
        if broyden:
            dv = y_new - y
            jac = jac + jnp.outer(f_new - f - jac @ dv, dv) / jnp.maximum(jnp.dot(dv, dv), 1e-300)
            if solver.refresh is not None:
                poor = jnp.max(jnp.abs(f_new)) > solver.refresh * jnp.max(jnp.abs(f))
                jac = lax.cond(poor & ~small(f_new), lambda: _dw_dv(model, y_new, phi), lambda: jac)
        return y_new, f_new, jac, step + 1

    # Broyden's exact first Jacobian is evaluated unconditionally: `solve` runs an
    # attempt only where the start is not yet a solution.
    if not broyden:
        jac0 = jnp.eye(y0.shape[0], dtype=y0.dtype)
    elif solver.initial_jacobian == "forward_difference" and not has_residual_jacobian(model):
        jac0 = _forward_difference_jacobian(model, y0, f0, phi)
    else:
        jac0 = _dw_dv(model, y0, phi)
    y, f, jac, steps = lax.while_loop(cond, body, (y0, f0, jac0, jnp.array(0)))
    y_chord, f_chord = step_from(jac, y, f)
    better = (steps > 0) & jnp.all(jnp.isfinite(f_chord)) & (
        jnp.max(jnp.abs(f_chord)) < jnp.max(jnp.abs(f))
    )
    y = jnp.where(better, y_chord, y)
    f = jnp.where(better, f_chord, f)
    return y, f, steps


def batch_solver(kind: str, model=None):
    """The root finder of `solve_batch`'s vmapped solves, by name:

    - `"broyden"`: Broyden's method without refreshes (`Broyden(refresh=None)`, see
      there why not under `vmap`), from a forward-difference first Jacobian (exact where
      the model has its own `residual_jacobian`);
    - `"newton"`: `solve`'s default Newton;
    - `"auto"` (the default of `solve_batch`): `"newton"` for a model with its own
      `residual_jacobian` (an exact Jacobian that is cheap), else `"broyden"`, whose
      iterations cost one residual where forward mode's Jacobian costs one JVP per
      unknown. Measured on rao2021, 256 typical cases (a third with a tip force) on 2
      cores: 21 solves/s by Newton, 109 by Broyden, every case converged.

    Returns `None` for Newton (`solve`'s default solver), else the solver."""
    if kind == "auto":
        kind = "newton" if model is not None and has_residual_jacobian(model) else "broyden"
    if kind == "newton":
        return None
    if kind == "broyden":
        # Broyden's last (chord) step uses its approximate Jacobian, so its point is only
        # about as accurate as its stopping test: in float64 that test is a thousandth of
        # the tolerance (superlinear convergence makes the extra digits cost about one
        # residual), in float32 a tenth (a thousandth would be near rounding).
        dtype = jnp.result_type(float)
        factor = 0.1 if jnp.finfo(dtype).bits < 64 else 1e-3
        # Its first Jacobian by forward differences: under `vmap` 6 residuals for the
        # rod where forward mode costs 13.6 (measured on 64 rao2021 tip-force cases: the
        # same iterations, 3413 -> 3059 us per element, compile 37.7 -> 20.6 s).
        return Broyden(atol=factor * default_tol(dtype), refresh=None,
                       initial_jacobian="forward_difference")
    raise ValueError(f"solver must be 'auto', 'broyden' or 'newton', got {kind!r}.")


def _own_loop(solver) -> bool:
    """Whether `solve` runs `solver` by its own loop (`_newton`), not by optimistix."""
    return _runs_own_newton(solver) or isinstance(solver, Broyden)


def _inf_norm(f):
    return jnp.where(jnp.all(jnp.isfinite(f)), jnp.max(jnp.abs(f)), jnp.inf)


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
    f0 = model.residual(guess, phi)
    norm0 = _inf_norm(f0)
    solved = norm0 <= tol
    init = (zero, jnp.ones((), dtype), guess, solved, jnp.array(0), jnp.array(0),
            jnp.array(0), jnp.array(True), norm0, f0)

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
            # and keep the batch's inner loop going: 4 rao2021 re-solves, three
            # converging at once and one needing continuation, took 70 ms against 44
            # ms for 4 copies of that one. With a zero `f` they take no step.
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
                lambda: model.residual(y, path(jnp.minimum(lam + step, 1.0))),
                lambda: f,
            )
        return lam, step, y, done, nsteps + k, tries, accepted, jnp.array(False), norm, f

    _, _, value, converged, steps, _, accepted, _, norm, _ = lax.while_loop(cond, body, init)
    # `norm` is the residual at `value` only where the solve converged (see `solve`).
    return value, (converged, steps, accepted, norm)


def _rewrite(value, _, inputs):
    model, phi, _, _, _ = inputs
    return model.residual(value, phi)


class _Static(eqx.Module):
    value: Any = eqx.field(static=True)


def _jvp_in_model_and_actuation(fn, inputs, t_inputs):
    """`jax.jvp` of `fn(model, phi)` along the tangents of the model's parameters and of
    the actuation in `t_inputs` (leaves without a tangent held fixed); the guess and the
    start carry no tangent (the root does not depend on them)."""
    model, phi, _, _ = inputs
    t_model, t_phi, _, _ = t_inputs
    none = jtu.tree_map(lambda t: t is None, (t_model, t_phi), is_leaf=lambda t: t is None)
    nondiff, diff = eqx.partition((model, phi), none, is_leaf=lambda t: t is None)
    return jax.jvp(lambda d: fn(*eqx.combine(d, nondiff)), (diff,), ((t_model, t_phi),))[1]


# For models with `residual_jacobian`: the implicit function theorem with the supplied
# `dw/dv`. `optx.ImplicitAdjoint` would materialise `dw/dv` by `jacfwd` of the rewrite
# (one JVP per unknown, or, through a supplied JVP, an n^3 product with the identity),
# so this one rule is written out: the same tangent, `-(dw/dv)^-1 (dw/dx) dx`, with
# `dw/dx dx` by one JVP of the residual in the model's parameters and the actuation
# (the guess has no tangent: the root does not depend on it).
@eqx.filter_custom_jvp
def _solve_supplied(inputs):
    model, phi, start, static = inputs
    return _primal((model, phi, start, static, None))


@_solve_supplied.def_jvp
def _solve_supplied_jvp(primals, tangents):
    (inputs,) = primals
    (t_inputs,) = tangents
    value, aux = _solve_supplied(inputs)
    model, phi, _, _ = inputs
    dw = _jvp_in_model_and_actuation(lambda m, p: m.residual(value, p), inputs, t_inputs)
    jac = lx.MatrixLinearOperator(model.residual_jacobian(value, phi))
    t_value = -lx.linear_solve(jac, dw, lx.LU()).value
    return (value, aux), (t_value, jtu.tree_map(lambda _: None, aux))


# For models with `residual_and_outputs` (one evaluation giving `w` and `p`, e.g. one
# integration of a rod) and no `residual_jacobian`: the solve and its outputs under one
# tangent rule. With `(dw, dp) = d(w, p)/dx dx` by one JVP of the joint function in the
# parameters and the actuation, and `J = dw/dv`, `P = dp/dv` by forward mode at the root,
#
#     dv = -J^-1 dw,      dp_total = dp + P dv.
#
# Reverse mode transposes that rule: one reverse pass through the joint function, with
# the cotangent `(-J^-T (v_bar + P^T p_bar), p_bar)`, plus small matrix products. The
# plain path (`ImplicitAdjoint`, then `model.outputs` differentiated on its own) makes
# two reverse passes, one through the residual and one through the outputs; for a rod,
# each is a reverse integration that costs several forward ones.
@eqx.filter_custom_jvp
def _solve_joint(inputs):
    model, phi, start, static = inputs
    value, aux = _primal((model, phi, start, static, None))
    _, out = model.residual_and_outputs(value, phi)
    return value, aux, out


@_solve_joint.def_jvp
def _solve_joint_jvp(primals, tangents):
    (inputs,) = primals
    (t_inputs,) = tangents
    model, phi, start, static = inputs
    value, aux = _primal((model, phi, start, static, None))

    def joint_v(v):
        return model.residual_and_outputs(v, phi)

    # `J` and `P` by one batched JVP per unknown; the primal outputs come with them.
    eye = jnp.eye(value.shape[0], dtype=value.dtype)
    (_, out), (jac_t, p_t) = jax.vmap(lambda t: jax.jvp(joint_v, (value,), (t,)), out_axes=(None, 0))(eye)
    dw, dp = _jvp_in_model_and_actuation(lambda m, p: m.residual_and_outputs(value, p), inputs, t_inputs)
    # `jac_t[i]` is column i of `J` (the JVP along unknown i).
    t_value = -lx.linear_solve(lx.MatrixLinearOperator(jac_t.T), dw, lx.LU()).value
    t_out = jtu.tree_map(lambda d, pc: d + jnp.tensordot(t_value, pc, axes=(0, 0)), dp, p_t)
    return (value, aux, out), (t_value, jtu.tree_map(lambda _: None, aux), t_out)


@eqx.filter_jit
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
      solves exactly without gravity (the figures are in the README, "Re-solves from
      the tendon-only shape").
    - `outputs`: whether to evaluate `model.outputs` at the solution.
    - `throw`: raise if the solve failed. Leave `False` under `vmap`, where one failure
      would fail the whole batch; each element then carries its own `result`.
    - `failure_residual`: evaluate the residual of a *failed* solve at its returned
      value for `Solution.residual` (a converged solve reports the residual its last
      iteration computed, at no extra cost). Under `vmap` that evaluation is paid by
      every element (a batched `lax.cond` runs both branches); with `False` a failed
      solve reports `inf` instead, which `solve_batch` uses for its direct pass (whose
      failures it solves again).

    **Returns:**

    A `Solution`. Gradients of `value` and `outputs` with respect to `phi` and to the
    model's parameters come from the implicit function theorem,
    `dv/dx = -(dw/dv)^-1 dw/dx`, evaluated at the solution. A model that defines
    `residual_jacobian(v, phi)` has it used for `dw/dv`, in Newton and in these
    gradients (see `AbstractEquilibriumModel`).
    """
    phi = model.check_actuation(phi)
    if isinstance(continuation_start, str):
        if continuation_start != "model":
            raise ValueError(
                "solve: continuation_start must be an actuation, 'model' or None, got "
                f"{continuation_start!r}."
            )
        if not has_continuation_start(model):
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
    static = _Static((solver, max_steps, max_continuation_steps, tol))
    out = None
    if outputs and has_residual_and_outputs(model) and not has_residual_jacobian(model):
        value, (converged, steps, used, norm), out = _solve_joint((model, phi, (guess, phi_a), static))
    elif has_residual_jacobian(model):
        value, (converged, steps, used, norm) = _solve_supplied((model, phi, (guess, phi_a), static))
    else:
        value, (converged, steps, used, norm) = optx.ImplicitAdjoint(
            linear_solver=lx.LU()
        ).apply(_primal, _rewrite, (model, phi, (guess, phi_a), static), frozenset())
    norm = lax.stop_gradient(norm)
    if failure_residual:
        norm = lax.cond(
            converged, lambda: norm,
            lambda: _residual_norm(model, lax.stop_gradient(value), phi).astype(norm.dtype),
        )
    else:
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
    the model's `residual_jacobian` where it has one, else by forward mode."""
    flat, unravel = jax.flatten_util.ravel_pytree(phi)
    if has_residual_jacobian(model):
        dw_dv = model.residual_jacobian(v, phi)
    else:
        dw_dv = jax.jacfwd(model.residual, argnums=0)(v, phi)
    dw_dphi = jax.jacfwd(lambda f: model.residual(v, unravel(f)))(flat)
    return dw_dv, dw_dphi
