"""The shared Newton loop of `solve` (stopping test, chord polish) and `Broyden`.

Toy models only (they compile in a second); the rod's figures are in
`benchmarks/bench_rod.py`. The chain of `test_equilibrium_hook.py` is reused: its
Jacobian is known in closed form, so the Newton iterates can be replayed in NumPy.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
from helpers import Springs
from test_equilibrium_hook import _jacobian, _residual, HARDENING, HOOKED, LARGE, N, PLAIN, SMALL, STIFFNESS

import jaxcontinuum as jc
from jaxcontinuum._solve import batch_solver

TOL = 1e-9
NEWTON = optx.Newton(rtol=0.1 * TOL, atol=0.1 * TOL)
BROYDEN = jc.Broyden(atol=0.1 * TOL, refresh=None)
BROYDEN_REFRESH = jc.Broyden(atol=0.1 * TOL)
BROYDEN_FD = jc.Broyden(atol=0.1 * TOL, refresh=None, initial_jacobian="forward_difference")


@eqx.filter_jit
def _solve(model, phi, solver):
    return jc.solve(model, phi, solver=solver)


def _numpy_newton_steps(phi, atol):
    """Newton's iterations on the chain from 0 until the residual's infinity norm is
    below `atol`: the number `solve` must report."""
    k, b = np.asarray(STIFFNESS), float(HARDENING)
    v = np.zeros_like(np.asarray(phi))
    for step in range(50):
        f = np.asarray(_residual(k, b, jnp.asarray(v), phi))
        if np.max(np.abs(f)) < atol:
            return step, v
        v = v - np.linalg.solve(np.asarray(_jacobian(k, b, jnp.asarray(v))), f)
    raise AssertionError("the NumPy Newton did not converge")


@pytest.mark.parametrize("model", [PLAIN, HOOKED], ids=["forward-mode", "hook"])
def test_newton_stops_at_the_first_converged_iterate(model):
    """`num_steps` is the number of Jacobian solves needed to bring the residual below
    `atol` (no confirming iteration), and the chord polish leaves a residual far below
    `atol`: the point is as accurate as one more Newton step would make it."""
    steps, v_np = _numpy_newton_steps(SMALL, NEWTON.atol)
    sol = _solve(model, SMALL, NEWTON)
    assert bool(sol.converged)
    assert int(sol.num_steps) == steps
    assert steps >= 2  # the check is not vacuous: Newton really iterates here
    assert float(sol.residual) < 1e-3 * NEWTON.atol
    np.testing.assert_allclose(sol.value, v_np, rtol=0, atol=1e-10)


@pytest.mark.parametrize(
    "solver", [BROYDEN, BROYDEN_REFRESH, BROYDEN_FD], ids=["no-refresh", "refresh", "forward-difference"]
)
@pytest.mark.parametrize("phi", [SMALL, LARGE], ids=["direct", "continuation"])
def test_broyden_finds_newtons_root(solver, phi):
    ref = _solve(PLAIN, phi, NEWTON)
    sol = _solve(PLAIN, phi, solver)
    assert bool(ref.converged) and bool(sol.converged)
    assert float(sol.residual) <= TOL
    # The chain's root is unique; both solutions are within the tolerance of it.
    np.testing.assert_allclose(sol.value, ref.value, rtol=0, atol=1e-8)


def test_broyden_takes_more_but_cheaper_iterations():
    """From the same start Broyden needs at least as many iterations as Newton (it
    converges superlinearly, not quadratically) and still stays direct on SMALL."""
    newton = _solve(PLAIN, SMALL, NEWTON)
    broyden = _solve(PLAIN, SMALL, BROYDEN)
    assert int(broyden.num_continuation_steps) == 0
    assert int(broyden.num_steps) >= int(newton.num_steps)


def test_broyden_corrects_a_wrong_jacobian():
    """Broyden updates only the first Jacobian; with a hook off by 30 %, Newton's
    iteration (which uses it at every step) still converges linearly, and Broyden's
    rank-one updates learn the missing part. Both reach the same root."""
    wrong = eqx.tree_at(lambda m: m.jac_factor, HOOKED, jnp.asarray(1.3))
    ref = _solve(PLAIN, SMALL, NEWTON)
    for solver in (NEWTON, BROYDEN):
        sol = _solve(wrong, SMALL, solver)
        assert bool(sol.converged)
        np.testing.assert_allclose(sol.value, ref.value, rtol=0, atol=1e-8)
    assert int(_solve(wrong, SMALL, BROYDEN).num_steps) < int(_solve(wrong, SMALL, NEWTON).num_steps)


def test_broyden_under_vmap_each_element_its_own_code():
    phis = jnp.stack([SMALL, LARGE, 0.5 * SMALL])
    batched = eqx.filter_jit(eqx.filter_vmap(lambda p: jc.solve(PLAIN, p, solver=BROYDEN, max_continuation_steps=0)))(
        phis
    )
    # Without continuation, LARGE fails its direct attempt (see test_equilibrium_hook).
    np.testing.assert_array_equal(batched.converged, [True, False, True])
    for i in (0, 2):
        one = _solve(PLAIN, phis[i], BROYDEN)
        np.testing.assert_allclose(batched.value[i], one.value, rtol=0, atol=1e-12)
        assert int(batched.num_steps[i]) == int(one.num_steps)


def test_broyden_gradients_are_newtons():
    """Gradients come from the implicit function theorem at the root, whatever the
    solver: Broyden's and Newton's agree."""

    def loss(k, p, solver):
        m = eqx.tree_at(lambda m: m.stiffness, PLAIN, k)
        return jnp.sum(jnp.sin(jnp.arange(1.0, 6.0) * jc.solve(m, p, solver=solver).value))

    grad = eqx.filter_jit(jax.grad(loss, argnums=(0, 1)))
    g_newton = grad(STIFFNESS, SMALL, NEWTON)
    g_broyden = grad(STIFFNESS, SMALL, BROYDEN)
    for a, b in zip(g_newton, g_broyden):
        np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-10)


def test_forward_difference_first_jacobian():
    """A difference quotient's first Jacobian (relative error ~sqrt(eps)) leaves
    Broyden's iterations those of the exact one on the chain; a model with its own
    `residual_jacobian` keeps using it. A bad name is refused."""
    from jaxcontinuum._solver.broyden import _forward_difference_jacobian

    v = jnp.linspace(-0.4, 0.7, 5)
    fd = _forward_difference_jacobian(PLAIN, v, PLAIN.residual(v, SMALL), SMALL)
    exact = jax.jacfwd(PLAIN.residual)(v, SMALL)
    # Truncation error ~ h |w''| with h = sqrt(eps) and the chain's second derivatives O(10).
    np.testing.assert_allclose(fd, exact, rtol=0, atol=1e-6)
    exact_sol, fd_sol = _solve(PLAIN, SMALL, BROYDEN), _solve(PLAIN, SMALL, BROYDEN_FD)
    assert int(fd_sol.num_steps) == int(exact_sol.num_steps)
    wrong = eqx.tree_at(lambda m: m.jac_factor, HOOKED, jnp.asarray(1.3))
    assert int(_solve(wrong, SMALL, BROYDEN_FD).num_steps) == int(_solve(wrong, SMALL, BROYDEN).num_steps)
    with pytest.raises(ValueError, match="initial_jacobian"):
        jc.Broyden(atol=1e-10, initial_jacobian="central")


def test_forward_difference_jacobian_under_vmap_folds_its_columns():
    """Under `vmap` the difference quotient's columns are evaluated as one flat batch
    (`_residuals_at`'s batching rule: `B` problems of `n` unknowns become one `vmap`
    over `B n` rows, not a `vmap` over the columns nested in the batch, which XLA's CPU
    code runs much slower), with the same Jacobians: batched actuations, batched
    parameters (a `vmap` over models) and two nested batches, each element within the
    truncation bound of the exact Jacobian."""
    from jaxcontinuum._solver.broyden import _forward_difference_jacobian

    def fd(model, v, phi):
        return _forward_difference_jacobian(model, v, model.residual(v, phi), phi)

    def exact(model, v, phi):
        return jax.jacfwd(model.residual)(v, phi)

    vs = jnp.linspace(-0.4, 0.7, 3 * N).reshape(3, N)
    phis = SMALL[None, :] * jnp.array([[0.5], [1.0], [2.0]])
    batched = jax.vmap(fd, in_axes=(None, 0, 0))(PLAIN, vs, phis)
    jaxpr = str(jax.make_jaxpr(jax.vmap(fd, in_axes=(None, 0, 0)))(PLAIN, vs, phis))
    assert f"f64[{3 * N},{N}]" in jaxpr  # the 3 x 5 columns as one batch of 15 rows
    for i in range(3):
        # Truncation error ~ h |w''| with h = sqrt(eps) (as above).
        np.testing.assert_allclose(batched[i], exact(PLAIN, vs[i], phis[i]), rtol=0, atol=1e-6)
    models = jax.vmap(lambda s: eqx.tree_at(lambda m: m.stiffness, PLAIN, s))(
        STIFFNESS[None, :] * jnp.array([[1.0], [1.5], [0.5]])
    )
    by_model = jax.vmap(fd)(models, vs, phis)
    for i in range(3):
        model = jax.tree_util.tree_map(lambda x: x[i] if eqx.is_array(x) else x, models)
        np.testing.assert_allclose(by_model[i], exact(model, vs[i], phis[i]), rtol=0, atol=1e-6)
    nested = jax.vmap(jax.vmap(fd, in_axes=(None, 0, 0)), in_axes=(None, 0, None))(PLAIN, jnp.stack([vs, -vs]), phis)
    for j, sign in enumerate((1.0, -1.0)):
        for i in range(3):
            np.testing.assert_allclose(nested[j, i], exact(PLAIN, sign * vs[i], phis[i]), rtol=0, atol=1e-6)


def test_batch_solver_names():
    assert batch_solver("broyden", PLAIN).initial_jacobian == "forward_difference"
    assert batch_solver("newton", PLAIN) is None
    assert isinstance(batch_solver("broyden", HOOKED), jc.Broyden)
    assert batch_solver("broyden", HOOKED).refresh is None
    # "auto": Newton where the model's exact Jacobian is cheap, else Broyden.
    assert batch_solver("auto", HOOKED) is None
    assert isinstance(batch_solver("auto", PLAIN), jc.Broyden)
    with pytest.raises(ValueError, match="'auto', 'broyden' or 'newton'"):
        batch_solver("lm", PLAIN)


def test_solve_batch_solvers_agree():
    model = Springs(jnp.asarray(2.0))
    phi = jnp.linspace(-3.0, 3.0, 12)[:, None] * jnp.array([1.0, 0.5, -2.0])
    sols = {name: jc.solve_batch(model, phi, solver=name) for name in ("auto", "broyden", "newton")}
    for name, sol in sols.items():
        assert sol.converged.all(), name
        np.testing.assert_allclose(sol.value, sols["newton"].value, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="solver must be"):
        jc.solve_batch(model, phi, solver="bfgs")


def test_reported_residual_is_the_residual_at_the_value():
    """A converged solve reports the residual norm its last iteration computed (no
    extra evaluation), which is exactly the norm at the returned value; a failed one
    evaluates it at its value, or reports inf with `failure_residual=False`."""
    from jaxcontinuum._solution import _residual_norm

    for solver in (NEWTON, BROYDEN):
        ok = _solve(PLAIN, SMALL, solver)
        assert bool(ok.converged)
        assert float(ok.residual) == float(_residual_norm(PLAIN, ok.value, SMALL))

    fail = eqx.filter_jit(lambda p, fr: jc.solve(PLAIN, p, max_continuation_steps=0, failure_residual=fr))
    honest, cheap = fail(LARGE, True), fail(LARGE, False)
    assert not bool(honest.converged) and not bool(cheap.converged)
    expected = float(_residual_norm(PLAIN, honest.value, LARGE))
    assert np.isfinite(expected) and expected > TOL
    assert float(honest.residual) == expected
    assert float(cheap.residual) == np.inf
    np.testing.assert_array_equal(honest.value, cheap.value)


class _CountedChain(type(HOOKED)):
    """The hooked chain, counting its residual evaluations at run time (its Jacobian
    comes from the hook, so forward mode never calls the residual)."""

    def residual(self, v, phi):
        jax.debug.callback(_count)
        return super().residual(v, phi)


_CALLS = []


def _count():
    _CALLS.append(1)


def test_a_direct_newton_solve_evaluates_the_residual_once_per_point():
    """A direct Newton solve of k steps evaluates the residual at the guess, at each of
    the k iterates and at the chord-polished point: k + 2 times (the first attempt
    reuses the residual of the guess instead of evaluating it again), and a converged
    solve reports the residual of its loop (no extra evaluation)."""
    model = _CountedChain(HOOKED.stiffness, HOOKED.hardening)
    sol = _solve(model, SMALL, NEWTON)
    jax.block_until_ready(sol.value)  # compiled and run once: count the next run only
    _CALLS.clear()
    sol = _solve(model, SMALL, NEWTON)
    jax.block_until_ready(sol.value)
    jax.effects_barrier()
    assert bool(sol.converged) and int(sol.num_continuation_steps) == 0
    assert int(sol.num_steps) >= 2
    assert len(_CALLS) == int(sol.num_steps) + 2
    # At a guess that is already the solution: one residual, no iteration.
    _CALLS.clear()
    again = jc.solve(model, SMALL, guess=sol.value, solver=NEWTON)
    jax.block_until_ready(again.value)
    jax.effects_barrier()
    assert int(again.num_steps) == 0 and len(_CALLS) == 1


class _RecordedChain(type(HOOKED)):
    """The hooked chain, recording `(phi, v)` at every residual evaluation (under
    `vmap`, `jax.debug.callback` is called once per element)."""

    def residual(self, v, phi):
        jax.debug.callback(lambda v, p: _POINTS.append((np.asarray(p), np.asarray(v))), v, phi)
        return super().residual(v, phi)


_POINTS = []


@pytest.mark.parametrize("solver", [NEWTON, BROYDEN], ids=["newton", "broyden"])
def test_under_vmap_an_element_whose_solve_has_ended_takes_no_more_steps(solver):
    """Under `vmap` the continuation loop's body also runs for an element whose solve
    has ended (its results are dropped). It must not iterate there: its residual is
    evaluated only at the points the element's solve alone visits, so that its
    attempts cannot keep the batch's inner loop going (rao2021: 4 re-solves, three
    direct and one needing continuation, 70 against 44 ms for 4 copies of that one).
    Before that fix the direct element, solved in its first attempt, stepped away from
    its root in every later attempt of the other (0.41 away here)."""
    model = _RecordedChain(HOOKED.stiffness, HOOKED.hardening)

    def visited(phis):
        _POINTS.clear()
        sol = jax.vmap(lambda p: jc.solve(model, p, solver=solver))(phis)
        jax.block_until_ready(sol.value)
        jax.effects_barrier()
        return sol, [v for p, v in _POINTS if np.array_equal(p, np.asarray(SMALL))]

    alone, alone_points = visited(SMALL[None])
    both, both_points = visited(jnp.stack([SMALL, LARGE]))
    assert int(alone.num_continuation_steps[0]) == 0
    assert bool(jnp.all(both.converged)) and int(both.num_continuation_steps[1]) >= 2
    # Many more evaluations in the batch (the other element's continuation) ...
    assert len(both_points) > 5 * len(alone_points)
    # ... but all at points of the element's own solve.
    far = max(min(np.max(np.abs(v - a)) for a in alone_points) for v in both_points)
    assert far < 1e-12
    np.testing.assert_allclose(both.value[0], alone.value[0], rtol=0, atol=1e-12)
