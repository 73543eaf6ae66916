"""`TendonRobot.shoot`, the rod's public shooting pass, and `tendon_mask`."""

import jax
import jax.numpy as jnp
import numpy as np
from helpers import hybrid_robot, loads, single_rod

import jaxcontinuum as jc


def test_shoot_is_the_models_residual_and_outputs():
    """`shoot` is what `residual` and `outputs` evaluate, recorded or not, at any unknowns
    (here the guess moved off the equilibrium, so the residual is far from zero)."""
    robot = hybrid_robot()
    phi = loads([1.0, 0.0, 0.5, 0.2], tip_force=(0.05, 0.0, -0.1))
    v = robot.initial_guess(phi) + 0.01 * jnp.arange(1.0, 7.0)

    @jax.jit
    def evaluate(v):
        residual, out = robot.shoot(v, phi)
        bare, none = robot.shoot(v, phi, record=False)
        assert none is None
        return residual, out.tip_position, bare, robot.residual(v, phi), robot.outputs(v, phi).tip_position

    residual, tip, bare, model_residual, model_tip = evaluate(v)
    assert np.max(np.abs(np.asarray(residual))) > 1e-3
    np.testing.assert_allclose(bare, residual, rtol=0, atol=1e-15)
    np.testing.assert_allclose(model_residual, residual, rtol=0, atol=1e-15)
    np.testing.assert_allclose(model_tip, tip, rtol=0, atol=1e-15)


def test_shoot_pure_moment_is_a_circular_arc():
    """A tip moment about x alone: the base wrench is that moment (the guess is exact),
    and the rod bends on a circle of curvature M / EI (the closed form)."""
    robot = single_rod()
    seg = robot.segments[0]
    ei = float(seg.k_bt[0])
    moment = 0.3 * ei / float(seg.length)
    phi = loads([0.0], tip_moment=(moment, 0.0, 0.0))
    v = robot.initial_guess(phi)
    residual, out = robot.shoot(v, phi)
    assert np.max(np.abs(np.asarray(residual))) < 1e-10
    kappa, length = moment / ei, float(seg.length)
    want = np.array([0.0, -(1 - np.cos(kappa * length)) / kappa, np.sin(kappa * length) / kappa])
    # Inextensible closed form: the rod's extension and RK4's error are far below 1e-9 m.
    np.testing.assert_allclose(out.tip_position, want, rtol=0, atol=1e-9)


def test_shoot_unloaded_is_straight():
    robot = hybrid_robot()
    phi = loads([0.0, 0.0, 0.0, 0.0])
    weightless = jc.TendonRobot(robot.segments, robot.termination)
    residual, out = weightless.shoot(jnp.zeros(6), phi)
    np.testing.assert_allclose(residual, 0.0, atol=1e-15)
    np.testing.assert_allclose(out.tip_position, [0.0, 0.0, float(weightless.length)], atol=1e-15)


def test_tendon_mask():
    robot = hybrid_robot()  # tendons end at segments (0, 0, 2, 2)
    np.testing.assert_array_equal(robot.tendon_mask(0), [1.0, 1.0, 1.0, 1.0])
    np.testing.assert_array_equal(robot.tendon_mask(1), [0.0, 0.0, 1.0, 1.0])
    np.testing.assert_array_equal(robot.tendon_mask(2), [0.0, 0.0, 1.0, 1.0])
