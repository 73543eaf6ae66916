"""`predict_chunked` (the calibration's validation and retry path) starts every cold
solve from the model's guess *at the parameters it evaluates*, not at the prior's.

A toy model whose guess depends on its parameter, `k v + v^3 = f` started at `f / k`,
with a solve budget so short that the prior's start fails: the bug this guards against
left 304 of 443 FTDCR v4 validation solves unconverged after a 40-iteration fit (their
cold start used the prior tendon stiffness and offsets)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import springs_root

import jaxcontinuum as jc
from jaxcontinuum._calibrate import _make_params, predict_chunked


class GuessedSprings(jc.AbstractEquilibriumModel):
    """`(k v + v^3 - f) / (1 + |f|) = 0` per coordinate, started at the linear solution
    `f / k` (good for a stiff spring, poor for a soft one)."""

    k: jax.Array

    def residual(self, v, phi):
        return (self.k * v + v**3 - phi) / (1.0 + jnp.abs(phi))

    def initial_guess(self, phi):
        return phi / self.k

    def outputs(self, v, phi):
        return v


def _point(v):
    return v, jnp.eye(3, dtype=v.dtype)


PRIOR_K, TRUE_K = 0.05, 20.0
FORCES = np.linspace(0.5, 3.0, 12).reshape(4, 3)
STEPS = (3, 0)  # three Newton steps, no continuation


def test_cold_start_uses_the_evaluated_parameters():
    system = jc.MountedModel(GuessedSprings(jnp.asarray(PRIOR_K)), point=_point)
    plist = _make_params(system, {"k": lambda s: s.model.k}, {"k": "positive"}, {})
    keep = ((True,),)
    z_true = jnp.log(jnp.asarray([TRUE_K / PRIOR_K]))  # k = x0 exp(z)

    # The failure the fix removes: the prior's start, f / 0.05, is tens of units away
    # from the roots of the stiff spring; three Newton steps do not reach them.
    stiff = GuessedSprings(jnp.asarray(TRUE_K))
    from_prior = eqx.filter_vmap(
        lambda p, g: jc.solve(stiff, p, guess=g, max_steps=STEPS[0], max_continuation_steps=0)
    )(jnp.asarray(FORCES), jnp.asarray(FORCES) / PRIOR_K)
    assert not np.any(np.asarray(from_prior.converged))

    pred, ok = predict_chunked(system, plist, keep, z_true, jnp.asarray(FORCES), 4, STEPS, retries=0)
    assert np.all(ok)
    np.testing.assert_allclose(pred, springs_root(FORCES, k=TRUE_K), rtol=0, atol=1e-9)


# The walk: samples whose cold start and neighbour warm starts both fail are reached by
# actuation continuation along the recording. With k = 1 and six iterations of the batch
# solver (Broyden's method), the cold start f / k converges for
# |f| <= 0.6 but not for f >= 10 (the cubic's iterates from f fall by about a third per
# step), and neither does a direct solve warm-started from the small-force root (its first
# step overshoots far past the root); small steps of the interpolated force each converge.
WALK_FORCES = np.array([[0.5, 0.4, 0.3], [20.0, 15.0, 10.0], [25.0, 18.0, 12.0], [0.6, 0.5, 0.4]])
WALK_STEPS = (6, 0)


def test_walk_reaches_what_warm_starts_miss():
    system = jc.MountedModel(GuessedSprings(jnp.asarray(1.0)), point=_point)
    plist = _make_params(system, {"k": lambda s: s.model.k}, {"k": "positive"}, {})
    keep = ((True,),)
    z = jnp.zeros(1)
    phi = jnp.asarray(WALK_FORCES)
    pred0, ok0 = predict_chunked(system, plist, keep, z, phi, 4, WALK_STEPS, walk=False)
    # The failure the walk removes: cold starts and the two neighbour retries miss 1, 2.
    np.testing.assert_array_equal(ok0, [True, False, False, True])
    pred, ok, vals = predict_chunked(system, plist, keep, z, phi, 4, WALK_STEPS, return_values=True)
    assert np.all(ok)
    # Every root to within the solve's tolerance (residual 1e-9 (1 + f) over a slope
    # k + 3 v^2 >= 1: below 3e-8 for these forces).
    np.testing.assert_allclose(pred, springs_root(WALK_FORCES, k=1.0), rtol=0, atol=3e-8)
    np.testing.assert_allclose(vals, springs_root(WALK_FORCES, k=1.0), rtol=0, atol=3e-8)
    # Samples that converged before the walk are untouched (bitwise).
    np.testing.assert_array_equal(pred[ok0], pred0[ok0])
    # Failures before the first converged sample are walked backwards from it.
    order = np.array([1, 2, 0, 3])
    pred_b, ok_b = predict_chunked(system, plist, keep, z, phi[order], 4, WALK_STEPS)
    assert np.all(ok_b)
    np.testing.assert_allclose(pred_b, springs_root(WALK_FORCES[order], k=1.0), rtol=0, atol=3e-8)


@pytest.mark.parametrize("bad", [dict(max_attempts=0), dict(max_attempts=2.5)])
def test_walk_bounds_are_checked(bad):
    system = jc.MountedModel(GuessedSprings(jnp.asarray(1.0)), point=_point)
    plist = _make_params(system, {"k": lambda s: s.model.k}, {"k": "positive"}, {})
    with pytest.raises(ValueError, match="max_attempts"):
        predict_chunked(system, plist, ((True,),), jnp.zeros(1), jnp.asarray(WALK_FORCES), 4, WALK_STEPS, **bad)
