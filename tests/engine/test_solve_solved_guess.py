"""`jc.solve` from a guess that already satisfies the tolerance: no iteration runs, the
guess is returned as it is, and gradients still come from the implicit function theorem.
A toy model (a nonlinear spring per coordinate) keeps the compilations to a second."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import Springs, springs_root

import jaxcontinuum as jc

MODEL = Springs(jnp.asarray(2.0))


class JointSprings(Springs):
    """`Springs` with the `residual_and_outputs` hook (as a rod has it): the direct pass
    of a batch then takes the outputs of the elements solved at their guesses from its
    first evaluation."""

    def residual_and_outputs(self, v, phi):
        return self.residual(v, phi), self.outputs(v, phi)


@jax.jit
def _solve(f, guess):
    return jc.solve(MODEL, f, guess=guess)


def test_solved_guess_takes_no_step_and_is_returned_unchanged():
    f = jnp.array([3.0, 12.0])
    cold = _solve(f, jnp.zeros(2))
    assert cold.converged and cold.num_steps > 0
    warm = _solve(f, cold.value)
    assert warm.converged and int(warm.num_steps) == 0 and int(warm.num_continuation_steps) == 0
    np.testing.assert_array_equal(warm.value, cold.value)
    # The unloaded state is exact at f = 0 from the default guess.
    zero = jc.solve(MODEL, jnp.zeros(2))
    assert zero.converged and int(zero.num_steps) == 0


def test_batch_mixes_solved_and_unsolved_guesses():
    f = jnp.array([[3.0, 12.0], [5.0, -4.0], [0.0, 0.0]])
    exact = jnp.asarray(springs_root(np.asarray(f)))
    guesses = exact.at[1].set(0.0)  # the middle case starts cold
    sols = jax.vmap(_solve)(f, guesses)
    assert np.all(sols.converged)
    np.testing.assert_array_equal(np.asarray(sols.num_steps) == 0, [True, False, True])
    np.testing.assert_allclose(sols.value, exact, rtol=0, atol=1e-10)


def test_gradient_at_a_solved_guess_is_the_implicit_function_theorem():
    # v(f) solves k v + v^3 = f: dv/df = 1 / (k + 3 v^2), whatever the guess.
    f = jnp.array([3.0, 12.0])
    v = jnp.asarray(springs_root(np.asarray(f)))
    grad = jax.grad(lambda x: jnp.sum(_solve(x, v).value))(f)
    np.testing.assert_allclose(grad, 1.0 / (2.0 + 3.0 * v**2), rtol=1e-12)


@pytest.mark.parametrize("model", [MODEL, JointSprings(jnp.asarray(2.0))], ids=["plain", "joint"])
def test_direct_pass_of_a_batch_iterates_only_where_the_guess_fails(model):
    """`solve_batch`'s direct pass evaluates every residual at its guess and solves only
    the elements it does not already satisfy, a block at a time (here 10 unsolved of 16:
    two blocks of 8). Every element must come out as its own `jc.solve` with the same
    solver and budgets: the same code, iterations, value and outputs; the solved ones
    unchanged. With the `residual_and_outputs` hook the outputs of the solved ones come
    from the first evaluation and the others' from their solutions (or, failed, the
    unloaded state `solve` returns), which the outputs at the values check."""
    from jaxcontinuum._batch import _direct_block_size, _solve_chunk_jit, DIRECT_STEPS
    from jaxcontinuum._solve import batch_solver

    rng = np.random.default_rng(0)
    f = rng.uniform(-20.0, 20.0, (16, 2))
    exact = springs_root(f)
    use = np.ones(16, bool)
    use[[0, 1, 3, 5, 6, 8, 9, 11, 12, 14]] = False  # these start cold (from 0)
    assert (~use).sum() > _direct_block_size(16)  # more than one block
    direct = _solve_chunk_jit(model, jnp.asarray(f), (jnp.asarray(exact), jnp.asarray(use)), DIRECT_STEPS, 0, "auto")
    solver = batch_solver("auto", model)
    one = jax.jit(
        jax.vmap(
            lambda p, g: jc.solve(
                model,
                p,
                guess=g,
                solver=solver,
                max_steps=DIRECT_STEPS,
                max_continuation_steps=0,
                failure_residual=False,
            )
        )
    )
    ref = one(jnp.asarray(f), jnp.where(use[:, None], exact, 0.0))
    np.testing.assert_array_equal(direct.converged, ref.converged)
    # Not vacuous: of the cold starts, the short direct budget solves some and fails
    # others (Broyden's method without refresh from v = 0 on a cubic).
    assert 0 < int(np.sum(direct.converged[~use])) < int(np.sum(~use))
    np.testing.assert_array_equal(direct.num_steps, ref.num_steps)
    np.testing.assert_array_equal(np.asarray(direct.num_steps) == 0, use)
    np.testing.assert_array_equal(direct.value[use], exact[use])
    np.testing.assert_allclose(direct.value, ref.value, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(direct.residual, ref.residual)  # inf where failed
    np.testing.assert_array_equal(direct.outputs["v"], direct.value)
    v = np.asarray(direct.value)
    np.testing.assert_allclose(direct.outputs["energy"], np.sum(v**2 + 0.25 * v**4, axis=1), rtol=1e-14)
    np.testing.assert_allclose(direct.outputs["energy"], ref.outputs["energy"], rtol=0, atol=1e-10)
    # The whole of solve_batch: the failures are solved again, with continuation.
    full = jc.solve_batch(model, jnp.asarray(f))
    assert np.all(full.converged)
    assert np.all(np.abs(full.value - exact) <= 1e-9 * (1.0 + np.abs(f)) / 2.0)
