"""TakoBot's structural `residual_jacobian` (local 6 x 6 blocks, rank-8 wire term,
gravity): against forward mode for every structure, and the solve and its gradients
through the hook against the default (forward-mode) path of the shared solve."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _takobot import BOUNDARY, FIXED, REV, SLIDING, TWIST

import jaxcontinuum as jc
from jaxcontinuum.presets import takobot

# Each structure compiles forward mode and the hook anew (~5 s idle, ~15 s loaded):
# two structures in the fast stage cover every term; the other three are slow.
slow = pytest.mark.slow
MODELS = {
    "sliding": SLIDING,
    "fixed": pytest.param(FIXED, marks=slow),
    "twist": pytest.param(TWIST, marks=slow),
    "boundary": pytest.param(BOUNDARY, marks=slow),
    # The seed's 4n - 1 unknowns (tip disc turns too), with a payload and gravity off
    # the backbone axis, so that every term of the gravity Hessian is exercised.
    "seed_payload_tilted": dataclasses.replace(
        takobot(units=(3, 2), twisting=True, twist_stiffness=0.2, payload=0.05),
        tip_twists=True,
        gravity=jnp.array([3.0, -4.0, 8.0]),
    ),
}


# A TakoBot without the hook: the shared solve's default path (jacfwd in Newton,
# the implicit rule with forward-mode `dw/dv` for the gradients).
ForwardMode = jc.ForwardModeJacobian


@eqx.filter_jit
def _both(model, v, phi):
    return model.residual_jacobian(v, phi), jax.jacfwd(model.residual)(v, phi)


@pytest.mark.parametrize("model", list(MODELS.values()), ids=list(MODELS))
def test_jacobian_equals_forward_mode(model):
    """Two derivations of d residual / dv: the Hessian assembled from the energy's
    structure and forward mode through the hand-written force/moment balance. Both are
    exact; entries are O(1-10) and rounding is ~1e-14 (measured <= 1e-13), so 1e-12
    relative to the largest entry leaves a margin no structural error (a missing term
    is O(1e-3) or more of it) could hide in."""
    rng = np.random.default_rng(7)
    for _ in range(2):
        v = jnp.asarray(rng.normal(size=model.num_unknowns) * 0.2)
        phi = jnp.asarray(rng.uniform(-3 * REV, 3 * REV, 4))
        supplied, forward = _both(model, v, phi)
        scale = float(jnp.max(jnp.abs(forward)))
        np.testing.assert_allclose(supplied, forward, rtol=0, atol=1e-12 * scale)
        # The energy is conservative: the Jacobian is symmetric.
        np.testing.assert_allclose(supplied, supplied.T, rtol=0, atol=1e-12 * scale)


@eqx.filter_jit
def _solve_and_grad(model, phi):
    def tip(m, p):
        sol = jc.solve(m, p)
        return sol.outputs.tip_position, sol

    def loss(k, p):
        m = eqx.tree_at(_stiffness, model, k)
        return jnp.sum(tip(m, p)[0] * jnp.array([1.0, -2.0, 0.5]))

    sol = tip(model, phi)[1]
    grads = jax.grad(loss, argnums=(0, 1))(_stiffness(model), phi)
    return sol, grads


def _stiffness(m):
    return m.model.spring_stiffness if isinstance(m, ForwardMode) else m.spring_stiffness


@pytest.mark.slow  # two solve-and-gradient compilations (~65 s loaded)
def test_solve_and_gradients_equal_the_default_path():
    phi = jnp.array([2.5, -1.0, 1.5, 3.0]) * REV
    a, ga = _solve_and_grad(ForwardMode(SLIDING), phi)
    b, gb = _solve_and_grad(SLIDING, phi)
    assert bool(a.converged) and bool(b.converged)
    # The same Newton iteration with the same Jacobian up to rounding: same counts.
    assert int(a.num_steps) == int(b.num_steps)
    assert int(a.num_continuation_steps) == int(b.num_continuation_steps)
    # Newton ends at ~1e-13 of the root; tip ~0.1 m.
    np.testing.assert_allclose(b.value, a.value, rtol=0, atol=1e-11)
    np.testing.assert_allclose(b.outputs.tip_position, a.outputs.tip_position, rtol=0, atol=1e-13)
    # IFT gradients through the solve (w.r.t. the spring stiffness [N/m] and the motor
    # angles): the hook's own tangent rule vs the forward-mode implicit rule, both exact.
    for x, y in zip(ga, gb):
        np.testing.assert_allclose(y, x, rtol=1e-9, atol=1e-15)
