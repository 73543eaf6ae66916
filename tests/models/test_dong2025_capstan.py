"""Guide-tube friction of seed 001 (eq. 30): the capstan law with a static-friction offset,
pulling and releasing, and its inverse. No rod solves here: these compile in seconds."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference
from scipy.integrate import solve_ivp

from jaxcontinuum.presets._dong2025 import (
    BEND_ANGLES_DEG,
    dong2025_tubes,
    FRICTION_COEFFICIENT,
    STATIC_FRICTION,
)
from jaxcontinuum.rod import GuideTubes

TUBES = dong2025_tubes()
PHI = np.deg2rad(BEND_ANGLES_DEG)


def _capstan_ode(tension_out, mu, phi, f_s, direction):
    """Independent formulation: integrate the belt-friction ODE along the tube, from the
    robot end (theta = 0) to the motor end (theta = phi), then add the lumped offset.
    Pulling (motion towards the motor): dT/dtheta = +mu T going towards the motor.
    Releasing (motion towards the robot): dT/dtheta = -mu T going towards the motor."""
    sign = 1.0 if direction == "pull" else -1.0
    sol = solve_ivp(lambda t, y: sign * mu * y, (0.0, phi), [tension_out], rtol=1e-12, atol=1e-14)
    return sol.y[0, -1] + sign * f_s


def test_seed_parameters_are_the_papers():
    # Section 4.2 of seed 001, verbatim.
    np.testing.assert_array_equal(TUBES.static_friction, [0.146, 0.664, 1.088, 0.105, 0.625, 0.247])
    np.testing.assert_array_equal(TUBES.friction_coefficient, [0.243, 0.635, 0.266, 0.125, 0.197, 0.247])
    assert TUBES.num_shafts == 6


@pytest.mark.parametrize("direction", ["pull", "release"])
def test_matches_capstan_ode(direction):
    # Closed form vs a numerical integration of dT/dtheta = +-mu T (rtol 1e-12): the only
    # error is the integrator's, so 1e-9 relative.
    tension = np.array([0.5, 3.0, 8.0, 15.0, 21.0, 4.0])
    forces = np.asarray(TUBES.input_force(jnp.asarray(tension), releasing=direction == "release"))
    for i in range(6):
        ref = _capstan_ode(tension[i], FRICTION_COEFFICIENT[i], PHI[i], STATIC_FRICTION[i], direction)
        ref = max(ref, 0.0)
        np.testing.assert_allclose(forces[i], ref, rtol=1e-9)


def test_pulling_numbers():
    # 26 N on shaft 5 (tube 5: f_s 0.625 N, mu 0.197, 33 deg): (26 - 0.625) e^{-0.197 x
    # 0.5760} = 22.653 N, computed by hand.
    f = np.zeros(6)
    f[4] = 26.0
    tau = np.asarray(TUBES.delivered_tension(jnp.asarray(f)))
    np.testing.assert_allclose(tau[4], (26.0 - 0.625) * np.exp(-0.197 * np.deg2rad(33.0)), rtol=1e-14)
    np.testing.assert_allclose(tau[4], 22.653, atol=1e-3)
    # Friction can only lose tension when pulling.
    forces = jnp.linspace(0.0, 30.0, 31)[:, None] * jnp.ones(6)
    assert np.all(np.asarray(TUBES.delivered_tension(forces)) <= np.asarray(forces))


@pytest.mark.parametrize("releasing", [False, True])
def test_inverse_round_trip(releasing):
    # input_force o delivered_tension = identity wherever the shaft moves; to rounding.
    forces = jnp.asarray([[2.0, 5.0, 9.0, 1.0, 26.0, 15.0], [7.5, 13.0, 1.2, 0.4, 3.0, 16.0]])
    tau = TUBES.delivered_tension(forces, releasing)
    back = TUBES.input_force(tau, releasing)
    np.testing.assert_allclose(back, forces, rtol=1e-14, atol=1e-14)
    tensions = jnp.asarray([0.0, 0.3, 2.0, 10.0, 20.0, 5.0]) + 2.0  # above the release dead zone
    np.testing.assert_allclose(
        TUBES.delivered_tension(TUBES.input_force(tensions, releasing), releasing), tensions, rtol=1e-14
    )


def test_stick_band_and_hysteresis():
    # For one motor force the releasing branch delivers more than the pulling one; the
    # band is exactly [(F - f_s) e^{-mu phi}, (F + f_s) e^{mu phi}].
    f = jnp.full(6, 10.0)
    low, high = TUBES.stick_band(f)
    gain = np.exp(FRICTION_COEFFICIENT * PHI)
    np.testing.assert_allclose(low, (10.0 - STATIC_FRICTION) / gain, rtol=1e-14)
    np.testing.assert_allclose(high, (10.0 + STATIC_FRICTION) * gain, rtol=1e-14)
    assert np.all(np.asarray(high) > np.asarray(low))
    # A frictionless tube delivers what the motor pulls, both ways.
    ideal = GuideTubes(np.zeros(6), np.zeros(6), PHI)
    lo, hi = ideal.stick_band(f)
    np.testing.assert_allclose(lo, f, rtol=1e-15)
    np.testing.assert_allclose(hi, f, rtol=1e-15)


def test_below_static_friction_no_motion():
    # Shaft forces at or below the static friction: the shaft does not move and delivers
    # exactly zero; above it, it moves.
    f = jnp.asarray(STATIC_FRICTION) * jnp.asarray([0.0, 0.5, 1.0, 0.99, 1.01, 2.0])
    moving = np.asarray(TUBES.moving(f))
    np.testing.assert_array_equal(moving, [False, False, False, False, True, True])
    tau = np.asarray(TUBES.delivered_tension(f))
    np.testing.assert_array_equal(tau[:4], 0.0)
    assert np.all(tau[4:] > 0)
    # Releasing to zero motor force: friction alone holds at most f_s e^{mu phi}.
    assert np.all(np.asarray(TUBES.input_force(jnp.asarray(STATIC_FRICTION) * 0.9, True)) == 0.0)


def test_gradients_against_finite_differences():
    # d tau / d (f_s, mu, F): exact derivative vs central differences (h = 1e-6, error
    # O(h^2) ~ 1e-12 relative on a smooth exponential).
    force = 12.0

    def tau(params):
        t = GuideTubes(params[:1], params[1:2], PHI[:1])
        return t.delivered_tension(jnp.asarray([params[2]]))

    x = np.array([0.3, 0.4, force])
    jac = np.asarray(jax.jacfwd(tau)(jnp.asarray(x)))
    fd = central_difference(lambda p: np.asarray(tau(jnp.asarray(p))), x, 1e-6)
    np.testing.assert_allclose(jac, fd, rtol=1e-7)
    g = np.exp(0.4 * PHI[0])
    np.testing.assert_allclose(jac[0], [-1 / g, -(force - 0.3) * PHI[0] / g, 1 / g], rtol=1e-12)


def test_bad_parameters():
    with pytest.raises(ValueError, match="must be >= 0"):
        GuideTubes([-0.1], [0.2], [0.5])
    with pytest.raises(ValueError, match="vectors of one length"):
        GuideTubes([0.1, 0.2], [0.2], [0.5])
