"""The optional `residual_jacobian` hook of the shared solve.

A chain of `n` masses joined by linear springs, each on a hardening spring
`b sinh(v_i)` to ground, loaded by forces `phi_i`:

    w_i = k_i (v_i - v_{i-1}) - k_{i+1} (v_{i+1} - v_i) + b sinh(v_i) - phi_i

(`v_0 = 0`, `k_{n+1} = 0`), whose Jacobian is tridiagonal:
`dw_i/dv_i = k_i + k_{i+1} + b cosh(v_i)`, `dw_i/dv_{i-1} = -k_i`, `dw_i/dv_{i+1} = -k_{i+1}`.
The same residual with and without the hand-written Jacobian must give the same
solutions, iteration counts, result codes and gradients. A large load makes Newton from
the unloaded state overshoot into the exponential branch of `sinh` (about one unit of
`v` per step back), so the direct solve exhausts `max_steps` and load continuation must
take over: both paths of `solve` are exercised.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
from helpers import central_difference
from jaxtyping import Array, Float

import jaxcontinuum as jc
from jaxcontinuum import residual_jacobians, supplies

N = 5
STIFFNESS = jnp.array([3.0, 2.0, 1.5, 1.0, 0.5])
HARDENING = 0.7


def _residual(k, b, v, phi):
    d = jnp.diff(v, prepend=0.0)
    f = k * d
    return f - jnp.append(f[1:], 0.0) + b * jnp.sinh(v) - phi


def _jacobian(k, b, v):
    k_next = jnp.append(k[1:], 0.0)
    main = k + k_next + b * jnp.cosh(v)
    return jnp.diag(main) - jnp.diag(k[1:], -1) - jnp.diag(k[1:], 1)


class Chain(jc.AbstractEquilibriumModel):
    """The chain without a Jacobian: the default path (forward mode in optimistix)."""

    stiffness: Float[Array, " n"] = eqx.field(converter=jnp.asarray)
    hardening: Float[Array, ""] = eqx.field(converter=jnp.asarray)

    def residual(self, v, phi):
        return _residual(self.stiffness, self.hardening, v, phi)

    def initial_guess(self, phi):
        return jnp.zeros_like(phi)

    def outputs(self, v, phi):
        return v


class HookedChain(jc.AbstractEquilibriumModel):
    """The same chain with its tridiagonal Jacobian supplied (scaled by `jac_factor`, 1
    for the true Jacobian; other values check that the hook is really used)."""

    stiffness: Float[Array, " n"] = eqx.field(converter=jnp.asarray)
    hardening: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    # An array, not a static field: the wrong-Jacobian variants share one compilation.
    jac_factor: Float[Array, ""] = eqx.field(converter=jnp.asarray, default=1.0)

    def residual(self, v, phi):
        return _residual(self.stiffness, self.hardening, v, phi)

    def residual_jacobian(self, v, phi):
        return self.jac_factor * _jacobian(self.stiffness, self.hardening, v)

    def initial_guess(self, phi):
        return jnp.zeros_like(phi)

    def outputs(self, v, phi):
        return v


PLAIN = Chain(STIFFNESS, HARDENING)
HOOKED = HookedChain(STIFFNESS, HARDENING)
SMALL = jnp.array([0.5, -0.3, 0.8, 0.2, -0.6])  # converges directly
# The first Newton step from 0 lands near phi / (k + b), tens of units out on the
# exponential branch of sinh, and then crawls back ~1 per step: the direct solve runs
# out of its 32 steps (measured: 63 steps in all, 3 continuation steps).
LARGE = jnp.array([120.0, -30.0, 90.0, 15.0, -75.0])


@eqx.filter_jit
def _solve(model, phi, max_steps=32):
    return jc.solve(model, phi, max_steps=max_steps)


@eqx.filter_jit
def _grads(model, phi):
    """Gradient of a scalar of the solution w.r.t. phi and the stiffness, through solve."""

    def loss(k, p):
        m = eqx.tree_at(lambda m: m.stiffness, model, k)
        v = jc.solve(m, p).value
        return jnp.sum(jnp.sin(jnp.arange(1.0, N + 1) * v))

    return jax.grad(loss, argnums=(0, 1))(model.stiffness, phi)


def test_hook_detected():
    assert supplies(HOOKED, "residual_jacobian") and not supplies(PLAIN, "residual_jacobian")
    # The wrapper hides the hook and forwards everything else.
    wrapped = jc.ForwardModeJacobian(HOOKED)
    assert not supplies(wrapped, "residual_jacobian")
    v = jnp.linspace(-1.0, 2.0, N)
    np.testing.assert_array_equal(wrapped.residual(v, LARGE), HOOKED.residual(v, LARGE))
    np.testing.assert_array_equal(wrapped.homotopy(LARGE, 0.5), HOOKED.homotopy(LARGE, 0.5))
    np.testing.assert_array_equal(wrapped.initial_guess(LARGE), HOOKED.initial_guess(LARGE))


@pytest.mark.parametrize("phi", [SMALL, LARGE])
def test_supplied_jacobian_equals_jacfwd(phi):
    v = jnp.linspace(-1.0, 2.0, N)
    expected = jax.jacfwd(PLAIN.residual)(v, phi)
    # Both are exact; only rounding of O(10) entries differs.
    np.testing.assert_allclose(HOOKED.residual_jacobian(v, phi), expected, rtol=0, atol=1e-13)
    dw_dv, dw_dphi = residual_jacobians(HOOKED, v, phi)
    np.testing.assert_allclose(dw_dv, expected, rtol=0, atol=1e-13)
    np.testing.assert_allclose(dw_dphi, -np.eye(N), rtol=0, atol=0)


@pytest.mark.parametrize("phi, continued", [(SMALL, False), (LARGE, True)])
def test_same_solution_steps_and_codes(phi, continued):
    a, b = _solve(PLAIN, phi), _solve(HOOKED, phi)
    assert bool(a.converged) and bool(b.converged)
    assert (int(a.num_continuation_steps) > 0) == continued
    # The same Newton iteration with the same Jacobian (up to rounding): the same
    # iteration counts, continuation steps and, to rounding, the same root.
    assert int(a.num_steps) == int(b.num_steps)
    assert int(a.num_continuation_steps) == int(b.num_continuation_steps)
    np.testing.assert_allclose(b.value, a.value, rtol=0, atol=1e-12)
    assert float(b.residual) <= 1e-9
    # The root is a root of the residual, independently of either solver.
    np.testing.assert_allclose(_residual(STIFFNESS, HARDENING, b.value, phi), 0.0, atol=1e-9)


def test_hook_is_used_and_result_codes_stay_honest():
    # Twice the true Jacobian: half Newton steps, a damped iteration (error halves per step,
    # ~35 steps to 1e-10), so the direct solve with 8 steps fails, and every
    # continuation attempt fails too: an honest failure code, not "successful".
    half = HookedChain(STIFFNESS, HARDENING, jac_factor=2.0)
    sol = _solve(half, SMALL, max_steps=8)
    assert not bool(sol.converged)
    assert bool(sol.result == jc.RESULTS.continuation_failed)
    assert float(sol.residual) > 1e-9
    # With enough steps the damped iteration does converge, in more steps than Newton.
    slow = _solve(half, SMALL)
    assert bool(slow.converged) and int(slow.num_steps) > int(_solve(HOOKED, SMALL).num_steps)
    # A singular supplied Jacobian: a non-finite step, reported as a failure.
    zero = HookedChain(STIFFNESS, HARDENING, jac_factor=0.0)
    bad = _solve(zero, SMALL, max_steps=8)
    assert not bool(bad.converged) and bool(jnp.all(jnp.isfinite(bad.value)))


def test_max_steps_and_other_solvers():
    # One Newton step cannot solve the nonlinear chain, on either path.
    for m in (PLAIN, HOOKED):
        assert not bool(_solve(m, SMALL, max_steps=1).converged)
    # A solver other than Newton runs through optimistix; the result is the same root.
    lm = jc.solve(HOOKED, SMALL, solver=optx.LevenbergMarquardt(rtol=1e-11, atol=1e-11))
    assert bool(lm.converged)
    np.testing.assert_allclose(lm.value, _solve(PLAIN, SMALL).value, atol=1e-9)


@pytest.mark.parametrize("phi", [SMALL, LARGE])
def test_gradients_equal_default_path_and_finite_differences(phi):
    ga, gb = _grads(PLAIN, phi), _grads(HOOKED, phi)
    for x, y in zip(ga, gb):
        np.testing.assert_allclose(y, x, rtol=1e-10, atol=1e-12)

    # Central differences of the solve in phi: with h = 1e-5 the truncation error is
    # ~h^2 |f'''| ~ 1e-10 and the rounding ~(solve error ~1e-13) / h ~ 1e-8, so 1e-6
    # relative is a safe bound that a wrong gradient (O(1) off) cannot meet.
    def f(p):
        v = _solve(HOOKED, jnp.asarray(p)).value
        return jnp.sum(jnp.sin(jnp.arange(1.0, N + 1) * v))

    fd = central_difference(f, phi, 1e-5)
    np.testing.assert_allclose(gb[1], fd, rtol=1e-6, atol=1e-8)


def test_vmap_matches_loop():
    phis = jnp.stack([SMALL, 0.5 * SMALL, -SMALL])
    batched = eqx.filter_vmap(lambda p: jc.solve(HOOKED, p))(phis)
    for i in range(3):
        np.testing.assert_allclose(batched.value[i], _solve(HOOKED, phis[i]).value, atol=1e-13)
    assert bool(jnp.all(batched.converged))
