"""The gravity option of `ftdcr_v4_calibration` (issue #8): the fitted gravity vector's
derivative (implicit function theorem) against central differences at gravity = 0 (where
`rod._integrate.scales` takes L1 norms of gravity) and away from it, and its recovery from
synthetic tip data within its standard errors.

Slow (the 3-segment solve and its IFT Jacobian compile: 6 min at load 7.7 on the shared
2-core machine, most of it compilation), kept as small as possible: 2 RK4 steps per segment, no friction, 6 actuations, only the
gravity vector fitted (the other parameters stay at their priors, which are also the
truth), and one compiled solve and Jacobian shared by every test (the module fixture's
system, parameter list and budgets are the ones `calibrate` uses).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcontinuum._calibrate import _jacobian, _make_params, _residuals, calibrate
from jaxcontinuum.presets._ftdcr_v4 import DENSITY, ftdcr_v4_calibration
from jaxcontinuum.rod import DisplacementLoads

NOISE = 20e-6  # m, motion-capture-like noise
STEPS = (16, 8)  # calibrate's default (max_steps, max_continuation_steps): shares its compile
G_TRUE = np.array([2.0, -4.0, -8.5])  # m/s^2, a tilted, mostly hanging mount (|g| = 9.6)


@pytest.fixture(scope="module")
def setup():
    system, params, bounds, scales = ftdcr_v4_calibration(friction=False, steps_per_segment=2, gravity=True)
    params = {"gravity": params["gravity"]}
    plist = _make_params(system, params, bounds, scales)
    keep = ((True,) * 3,)
    # Bends of every segment in several directions: pulls up to 4 mm, some tendons slack.
    rng = np.random.default_rng(0)
    n = 6
    d = np.where(rng.random((n, 9)) < 0.3, -1e-3, rng.uniform(0.0, 4e-3, (n, 9)))
    z = jnp.zeros((n, 9))
    phi = DisplacementLoads(jnp.asarray(d), z, z, jnp.zeros((n, 3)), jnp.zeros((n, 3)))
    guess = jax.vmap(system.model.initial_guess)(phi)
    w = np.ones(n)
    # Gravity is free with scale 1 m/s^2 and prior 0, so z = g [m/s^2].
    _, clean, _, ok = _residuals(system, plist, keep, jnp.asarray(G_TRUE), phi, guess, np.zeros((n, 3)), w, STEPS)
    assert np.all(np.asarray(ok))
    meas = np.asarray(clean) + NOISE * np.random.default_rng(1).standard_normal((n, 3))
    return system, params, bounds, scales, plist, keep, phi, guess, meas, w


def test_default_has_no_gravity_parameter():
    """gravity=False (the default) keeps the weightless robot and no gravity parameter."""
    system, params, _, scales = ftdcr_v4_calibration()
    assert "gravity" not in params and "gravity" not in scales
    assert all(float(s.density) == 0.0 for s in system.model.robot.segments)
    np.testing.assert_array_equal(system.model.robot.gravity, 0.0)
    system_g, params_g, _, _ = ftdcr_v4_calibration(gravity=True)
    assert all(float(s.density) == DENSITY for s in system_g.model.robot.segments)
    np.testing.assert_array_equal(params_g["gravity"](system_g), 0.0)  # starts at zero


@pytest.mark.slow
@pytest.mark.parametrize("g0", [np.zeros(3), np.array([1.0, -3.0, 5.0])], ids=["zero", "nonzero"])
def test_gravity_jacobian_vs_central_differences(setup, g0):
    system, _, _, _, plist, keep, phi, guess, meas, w = setup
    z = jnp.asarray(g0)
    jac, _ = _jacobian(system, plist, keep, z, phi, guess, meas, w, STEPS)
    jac = np.asarray(jac)

    def res(zz):
        return np.asarray(_residuals(system, plist, keep, jnp.asarray(zz), phi, guess, meas, w, STEPS)[0])

    # h = 0.1 m/s^2 on |g| ~ 10: the tip is smooth in g (weight ~ 0.3 N/m against
    # EI / L^2 ~ 0.07 N), truncation ~ h^2 |d3p/dg3| ~ 1e-2 * (a few um per (m/s^2)^3
    # at most); the solves converge to a 1e-9 relative residual (~1e-12 m at the tip),
    # negligible against h * dp/dg ~ 1e-5 m. A wrong IFT term (e.g. a missing
    # dependence of the residual or of its scale on g) changes entries by O(1).
    h = 0.1
    assert np.abs(jac).max() > 1e-5  # the tip does move with gravity: m per m/s^2
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        fd = (res(g0 + e) - res(g0 - e)) / (2 * h)
        np.testing.assert_allclose(jac[:, i], fd, rtol=1e-3, atol=1e-3 * np.abs(jac).max(), err_msg=str(i))


@pytest.mark.slow
def test_gravity_recovered_within_standard_errors(setup):
    system, params, bounds, scales, _, _, phi, _, meas, _ = setup
    res = calibrate(
        system, phi, meas, params, bounds={}, scales={"gravity": scales["gravity"]}, max_iterations=6, verbose=False
    )
    assert res.unidentifiable == {}
    g, se = np.asarray(res.values["gravity"]), np.asarray(res.std_errors["gravity"])
    assert np.all(np.isfinite(se)) and np.all(se > 0)
    # 3 entries: a 4-sigma miss has a probability ~2e-4 with correct standard errors (fixed
    # seed: deterministic); the standard errors are small against |g| (identifiable).
    assert np.all(np.abs(g - G_TRUE) < 4 * se), (g, se)
    assert np.all(se < 0.5)
    # The residual is at the noise level (3D rms per sample ~ sqrt(3) x 20 um).
    assert res.train_rmse_raw_mm < 2.0 * np.sqrt(3) * NOISE * 1e3
