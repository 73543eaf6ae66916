"""The `takobot` preset: the numbers of the seed's tables, and its `Preset` for the CLI."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _takobot import REV, SLIDING, solve

from jaxcontinuum.cli._adapters import ADAPTERS as PRESETS
from jaxcontinuum.presets import takobot


def test_seed_numbers_in_si():
    r = takobot()
    assert (r.num_units, r.num_proximal) == (7, 3)  # sec. 4: 4 + 3 segments
    assert r.num_unknowns == 3 * 7 - 1  # sec. 4: "total number of equations 3n-1 is 20"
    np.testing.assert_allclose(r.segment_length, 0.035)  # Table 1
    np.testing.assert_allclose(r.spring_free_length, 0.060)  # Table 2
    np.testing.assert_allclose(r.spring_stiffness, 800.0)  # 0.8 N/mm
    np.testing.assert_allclose(r.pretension_stiffness, 1600.0)  # 1.6 N/mm
    np.testing.assert_allclose(r.lead, 0.006)  # sec. 2.3
    np.testing.assert_allclose(r.gravity, [0, 0, 9.80665])  # hanging robot, z down
    assert float(r.payload) == 0.0
    real = takobot(units=(5, 5))
    assert real.num_units == 10  # Table 1: 10 segments
    assert takobot(sliding=False).num_unknowns == 14


def test_pretension_at_rest():
    """12 N per distal wire at rest: k_p u_p0 / 2 with u_p0 = l_p / 2 = 15 mm (eqs. 13-14)."""
    s = solve(SLIDING, jnp.zeros(4))
    np.testing.assert_allclose(s.outputs.wire_tensions[:4], 12.0, atol=1e-9)


def test_preset_protocol():
    p = PRESETS["takobot"]
    assert p.name == "takobot" and p.jacobian_key == "motor_angles"
    (key,) = p.case_keys
    assert key.name == "motor_angles" and key.length(SLIDING) == 4 and key.unit == "rad"
    cases = {"motor_angles": np.array([[0.0, 0, 0, 0], [2 * REV, 0, 1 * REV, 0]])}
    phi = p.actuation(SLIDING, cases)
    assert phi.shape == (2, 4)
    sols = [solve(SLIDING, f) for f in phi]
    assert all(bool(s.converged) for s in sols)
    outs = jax.tree_util.tree_map(lambda *x: np.stack(x), *[s.outputs for s in sols])
    rep = p.report(SLIDING, outs)
    n = SLIDING.num_units
    assert rep["tip_position"].shape == (2, 3)
    assert rep["tip_rotation"].shape == (2, 3, 3)
    assert rep["disk_positions"].shape == (2, n + 1, 3)
    assert rep["wire_tensions"].shape == (2, 8) and rep["motor_torques"].shape == (2, 4)
    assert rep["slides"].shape == (2, n) and rep["status"].shape == (2,)
    np.testing.assert_allclose(rep["disk_positions"][:, -1], rep["tip_position"])
    np.testing.assert_allclose(p.tip_position(sols[1].outputs), sols[1].outputs.tip_position)
    backbone, discs = p.shape(outs, 1)
    assert backbone.shape == (n + 2, 3) and discs.shape == (n + 1, 3)
    np.testing.assert_allclose(backbone[-1], rep["tip_position"][1])


def test_sample_is_reproducible_and_in_range():
    p = PRESETS["takobot"]
    a = p.sample(SLIDING, 16, 3)["motor_angles"]
    b = p.sample(SLIDING, 16, 3)["motor_angles"]
    assert a.shape == (16, 4)
    np.testing.assert_array_equal(a, b)
    assert np.all(np.abs(a) <= 6 * REV) and np.std(a) > REV
    assert not np.array_equal(a, p.sample(SLIDING, 16, 4)["motor_angles"])
    with pytest.raises(ValueError, match="n must be"):
        p.sample(SLIDING, -1, 0)
