"""`jc.solve` from a guess that already satisfies the tolerance: no iteration runs, the
guess is returned as it is, and gradients still come from the implicit function theorem.
A toy model (a nonlinear spring per coordinate) keeps the compilations to a second."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxcontinuum as jc

from helpers import Springs, springs_root


MODEL = Springs(jnp.asarray(2.0))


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
