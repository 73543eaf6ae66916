"""The one Levenberg-Marquardt (`jaxcontinuum._solver.levenberg_marquardt`) on
least-squares problems with closed-form solutions."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcontinuum._solver.levenberg_marquardt import (
    cholesky_solve_unrolled,
    levenberg_marquardt,
    lm_accept,
    lm_damping,
    lm_step,
    marquardt_relative,
    marquardt_shifted,
)

A = jnp.array([[2.0, 1.0], [1.0, 3.0], [0.5, -1.0]])
B = jnp.array([1.0, -2.0, 0.5])
X_LS = np.linalg.lstsq(np.asarray(A), np.asarray(B), rcond=None)[0]


def _linear(x, aux):
    return A @ x - B, A, aux, jnp.array(True)


def _rosenbrock(x, aux):
    r = jnp.array([10.0 * (x[1] - x[0] ** 2), 1.0 - x[0]])
    J = jnp.array([[-20.0 * x[0], 10.0], [-1.0, 0.0]])
    return r, J, aux, jnp.array(True)


@pytest.mark.parametrize("scaling", [None, marquardt_relative, marquardt_shifted])
def test_linear_problem_in_one_step_at_vanishing_damping(scaling):
    x0 = jnp.array([5.0, -7.0])
    trial = lm_step(A, A @ x0 - B, 1e-14, x0, scaling=scaling)
    np.testing.assert_allclose(trial, X_LS, rtol=1e-10, atol=1e-12)


def test_wide_form_is_the_same_step():
    J = jnp.array([[1.0, 2.0, 0.5], [0.0, -1.0, 3.0]])
    r = jnp.array([0.3, -0.7])
    x = jnp.zeros(3)
    for scaling in (None, marquardt_relative):
        a = lm_step(J, r, 0.1, x, scaling=scaling)
        b = lm_step(J, r, 0.1, x, scaling=scaling, wide="auto", linear_solve=cholesky_solve_unrolled)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match="wide"):
        lm_step(J, r, 0.1, x, wide="dual")


def test_damping_rule_and_acceptance():
    assert float(lm_damping(True, 3e-3)) == pytest.approx(1e-3)
    assert float(lm_damping(False, 1e-3)) == pytest.approx(4e-3)
    assert float(lm_damping(True, 1e-9)) == pytest.approx(1e-9)  # floored
    assert float(lm_damping(False, 1.0, up=2.0, lam_max=1.5)) == 1.5  # capped
    assert bool(lm_accept(1.0, 2.0)) and not bool(lm_accept(2.0, 2.0))
    assert not bool(lm_accept(jnp.nan, 2.0)) and not bool(lm_accept(jnp.inf, jnp.inf))


@pytest.mark.parametrize("in_loop", [False, True])
def test_rosenbrock_converges_to_its_minimum(in_loop):
    out = jax.jit(
        lambda x: levenberg_marquardt(
            _rosenbrock,
            x,
            None,
            num_residuals=2,
            tol=1e-12,
            max_iterations=200,
            scaling=marquardt_shifted,
            evaluate_start_in_loop=in_loop,
        )
    )(jnp.array([-1.2, 1.0]))
    np.testing.assert_allclose(out.x, [1.0, 1.0], atol=1e-10)
    assert bool(out.converged) and not bool(out.stalled)
    assert 1 < int(out.iterations) < 200


def test_bounds_are_respected_and_the_box_minimum_found():
    # Rosenbrock in the box x <= 0.5: the constrained minimum is on x0 = 0.5, x1 = 0.25.
    lo, hi = jnp.array([-2.0, -2.0]), jnp.array([0.5, 2.0])

    def evaluate(x, aux):
        return _rosenbrock(jnp.where(jnp.all((x >= lo) & (x <= hi)), x, jnp.nan), aux)

    out = levenberg_marquardt(
        evaluate,
        jnp.array([-1.2, 1.0]),
        None,
        num_residuals=2,
        tol=1e-12,
        max_iterations=200,
        bounds=(lo, hi),
        scaling=marquardt_shifted,
        stall_step=1e-12,
    )
    # The iterate stays in the box (an evaluation outside it would be NaN), and it
    # iterate ends on the active bound near the constrained minimum. (Projection of the
    # coupled step converges slowly along a bound: close, not exact.)
    assert bool(jnp.all((out.x >= lo) & (out.x <= hi)))
    assert float(out.x[0]) == 0.5
    assert abs(float(out.x[1]) - 0.25) < 1e-3
    assert float(out.cost) == pytest.approx(0.25, rel=1e-4)
    # The minimum has a nonzero residual: reported as not converged.
    assert not bool(out.converged)


def test_budget_spent_is_reported_not_converged():
    out = levenberg_marquardt(
        _rosenbrock,
        jnp.array([-1.2, 1.0]),
        None,
        num_residuals=2,
        tol=1e-12,
        max_iterations=3,
        scaling=marquardt_shifted,
    )
    assert int(out.iterations) == 3
    assert not bool(out.converged) and not bool(out.stalled)
    assert float(out.cost) > 1e-6


def test_unusable_start_stalls_honestly():
    def bad(x, aux):
        r, J, aux, _ = _linear(x, aux)
        return r, J, aux, jnp.array(False)

    out = levenberg_marquardt(
        bad, jnp.zeros(2), None, num_residuals=3, tol=1e-9, max_iterations=50, evaluate_start_in_loop=True
    )
    assert int(out.iterations) == 1
    assert not bool(out.converged) and bool(out.stalled)
    assert not np.isfinite(float(out.cost))


def test_vmap_agrees_with_a_loop():
    starts = jnp.array([[-1.2, 1.0], [2.0, 2.0], [0.0, -1.0]])

    def run(x):
        return levenberg_marquardt(
            _rosenbrock, x, None, num_residuals=2, tol=1e-12, max_iterations=100, scaling=marquardt_shifted
        ).x

    batched = jax.vmap(run)(starts)
    for i in range(starts.shape[0]):
        np.testing.assert_allclose(batched[i], run(starts[i]), rtol=1e-12, atol=1e-14)
