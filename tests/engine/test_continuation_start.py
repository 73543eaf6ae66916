"""`solve(..., continuation_start=phi_a)`: continuation of the actuation from a known
equilibrium `(phi_a, guess)` to `phi`, instead of the load from the unloaded state.

A bistable toy: `w(v, phi) = v^3 - a v - phi` has three real roots for
`|phi| < 2 (a / 3)^(3/2)` (0.385 for a = 1). On the upper branch at `phi_a = 0.3`
(v = 1.1254) and going to `phi = -0.35`, three Newton steps from the upper root do not
reach the upper root at -0.35 (0.7140; the fold is at v = 1/sqrt(3) = 0.577, where the
slope vanishes and Newton steps grow). Load continuation from the unloaded state
(v = 0, itself a root at phi = 0) follows the middle branch to 0.4289; the continuation
from `phi_a` stays on the upper branch. The roots are compared with numpy's, the
gradients with the implicit function theorem in closed form,
`dv/dphi = 1 / (3 v^2 - a)`, `dv/da = v / (3 v^2 - a)`.

`continuation_start="model"` takes `phi_a` from the model's `continuation_start` hook
and the guess from its `initial_guess` there: tested on the same cubic with the hook
`phi_a = 0`, where the guess `v = 1` is the upper root.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcontinuum as jc
from jaxcontinuum._continuation import _interpolate


class Cubic(jc.AbstractEquilibriumModel):
    a: jax.Array

    def residual(self, v, phi):
        return v**3 - self.a * v - phi

    def initial_guess(self, phi):
        return jnp.zeros_like(phi)

    def outputs(self, v, phi):
        return v


class CubicWithJacobian(Cubic):
    """The same model with the `residual_jacobian` hook (the supplied-Jacobian path)."""

    def residual_jacobian(self, v, phi):
        return jnp.diag(3.0 * v**2 - self.a)


A, PHI_A, PHI_B = 1.0, 0.3, -0.35
STEPS = 3  # Newton steps per attempt: too few for the direct solve (see the docstring)


def _roots(phi, a=A):
    r = np.roots([1.0, 0.0, -a, -phi])
    return np.sort(r[np.abs(r.imag) < 1e-12].real)


@pytest.fixture(scope="module", params=[Cubic, CubicWithJacobian])
def model(request):
    return request.param(jnp.asarray(A))


@eqx.filter_jit
def _solve(model, phi, guess, phi_a, max_steps):
    return jc.solve(model, phi, guess=guess, continuation_start=phi_a, max_steps=max_steps)


def _upper(phi):
    return jnp.array([_roots(phi)[-1]])


def test_follows_the_branch_of_the_guess(model):
    va = _upper(PHI_A)
    pa, pb = jnp.array([PHI_A]), jnp.array([PHI_B])
    upper, middle = _roots(PHI_B)[-1], _roots(PHI_B)[1]
    direct = jc.solve(model, pb, guess=va, max_steps=STEPS, max_continuation_steps=0)
    assert not bool(direct.converged)
    load = jc.solve(model, pb, guess=va, max_steps=STEPS)
    assert bool(load.converged)
    # The load continuation from v = 0 lands on the middle branch.
    np.testing.assert_allclose(load.value, [middle], rtol=0, atol=1e-8)
    sol = _solve(model, pb, va, pa, STEPS)
    assert bool(sol.converged) and int(sol.num_continuation_steps) > 0
    # |w| <= 1e-9 over a slope 3 v^2 - 1 = 0.53 at the root: |dv| < 2e-9.
    np.testing.assert_allclose(sol.value, [upper], rtol=0, atol=2e-9)
    assert float(sol.residual) <= 1e-9


def test_unchanged_where_the_direct_solve_converges(model):
    # With 8 Newton steps the direct solve converges; the start is then never used.
    va, pa, pb = _upper(PHI_A), jnp.array([PHI_A]), jnp.array([PHI_B])
    plain = jc.solve(model, pb, guess=va, max_steps=8)
    sol = _solve(model, pb, va, pa, 8)
    assert bool(sol.converged) and int(sol.num_continuation_steps) == 0
    np.testing.assert_array_equal(sol.value, plain.value)
    assert int(sol.num_steps) == int(plain.num_steps)


def _check_ift_gradients(v_of, a, phi):
    """Reverse-mode `dv/dphi`, `dv/da` of `v_of(a, phi)` against the implicit function
    theorem at the upper root at PHI_B."""
    da, dphi = jax.jit(jax.grad(v_of, argnums=(0, 1)))(a, phi)
    v = _roots(PHI_B)[-1]
    slope = 3.0 * v**2 - A
    np.testing.assert_allclose(float(dphi[0]), 1.0 / slope, rtol=1e-7)
    np.testing.assert_allclose(float(da), v / slope, rtol=1e-7)
    return slope


def test_gradients_are_the_implicit_function_theorem(model):
    va, pa = _upper(PHI_A), jnp.array([PHI_A])

    def v_of(a, phi):
        m = eqx.tree_at(lambda m: m.a, model, a)
        return jc.solve(m, phi, guess=va, continuation_start=pa, max_steps=STEPS).value[0]

    a, phi = jnp.asarray(A), jnp.array([PHI_B])
    slope = _check_ift_gradients(v_of, a, phi)
    # Forward mode composes too (the supplied-Jacobian path is a custom JVP).
    fwd = jax.jacfwd(v_of, argnums=1)(a, phi)
    np.testing.assert_allclose(float(fwd[0]), 1.0 / slope, rtol=1e-7)


def test_vmap_equals_one_by_one(model):
    pbs = jnp.array([[-0.35], [-0.2], [0.1], [0.36]])
    va, pa = _upper(PHI_A), jnp.array([PHI_A])
    batch = eqx.filter_vmap(lambda p: _solve(model, p, va, pa, STEPS))(pbs)
    assert np.all(np.asarray(batch.converged))
    for i, p in enumerate(np.asarray(pbs)[:, 0]):
        one = _solve(model, pbs[i], va, pa, STEPS)
        np.testing.assert_allclose(batch.value[i], one.value, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.value[i], [_roots(p)[-1]], rtol=0, atol=2e-9)


def test_interpolate_mixes_inexact_leaves_only():
    a = {"f": jnp.array([0.0, 2.0]), "flag": jnp.array([1, 1])}
    b = {"f": jnp.array([4.0, 6.0]), "flag": jnp.array([0, 2])}
    half = _interpolate(a, b, jnp.asarray(0.5))
    np.testing.assert_array_equal(half["f"], [2.0, 4.0])
    np.testing.assert_array_equal(half["flag"], [0, 2])
    one = _interpolate(a, b, jnp.asarray(1.0))
    np.testing.assert_array_equal(one["f"], b["f"])


def test_bad_input(model):
    pb = jnp.array([PHI_B])
    with pytest.raises(ValueError, match="needs guess"):
        jc.solve(model, pb, continuation_start=jnp.array([PHI_A]))
    with pytest.raises(ValueError, match="structure and shapes"):
        jc.solve(model, pb, guess=_upper(PHI_A), continuation_start=jnp.array([PHI_A, 0.0]))
    with pytest.raises(ValueError, match="structure and shapes"):
        jc.solve(model, pb, guess=_upper(PHI_A), continuation_start=(jnp.array([PHI_A]),))


class _StartHook:
    """The `continuation_start` hook: `phi_a = 0`, where the guess `v = 1` is the upper
    root (`1 - 1 - 0 = 0`)."""

    def initial_guess(self, phi):
        return jnp.ones_like(phi)

    def continuation_start(self, phi):
        return jnp.zeros_like(phi)


class CubicWithStart(_StartHook, Cubic):
    pass


class CubicWithStartAndJacobian(_StartHook, CubicWithJacobian):
    pass


@pytest.fixture(scope="module", params=[CubicWithStart, CubicWithStartAndJacobian])
def with_start(request):
    return request.param(jnp.asarray(A))


@eqx.filter_jit
def _solve_from_model_start(model, phi):
    return jc.solve(model, phi, continuation_start="model", max_steps=STEPS)


def test_model_start_is_the_continuation_from_the_hook(with_start):
    pb = jnp.array([PHI_B])
    sol = _solve_from_model_start(with_start, pb)
    # The same as the explicit call: the hook's actuation, the model's guess there.
    pa = with_start.continuation_start(pb)
    ref = jc.solve(with_start, pb, guess=with_start.initial_guess(pa), continuation_start=pa, max_steps=STEPS)
    np.testing.assert_array_equal(sol.value, ref.value)
    assert int(sol.num_steps) == int(ref.num_steps)
    assert int(sol.num_continuation_steps) == int(ref.num_continuation_steps) > 0
    # Three steps from v = 1 do not reach the root at -0.35; continuing from phi_a = 0 on
    # the upper branch does (|dv| < 2e-9, see test_follows_the_branch_of_the_guess).
    assert bool(sol.converged)
    np.testing.assert_allclose(sol.value, [_roots(PHI_B)[-1]], rtol=0, atol=2e-9)


def test_model_start_gradients_and_vmap(with_start):
    def v_of(a, phi):
        m = eqx.tree_at(lambda m: m.a, with_start, a)
        return _solve_from_model_start(m, phi).value[0]

    a, phi = jnp.asarray(A), jnp.array([PHI_B])
    _check_ift_gradients(v_of, a, phi)
    pbs = jnp.array([[-0.35], [-0.2], [0.1], [0.36]])
    batch = eqx.filter_vmap(lambda p: _solve_from_model_start(with_start, p))(pbs)
    for i, p in enumerate(np.asarray(pbs)[:, 0]):
        one = _solve_from_model_start(with_start, pbs[i])
        np.testing.assert_allclose(batch.value[i], one.value, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.value[i], [_roots(p)[-1]], rtol=0, atol=2e-9)


def test_model_start_bad_input(model, with_start):
    pb = jnp.array([PHI_B])
    with pytest.raises(ValueError, match="hook, which Cubic"):
        jc.solve(model, pb, continuation_start="model")
    with pytest.raises(ValueError, match="pass no guess"):
        jc.solve(with_start, pb, guess=jnp.ones(1), continuation_start="model")
    with pytest.raises(ValueError, match="'model' or None"):
        jc.solve(with_start, pb, continuation_start="tendons")
