"""The one implicit-function-theorem route (`equilibrium_jacobian`, `actuation_jacobian`)
against central differences through converged solves, for an actuation, a parameter
and an actuation map under `vmap`, on every combination of the model hooks."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference, Springs

import jaxcontinuum as jc
from jaxcontinuum._jacobian import equilibrium_jacobian


class JointSprings(Springs):
    """`Springs` with the joint `residual_and_outputs` hook."""

    def residual_and_outputs(self, v, phi):
        return self.residual(v, phi), self.outputs(v, phi)


class HandJacobianSprings(Springs):
    """`Springs` with its own `residual_jacobian` (written out)."""

    def residual_jacobian(self, v, phi):
        return jnp.diag((self.k + 3 * v**2) / (1.0 + jnp.abs(phi)))


MODELS = [
    Springs(jnp.array([2.0, 1.0, 3.0])),
    JointSprings(jnp.array([2.0, 1.0, 3.0])),
    HandJacobianSprings(jnp.array([2.0, 1.0, 3.0])),
]
PHI = np.array([0.7, -1.3, 2.1])


def _output(o):
    return jnp.concatenate([o["v"] ** 2, o["energy"][None]])


def _solved(model, phi):
    sol = jc.solve(model, jnp.asarray(phi), tol=1e-13)
    assert bool(sol.converged)
    return sol


@pytest.mark.parametrize("model", MODELS, ids=lambda m: type(m).__name__)
def test_actuation_jacobian_matches_central_differences(model):
    sol = _solved(model, PHI)
    J = np.asarray(jc.actuation_jacobian(model, sol, jnp.asarray(PHI), _output))
    fd = central_difference(lambda f: _output(_solved(model, f).outputs), PHI, 1e-5)
    np.testing.assert_allclose(J, fd, rtol=1e-7, atol=1e-9)
    # The unknowns alone serve as the solution.
    J_v = np.asarray(jc.actuation_jacobian(model, sol.value, jnp.asarray(PHI), _output))
    np.testing.assert_allclose(J_v, J, rtol=1e-14, atol=0)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: type(m).__name__)
def test_parameter_jacobian_matches_central_differences(model):
    phi = jnp.asarray(PHI)
    k0 = np.asarray(model.k)

    def build(k):
        return eqx.tree_at(lambda m: m.k, model, k), phi

    sol = _solved(model, PHI)
    J = np.asarray(equilibrium_jacobian(build, sol.value, jnp.asarray(k0), lambda o, _: _output(o)))
    fd = central_difference(lambda k: _output(_solved(build(jnp.asarray(k))[0], PHI).outputs), k0, 1e-5)
    np.testing.assert_allclose(J, fd, rtol=1e-7, atol=1e-9)
    # A failed solve is masked to zero rows, finite.
    Jm = equilibrium_jacobian(build, sol.value, jnp.asarray(k0), lambda o, _: _output(o), valid=jnp.array(False))
    assert np.all(np.asarray(Jm) == 0)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: type(m).__name__)
def test_actuation_map_under_vmap(model):
    """What the command line needs: the tip derivative in one key of a load case (a
    case dict mapped to the model's actuation), under `vmap` over cases."""
    cases = {"load": jnp.array([0.5, -0.8, 1.6]), "bias": jnp.array([0.1, 0.2, -0.3])}

    def actuation(case):
        return case["load"] * jnp.array([1.0, -0.5, 2.0]) + case["bias"]

    def one(load, bias):
        phi = actuation({"load": load, "bias": bias})
        sol = jc.solve(model, phi, tol=1e-13)
        return jc.actuation_jacobian(
            model, sol, load, _output, actuation=lambda x: actuation({"load": x, "bias": bias})
        )

    J = np.asarray(jax.vmap(one)(cases["load"], cases["bias"]))
    assert J.shape == (3, 4, 1)
    for i in range(3):
        b = float(cases["bias"][i])

        def tip(x, b=b):
            return _output(_solved(model, actuation({"load": x[0], "bias": b})).outputs)

        fd = central_difference(tip, np.array([float(cases["load"][i])]), 1e-5)
        np.testing.assert_allclose(J[i], fd, rtol=1e-7, atol=1e-9)
