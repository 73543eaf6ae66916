"""The optional hooks of `AbstractEquilibriumModel`: declared with their defaults,
detected by `supplies` where a model overrides them, and a misspelt hook is a
`TypeError` at class definition (not a hook that is silently never called)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import Springs

import jaxcontinuum as jc
from jaxcontinuum._model import HOOKS

MODEL = Springs(k=jnp.asarray(2.0))
V = jnp.array([0.3, -0.7])
PHI = jnp.array([1.5, -0.4])


def test_defaults_are_the_generic_behaviour():
    np.testing.assert_array_equal(MODEL.residual_jacobian(V, PHI), jax.jacfwd(MODEL.residual)(V, PHI))
    w, out = MODEL.residual_and_outputs(V, PHI)
    np.testing.assert_array_equal(w, MODEL.residual(V, PHI))
    assert jax.tree_util.tree_structure(out) == jax.tree_util.tree_structure(MODEL.outputs(V, PHI))
    np.testing.assert_array_equal(out["energy"], MODEL.outputs(V, PHI)["energy"])
    assert MODEL.for_batches() is MODEL
    assert MODEL.check_actuation(PHI) is PHI
    np.testing.assert_array_equal(MODEL.homotopy(PHI, 0.25), 0.25 * PHI)
    # The unloaded state, where the guess is the equilibrium.
    start = MODEL.continuation_start(PHI)
    np.testing.assert_array_equal(start, jnp.zeros_like(PHI))
    assert float(jnp.max(jnp.abs(MODEL.residual(MODEL.initial_guess(start), start)))) == 0.0
    assert not any(jc.supplies(MODEL, hook) for hook in HOOKS)


class _Hooked(Springs):
    """`Springs` with its own `residual_jacobian` (scaled by `jac_factor`, so that a wrong
    one shows whether it is used) and `for_batches`."""

    jac_factor: float = eqx.field(static=True, default=1.0)
    batched: bool = eqx.field(static=True, default=False)

    def residual_jacobian(self, v, phi):
        return self.jac_factor * jnp.diag((self.k + 3 * v**2) / (1.0 + jnp.abs(phi)))

    def for_batches(self):
        return _Hooked(self.k, self.jac_factor, batched=True)


def test_supplies_detects_an_override():
    model = _Hooked(jnp.asarray(2.0))
    assert jc.supplies(model, "residual_jacobian")
    assert jc.supplies(model, "for_batches")
    assert not jc.supplies(model, "residual_and_outputs")
    assert not jc.supplies(model, "continuation_start")
    np.testing.assert_allclose(model.residual_jacobian(V, PHI), jax.jacfwd(model.residual)(V, PHI), rtol=1e-14, atol=0)
    assert model.for_batches().batched
    # `ForwardModeJacobian` hides the hooks other than the two it forwards.
    hidden = jc.ForwardModeJacobian(model)
    assert [h for h in HOOKS if jc.supplies(hidden, h)] == ["homotopy", "check_actuation"]
    assert hidden.for_batches() is hidden

    # A hook supplied by a mixin ahead of the model in the method order counts too.
    class Start:
        def continuation_start(self, phi):
            return 0.5 * phi

    class WithStart(Start, Springs):
        pass

    assert jc.supplies(WithStart(jnp.asarray(2.0)), "continuation_start")
    with pytest.raises(ValueError, match="one of"):
        jc.supplies(model, "residual_jacobain")


def test_a_supplied_hook_is_used():
    # A Jacobian twice the true one halves Newton's steps: the solve then needs many
    # more iterations than with the default, which shows the hook is called.
    right = jc.solve(_Hooked(jnp.asarray(2.0)), PHI)
    wrong = jc.solve(_Hooked(jnp.asarray(2.0), jac_factor=2.0), PHI, max_steps=64)
    default = jc.solve(MODEL, PHI)
    assert bool(right.converged) and bool(wrong.converged) and bool(default.converged)
    assert int(right.num_steps) == int(default.num_steps)
    assert int(wrong.num_steps) > int(right.num_steps) + 5
    np.testing.assert_allclose(right.value, default.value, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "name, hook",
    [
        ("residual_jacobain", "residual_jacobian"),
        ("for_batch", "for_batches"),
        ("continuation_starts", "continuation_start"),
        ("residual_and_output", "residual_and_outputs"),
        ("check_actuations", "check_actuation"),
        ("homotpy", "homotopy"),
    ],
)
def test_near_miss_raises_at_class_definition(name, hook):
    def method(self, *args):
        raise AssertionError("never called")

    with pytest.raises(TypeError, match=f"'{name}'.*'{hook}'"):
        type("Misspelt", (Springs,), {name: method})
    # Through a mixin too.
    mixin = type("Mixin", (), {name: method})
    with pytest.raises(TypeError, match=f"'{name}'.*'{hook}'"):
        type("MisspeltMixin", (mixin, Springs), {})


def test_names_that_are_not_near_misses_are_allowed():
    class Fine(Springs):
        def residual_jacobian_banded(self, v, phi):  # extends the hook's name
            return None

        def _continuation_starts(self, phi):  # private
            return phi

        def energy(self, v):
            return jnp.sum(v**2)

    assert not jc.supplies(Fine(jnp.asarray(2.0)), "residual_jacobian")


def test_near_miss_as_class_statement():
    with pytest.raises(TypeError, match="'for_batch'.*'for_batches'"):

        class Model(jc.AbstractEquilibriumModel):
            k: jax.Array

            def residual(self, v, phi):
                return v - phi

            def initial_guess(self, phi):
                return jnp.zeros_like(phi)

            def outputs(self, v, phi):
                return v

            def for_batch(self):
                return self
