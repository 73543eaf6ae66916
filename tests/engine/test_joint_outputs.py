"""The optional `residual_and_outputs(v, phi)` hook: `solve` then differentiates the
solve and its outputs under one tangent rule (one reverse pass through the joint
function instead of one through the residual and one through the outputs).

Checked on a toy whose root and derivatives are closed forms: `w = k v + v^3 - f` per
coordinate, outputs `v` and the energy `E = sum(k v^2 / 2 + v^4 / 4)`; at the root
`dv/df = 1 / (k + 3 v^2)` and `dv/dk = -v / (k + 3 v^2)`, and `dE/dx = (k v + v^3) dv/dx
+ [x = k] sum(v^2) / 2`. The same model without the hook (the plain path) must agree to
rounding; and the rod, which has the hook, against the plain path in the slow stage.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import loads, single_rod, springs_root

import jaxcontinuum as jc
from jaxcontinuum import supplies

CALLS = {"joint": 0}


class Plain(jc.AbstractEquilibriumModel):
    k: jax.Array

    def residual(self, v, phi):
        return self.k * v + v**3 - phi

    def initial_guess(self, phi):
        return jnp.zeros_like(phi)

    def outputs(self, v, phi):
        return {"v": v, "energy": jnp.sum(0.5 * self.k * v**2 + 0.25 * v**4)}


class Joint(Plain):
    def residual_and_outputs(self, v, phi):
        CALLS["joint"] += 1  # counted at trace time
        return self.residual(v, phi), self.outputs(v, phi)


K = 2.0
F = np.array([0.5, -1.5, 3.0])


def _objective(model_cls):
    def f(k, phi):
        out = jc.solve(model_cls(k), phi).outputs
        return out["energy"] + jnp.sum(out["v"])

    return f


def test_gradient_is_the_closed_form_and_the_plain_paths():
    assert supplies(Joint(jnp.asarray(K)), "residual_and_outputs") and not supplies(Plain(K), "residual_and_outputs")
    before = CALLS["joint"]
    k, phi = jnp.asarray(K), jnp.asarray(F)
    gk, gf = jax.jit(jax.grad(_objective(Joint), argnums=(0, 1)))(k, phi)
    assert CALLS["joint"] > before  # the hook's path was taken
    pk, pf = jax.jit(jax.grad(_objective(Plain), argnums=(0, 1)))(k, phi)
    v = springs_root(F, k=K)
    slope = K + 3 * v**2
    dv_df, dv_dk = 1.0 / slope, -v / slope
    de_dv = K * v + v**3 + 1.0  # d(energy + sum v)/dv
    np.testing.assert_allclose(gf, de_dv * dv_df, rtol=1e-10)
    np.testing.assert_allclose(gk, np.sum(de_dv * dv_dk) + 0.5 * np.sum(v**2), rtol=1e-10)
    np.testing.assert_allclose(gf, pf, rtol=1e-12)
    np.testing.assert_allclose(gk, pk, rtol=1e-12)


def test_forward_mode_and_vmap_agree():
    k, phi = jnp.asarray(K), jnp.asarray(F)
    grad = jax.grad(_objective(Joint), argnums=1)
    fwd = jax.jit(jax.jacfwd(_objective(Joint), argnums=1))(k, phi)
    np.testing.assert_allclose(fwd, jax.jit(grad)(k, phi), rtol=1e-12)
    # Jacobian of a vector output, forward and reverse.
    tip = lambda p: jc.solve(Joint(k), p).outputs["v"]  # noqa: E731
    jf, jr = jax.jit(jax.jacfwd(tip))(phi), jax.jit(jax.jacrev(tip))(phi)
    np.testing.assert_allclose(jf, jr, rtol=1e-12)
    np.testing.assert_allclose(jf, np.diag(1.0 / (K + 3 * springs_root(F, k=K) ** 2)), rtol=1e-10)
    batch = jnp.stack([phi, 2 * phi, -phi])
    g = jax.jit(jax.vmap(grad, in_axes=(None, 0)))(k, batch)
    for i in range(3):
        np.testing.assert_allclose(g[i], jax.jit(grad)(k, batch[i]), rtol=1e-12)


def test_values_and_outputs_unchanged():
    k, phi = jnp.asarray(K), jnp.asarray(F)
    a, b = jc.solve(Joint(k), phi), jc.solve(Plain(k), phi)
    np.testing.assert_array_equal(a.value, b.value)
    np.testing.assert_allclose(a.outputs["energy"], b.outputs["energy"], rtol=1e-15)
    assert int(a.num_steps) == int(b.num_steps)


@pytest.mark.slow
def test_rod_gradients_match_the_plain_path():
    """The rod's hook (one integration for residual and outputs) against the plain
    path (`ForwardModeJacobian` hides the hook): every parameter's gradient of the tip,
    with a tip force (a solve that iterates)."""
    robot = single_rod()
    ld = loads([0.4], (0.01, -0.02, 0.0))

    @eqx.filter_jit
    @eqx.filter_grad
    def joint(r):
        return jnp.sum(jc.solve(r, ld).outputs.tip_position * jnp.array([1.0, 2.0, 3.0]))

    @eqx.filter_jit
    @eqx.filter_grad
    def plain(r):
        return jnp.sum(jc.solve(jc.ForwardModeJacobian(r), ld).outputs.tip_position * jnp.array([1.0, 2.0, 3.0]))

    a = jax.tree_util.tree_leaves(eqx.filter(joint(robot), eqx.is_inexact_array))
    b = jax.tree_util.tree_leaves(eqx.filter(plain(robot), eqx.is_inexact_array))
    assert len(a) == len(b) and len(a) > 5
    scale = max(float(jnp.max(jnp.abs(x))) for x in b)
    for x, y in zip(a, b):
        # Two orders of the same linear algebra: agreement to rounding of the largest entry.
        np.testing.assert_allclose(x, y, rtol=1e-8, atol=1e-10 * scale)
