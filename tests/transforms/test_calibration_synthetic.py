"""Synthetic recovery and gradients of `jaxcontinuum._calibrate.calibrate`.

Data are generated from known parameters plus Gaussian noise; the fit must land within
4 standard errors of the truth for every fitted entry (with <= 9 entries, a 4-sigma miss
has a probability below 6e-4 per test if the standard errors are right, and a fixed seed
makes the test deterministic; a wrong Jacobian or a wrong standard error fails it), and
the loss gradient of the LM (J^T r, by forward mode through the implicit function
theorem) must match central differences of the loss. Slow: each model compiles a
vmapped solve and its Jacobian (minutes on a loaded 2-core machine).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcontinuum as jc
from jaxcontinuum._calibrate import _jacobian, _make_params, _residuals, calibrate, MountedModel
from jaxcontinuum.rod import (
    DisplacementControlledRobot,
    DisplacementLoads,
    FlexibleSegment,
    straight,
    TendonRobot,
)

pytestmark = pytest.mark.slow
NOISE = 20e-6  # m, motion-capture-like noise


def _rod_system(k, d0, t):
    seg = FlexibleSegment(
        length=0.1,
        youngs_modulus=50e9,
        shear_modulus=50e9 / 2.6,
        outer_radius=0.5e-3,
        routing=straight(4.5e-3, np.array([0.0, 2 * np.pi / 3, 4 * np.pi / 3])),
        num_disks=1,
        steps_per_disk=3,
    )
    rod = TendonRobot(segments=(seg,), termination=(0, 0, 0), disk_gravity="averaged")
    model = DisplacementControlledRobot(rod, np.asarray(k, float), np.asarray(d0, float), np.zeros(3))
    return MountedModel(model, base_translation=np.asarray(t, float), marker_offset=np.array([0, 0, 8e-3]))


ROD_PARAMS = {
    "stiffness": lambda s: s.model.stiffness,
    "offset": lambda s: s.model.offset,
    "base_translation": lambda s: s.base_translation,
}
ROD_BOUNDS = {"stiffness": "positive"}
ROD_SCALES = {"offset": 1e-3, "base_translation": 1e-3}


def _data(system, phi, seed):
    sol = jax.vmap(lambda p: jc.solve(system.model, p))(phi)
    assert np.all(sol.converged)
    clean = np.asarray(jax.vmap(system.predict)(sol.outputs))
    return clean + NOISE * np.random.default_rng(seed).standard_normal(clean.shape)


@pytest.fixture(scope="module")
def rod_fit():
    truth = _rod_system([2000.0, 1500.0, 2500.0], [0.3e-3, 0.1e-3, 0.5e-3], [1e-3, -2e-3, 0.5e-3])
    n = 12
    # Each tendon released (slack) with probability 0.4, else pulled by 0..3 mm. Slack
    # tendons are what separates the zero offsets: with all three taut, equal tension
    # changes (offset shifts c_i with k_i c_i equal) do not bend the rod (120-degree
    # pattern), only the slack-taut switch reveals them (a fit on all-taut data drifted
    # along that direction by 0.5-0.8 mm).
    rng = np.random.default_rng(1)
    d = np.where(rng.random((n, 3)) < 0.4, -2e-3, rng.uniform(0.0, 3e-3, (n, 3)))
    z = np.zeros((n, 3))
    phi = DisplacementLoads(jnp.asarray(d), jnp.asarray(z), jnp.asarray(z), jnp.asarray(z), jnp.asarray(z))
    meas = _data(truth, phi, 2)
    start = _rod_system([1000.0] * 3, [0.0] * 3, [0.0] * 3)
    res = calibrate(
        start, phi, meas, ROD_PARAMS, bounds=ROD_BOUNDS, scales=ROD_SCALES, max_iterations=20, verbose=False
    )
    return truth, start, phi, meas, res


def test_rod_recovery_within_standard_errors(rod_fit):
    truth, _, _, _, res = rod_fit
    assert res.unidentifiable == {}
    for name, where in ROD_PARAMS.items():
        true = np.asarray(where(truth))
        err = np.abs(res.values[name] - true)
        assert np.all(np.isfinite(res.std_errors[name])), name
        assert np.all(err <= 4 * res.std_errors[name]), (name, res.values[name], true, res.std_errors[name])
    # The residual is at the noise level: per-sample 3D rms ~ sqrt(3) x 20 um.
    assert res.train_rmse_raw_mm < 2.0 * np.sqrt(3) * NOISE * 1e3


def test_loss_gradient_vs_central_differences(rod_fit):
    _, start, phi, meas, _ = rod_fit
    plist = _make_params(start, ROD_PARAMS, ROD_BOUNDS, ROD_SCALES)
    keep = tuple((True,) * int(np.prod(p.shape)) for p in plist)  # as calibrate passes it
    z = jnp.asarray(0.1 * np.random.default_rng(3).standard_normal(9))
    guess = jax.vmap(start.model.initial_guess)(phi)
    w = np.ones(meas.shape[0])
    jac, (r, *_) = _jacobian(start, plist, keep, z, phi, guess, meas, w, (16, 8))
    grad = np.asarray(jac).T @ np.asarray(r)

    def loss(zz):
        rr = _residuals(start, plist, keep, jnp.asarray(zz), phi, guess, meas, w, (16, 8))[0]
        return 0.5 * float(np.sum(np.asarray(rr) ** 2))

    # z is dimensionless (log / scaled by 1 mm). h = 1e-4: truncation ~h^2 ~ 1e-8 relative;
    # the loss is evaluated at equilibria solved to a 1e-9 dimensionless residual, which
    # perturbs it by ~|r| 1e-9 L and its difference quotient by ~1e-10 / h, below 1e-5 of
    # the gradient here.
    h = 1e-4
    for i in range(9):
        e = np.zeros(9)
        e[i] = h
        fd = (loss(z + e) - loss(z - e)) / (2 * h)
        assert fd == pytest.approx(grad[i], rel=1e-5, abs=1e-6 * np.abs(grad).max()), i


def test_unidentifiable_parameter_is_reported(rod_fit):
    """Friction with no motion direction in the data has no effect: reported, not fitted."""
    _, start, phi, meas, _ = rod_fit
    params = dict(ROD_PARAMS, friction=lambda s: s.model.friction)
    res = calibrate(
        start,
        phi,
        meas,
        params,
        bounds=dict(ROD_BOUNDS, friction=(-1.0, 1.0)),
        scales=ROD_SCALES,
        max_iterations=1,
        verbose=False,
    )
    assert {"friction[0]", "friction[1]", "friction[2]"} <= set(res.unidentifiable)
    assert all("no effect" in res.unidentifiable[f"friction[{i}]"] for i in range(3))
    assert np.all(np.isnan(res.std_errors["friction"]))
    np.testing.assert_array_equal(res.values["friction"], 0.0)


def test_takobot_recovery():
    from jaxcontinuum.presets import takobot

    truth = MountedModel(takobot(sliding=False, units=(2, 1)))
    truth = jax.tree_util.tree_map(lambda x: x, truth)
    import equinox as eqx

    k_true = float(truth.model.spring_stiffness) * 1.3
    truth = eqx.tree_at(lambda s: s.model.spring_stiffness, truth, jnp.asarray(k_true))
    truth = eqx.tree_at(lambda s: s.base_translation, truth, jnp.array([2e-3, -1e-3, 0.0]))
    n = 8
    phi = jnp.asarray(np.random.default_rng(4).uniform(-6 * np.pi, 6 * np.pi, (n, 4)))
    meas = _data(truth, phi, 5)
    start = eqx.tree_at(lambda s: s.model.spring_stiffness, truth, jnp.asarray(k_true / 1.3))
    start = eqx.tree_at(lambda s: s.base_translation, start, jnp.zeros(3))
    params = {"k": lambda s: s.model.spring_stiffness, "t": lambda s: s.base_translation}
    res = calibrate(
        start, phi, meas, params, bounds={"k": "positive"}, scales={"t": 1e-3}, max_iterations=15, verbose=False
    )
    assert abs(res.values["k"] - k_true) <= 4 * res.std_errors["k"]
    assert np.all(np.abs(res.values["t"] - [2e-3, -1e-3, 0.0]) <= 4 * res.std_errors["t"])


def test_optax_steps_leave_a_failed_sample_out(rod_fit):
    """`method="optax"` descends with the implicit-function gradient `J^T r / n`, whose
    rows of a sample whose solve fails are zero: one unsolvable sample (a tendon pulled
    in by 1 m on a 0.1 m rod) neither stops the fit nor makes the parameters NaN (reverse
    mode through that solve would give NaN to every shared parameter). Same shapes as the
    fixture's fit, so its compiled programs are reused."""
    _, start, phi, meas, res = rod_fit
    import equinox as eqx
    import optax

    bad = eqx.tree_at(lambda p: p.displacements, phi, phi.displacements.at[0].set(jnp.array([1.0, 0.0, 0.0])))

    fit = calibrate(
        start,
        bad,
        meas,
        ROD_PARAMS,
        bounds=ROD_BOUNDS,
        scales=ROD_SCALES,
        method="optax",
        optimizer=optax.adam(0.05),
        max_iterations=30,
        verbose=False,
    )
    assert not fit.converged_train[0] and np.all(fit.converged_train[1:])
    for name in ROD_PARAMS:
        assert np.all(np.isfinite(fit.values[name])), name
    costs = [c for _, c, _, _ in fit.history]
    # Adam at a step of 0.05 in the scaled parameters: the cost of the 11 solvable
    # samples falls from 7.4e-4 to 1.9e-5 m^2 in 30 steps (measured); a tenth is the bar.
    assert costs[-1] < 0.1 * costs[0], costs
