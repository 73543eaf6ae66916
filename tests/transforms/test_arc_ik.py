"""Batched inverse kinematics of CC robots and MINIR-II: success flags, round trips through
the forward model, unreachable targets reported as such."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcontinuum as jc
from jaxcontinuum import arc
from jaxcontinuum.presets._minir2 import minir2

LENGTHS = np.array([0.1, 0.1])
MAX_BEND = np.pi / 2


def reachable_targets(n, seed, lengths=LENGTHS, max_bend=MAX_BEND):
    """Tips of configurations drawn uniformly: bend in [0, max_bend], direction in
    [0, 2 pi), per segment (the benchmark's target set)."""
    rng = np.random.default_rng(seed)
    th = rng.uniform(0, max_bend, (n, len(lengths)))
    ph = rng.uniform(0, 2 * np.pi, (n, len(lengths)))
    x = np.stack([th * np.cos(ph), th * np.sin(ph)], -1).reshape(n, -1)
    u = x / np.repeat(lengths, 2)
    tips = jax.vmap(lambda v: arc.compose(v.reshape(-1, 2), jnp.asarray(lengths))[-1, :3, 3])(jnp.asarray(u))
    return np.asarray(tips)


@pytest.fixture(scope="module")
def cc_solution():
    targets = reachable_targets(64, seed=5)
    return targets, arc.cc_inverse_kinematics(targets, LENGTHS, MAX_BEND)


def test_cc_ik_solves_reachable_targets(cc_solution):
    targets, sol = cc_solution
    # 99.99 % of 10,000 in the benchmark; on these 64 every one must be solved.
    assert sol.success.all(), np.nonzero(~sol.success)
    # Independent check: the configurations through the matrix form of the kinematics.
    u = sol.x / np.repeat(LENGTHS, 2)
    tips = jax.vmap(lambda v: arc.compose(v.reshape(-1, 2), jnp.asarray(LENGTHS))[-1, :3, 3])(jnp.asarray(u))
    err = np.linalg.norm(np.asarray(tips) - targets, axis=1)
    assert err.max() <= 1e-6
    np.testing.assert_allclose(err, sol.error, atol=1e-12)
    bends = np.hypot(sol.x[:, 0::2], sol.x[:, 1::2])
    assert bends.max() <= MAX_BEND * (1 + 1e-12)


def test_cc_ik_reports_unreachable_targets():
    # Beyond the robot's length; and inside its length but needing bends beyond 30 deg
    # (a tip beside the base at 0.05 m: the straight-ish robot cannot get there).
    targets = np.array([[0.0, 0.0, 0.25], [0.3, 0.0, 0.0], [0.05, 0.0, 0.01]])
    sol = arc.cc_inverse_kinematics(targets, LENGTHS, np.pi / 6)
    assert not sol.success.any()
    assert np.all(sol.error > 1e-3)
    # The returned configurations are still admissible (the best found, flagged).
    assert np.hypot(sol.x[:, 0::2], sol.x[:, 1::2]).max() <= np.pi / 6 * (1 + 1e-12)
    # The straight robot's own tip: solved at once.
    ok = arc.cc_inverse_kinematics(np.array([[0.0, 0.0, 0.2]]), LENGTHS, np.pi / 6)
    assert ok.success.all()


def test_ik_bad_input():
    with pytest.raises(ValueError, match=r"shape \(batch, 3\)"):
        arc.cc_inverse_kinematics(np.zeros((4, 2)), LENGTHS)
    with pytest.raises(ValueError, match="positive lengths"):
        arc.cc_inverse_kinematics(np.zeros((4, 3)), np.array([0.1, -0.1]))


def test_minir_ik_round_trip_through_the_forward_solve():
    model = minir2()
    rng = np.random.default_rng(7)
    n = 8  # the batch shape the preset test compiles too
    th = rng.uniform(0, np.pi / 4, (n, 3))
    de = rng.uniform(0, 2 * np.pi, (n, 3))
    alpha = np.stack([2 * th * np.cos(de), 2 * th * np.sin(de)], -1)
    targets = np.asarray(jax.vmap(lambda a: model.frames(a)[-1, :3, 3])(jnp.asarray(alpha)))
    sol, disp = arc.minir_inverse_kinematics(model, targets)
    assert sol.success.all()
    # The tendon displacements drive the equilibrium model to the targets.
    fwd = jc.solve_batch(model, disp)
    assert np.all(fwd.converged) and np.all(fwd.outputs.feasible)
    np.testing.assert_allclose(fwd.outputs.tip_position, targets, atol=2e-6)
    # Out of reach (beyond 60 mm): flagged.
    bad, _ = arc.minir_inverse_kinematics(model, np.array([[0.0, 0.0, 0.07]]))
    assert not bad.success.any() and bad.error[0] > 9e-3


def test_cc_ik_to_tendon_displacements(cc_solution):
    # Targets -> arc angles -> tendon displacements -> (inverse Webster-Jones) -> tips.
    targets, sol = cc_solution
    angles = np.array([0.0, 2 * np.pi / 3, 4 * np.pi / 3])
    d = arc.cc_tendon_displacements(sol.x[:10], LENGTHS, 8e-3, angles)
    assert d.shape == (10, 2, 3)
    u = jax.vmap(lambda s: arc.peripheral_curvature(s, jnp.asarray(LENGTHS), 8e-3, angles))(jnp.asarray(d))
    tips = jax.vmap(lambda v: arc.compose(v, jnp.asarray(LENGTHS))[-1, :3, 3])(u)
    np.testing.assert_allclose(tips, targets[:10], atol=1e-6 + 1e-12)
