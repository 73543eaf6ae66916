"""Motion-capture CSV loading (jaxcontinuum._data) and the calibration's input checks.
No equilibrium is solved here (fast)."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from jaxcontinuum._calibrate import aligned_rmse, calibrate, rotation_vector_to_matrix
from jaxcontinuum._data import load_motion_csv, motion_direction, pattern_family
from jaxcontinuum.cli._adapters._rod import FTDCR_V4
from jaxcontinuum.presets import ftdcr_v4, ftdcr_v4_calibration
from jaxcontinuum.rod import DisplacementLoads

DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "opencr-ftdcr-v4"
TRAIN = DATA / "tdcr_sysid_20260511-183002_train.csv"
VAL = DATA / "tdcr_sysid_20260511-183002_val.csv"
needs_data = pytest.mark.skipif(not TRAIN.exists(), reason=f"opencr-ftdcr-v4 data not found at {DATA}")

HEADER = "timestamp,pattern_label," + ",".join(f"servo_{i}_mm" for i in range(1, 10)) + ",tip_x,tip_y,tip_z"


def _write(tmp_path, header, rows):
    p = tmp_path / f"case{len(list(tmp_path.iterdir()))}.csv"
    p.write_text(header + "\n" + "\n".join(rows) + "\n")
    return p


def _row(tip=(1.0, 2.0, 188.0), servo=0.5, label="rep1_seg1_dir0"):
    return ",".join(["0.0", label] + [str(servo)] * 9 + [str(t) for t in tip])


@needs_data
def test_real_data_loads_in_si():
    tr = load_motion_csv(TRAIN, num_inputs=9)
    va = load_motion_csv(VAL, num_inputs=9)
    # README: 1620 training and 443 validation rows, tip at rest z ~ 188 mm.
    assert len(tr) == 1620 and len(va) == 443
    assert tr.inputs.shape == (1620, 9) and tr.points.shape == (1620, 3)
    assert tr.points[0, 2] == pytest.approx(0.187961009)
    assert tr.inputs[1, 0] == pytest.approx(-0.690291e-3)
    assert tr.columns[0] == "servo_4_mm" and tr.skipped_rows == []
    # Servo displacements of the recording stay within a few cm.
    assert np.abs(tr.inputs).max() < 0.03
    fams = {pattern_family(p) for p in va.patterns}
    assert fams == {"all3_same", "all3_scurve", "all3_spiral"}


def test_missing_extra_columns_units_nan(tmp_path):
    ok = _write(tmp_path, HEADER, [_row(), _row()])
    d = load_motion_csv(ok, num_inputs=9)
    np.testing.assert_allclose(d.points[0], [1e-3, 2e-3, 0.188])
    with pytest.raises(ValueError, match=r"missing column\(s\) \['tip_z'\]"):
        load_motion_csv(_write(tmp_path, HEADER.replace(",tip_z", ""), [_row()[: _row().rindex(",")]]))
    with pytest.raises(ValueError, match=r"unexpected column\(s\) \['temperature'\]"):
        load_motion_csv(_write(tmp_path, HEADER + ",temperature", [_row() + ",20"]))
    with pytest.raises(ValueError, match="robot has 6"):
        load_motion_csv(ok, num_inputs=6)
    # A tip 1000 times too far (a file in micrometres): a unit mistake, said so.
    with pytest.raises(ValueError, match="unit mistake"):
        load_motion_csv(_write(tmp_path, HEADER, [_row(tip=(1e3, 2e3, 188e3))] * 2))
    # A tip given in metres in the mm columns: also a unit mistake.
    with pytest.raises(ValueError, match="unit mistake"):
        load_motion_csv(_write(tmp_path, HEADER, [_row(tip=(0.001, 0.002, 0.188))] * 2))
    # NaN rows are skipped and reported.
    rows = [_row(), _row(tip=("nan", 2.0, 188.0)), _row(), _row(servo="")]
    with pytest.warns(UserWarning, match="skipped 2 row"):
        d = load_motion_csv(_write(tmp_path, HEADER, rows))
    assert len(d) == 2 and d.skipped_rows == [2, 4]
    with pytest.raises(ValueError, match="non-numeric"):
        load_motion_csv(_write(tmp_path, HEADER, [_row(servo="abc")]))


def test_generic_format(tmp_path):
    header = "input_0,input_1,x,y,z,pattern"
    p = _write(tmp_path, header, ["0.001,0.002,0.01,0.02,0.15,a", "0.0,0.0,0.0,0.0,0.16,b"])
    d = load_motion_csv(p, num_inputs=2)
    assert d.format == "generic"
    np.testing.assert_allclose(d.inputs[0], [0.001, 0.002])
    np.testing.assert_allclose(d.points[1], [0.0, 0.0, 0.16])
    assert list(d.patterns) == ["a", "b"]
    with pytest.raises(ValueError, match="without gaps"):
        load_motion_csv(_write(tmp_path, "input_0,input_2,x,y,z", ["0,0,0,0,0.1"]))


def test_motion_direction_and_metric():
    u = np.array([[0.0], [1e-3], [2e-3], [1e-3]])
    s = motion_direction(u)
    assert s[0, 0] == 0 and s[1, 0] > 0.999 and s[3, 0] < -0.999
    # The aligned RMSE removes a constant offset exactly.
    pts = np.random.default_rng(0).normal(size=(20, 3))
    assert aligned_rmse(pts + np.array([1.0, -2.0, 3.0]), pts) < 1e-12
    # Rodrigues: a quarter turn about z; the small-angle branch is orthonormal.
    R = np.asarray(rotation_vector_to_matrix(jnp.array([0.0, 0.0, np.pi / 2])))
    np.testing.assert_allclose(R @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-15)
    R = np.asarray(rotation_vector_to_matrix(jnp.array([1e-5, 0.0, 0.0])))
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)


def test_calibrate_bad_input():
    system, params, bounds, scales = ftdcr_v4_calibration()
    n = 3
    phi = DisplacementLoads(
        jnp.zeros((n, 9)), jnp.zeros((n, 9)), jnp.zeros((n, 9)), jnp.zeros((n, 3)), jnp.zeros((n, 3))
    )
    meas = np.tile([0.0, 0.0, 0.19], (n, 1))
    # 3 samples = 9 coordinates for 39 parameter entries.
    with pytest.raises(ValueError, match="fewer measurements than parameters"):
        calibrate(system, phi, meas, params, bounds=bounds, scales=scales, verbose=False)
    with pytest.raises(ValueError, match="shape"):
        calibrate(system, phi, meas[:2], params, bounds=bounds, scales=scales, verbose=False)
    bad = meas.copy()
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        calibrate(system, phi, bad, params, bounds=bounds, scales=scales, verbose=False)
    with pytest.raises(ValueError, match="not in params"):
        calibrate(system, phi, meas, params, bounds={"nope": "positive"}, verbose=False)
    with pytest.raises(ValueError, match="inside bounds"):
        calibrate(system, phi, meas, {"f": lambda s: s.model.friction}, bounds={"f": (0.1, 1.0)}, verbose=False)


def test_ftdcr_v4_preset_functions():
    robot = ftdcr_v4()
    assert robot.num_tendons == 9
    assert float(robot.robot.length) == pytest.approx(0.1865)  # README: 186.5 mm
    assert robot.robot.termination == (0, 0, 0, 1, 1, 1, 2, 2, 2)
    # Tendons of one segment are 120 degrees apart at 4.5 mm; group 0 starts at the twist.
    r = np.asarray(robot.robot.segments[0].routing.offsets(jnp.zeros(())))
    np.testing.assert_allclose(np.linalg.norm(r[:, :2], axis=1), 4.5e-3)
    ang = np.arctan2(r[:3, 1], r[:3, 0])
    np.testing.assert_allclose(np.cos(ang - (-3.034 - 2 * np.pi * np.arange(3) / 3 * -1)), 1.0, atol=1e-12)
    cases = {"tendon_displacements": np.array([[1e-3] * 9, [0.0] * 9]), "direction": np.zeros((2, 9))}
    phi = FTDCR_V4.actuation(robot, cases)
    assert phi.displacements.shape == (2, 9) and phi.tip_force.shape == (2, 3)
    with pytest.raises(ValueError, match="direction"):
        FTDCR_V4.actuation(robot, {"tendon_displacements": np.zeros((1, 9)), "direction": np.full((1, 9), 2.0)})
    s = FTDCR_V4.sample(robot, 4, 0)
    assert s["tendon_displacements"].shape == (4, 9)
    np.testing.assert_array_equal(FTDCR_V4.sample(robot, 4, 0)["tendon_displacements"], s["tendon_displacements"])


def test_servo_mappings_and_permutation():
    from jaxcontinuum.presets._ftdcr_v4 import ftdcr_v4_mappings, permute_loads

    two = ftdcr_v4_mappings()
    assert set(two) == {"given", "mirrored"}
    np.testing.assert_array_equal(two["given"], np.arange(9))
    # Mirrored: in every segment, position 0 stays and positions 1 and 2 swap.
    np.testing.assert_array_equal(two["mirrored"], [0, 2, 1, 3, 5, 4, 6, 8, 7])
    eight = ftdcr_v4_mappings(per_segment=True)
    assert len(eight) == 8 and len({tuple(p) for p in eight.values()}) == 8
    np.testing.assert_array_equal(eight["mirrored_1"], [0, 1, 2, 3, 5, 4, 6, 7, 8])
    np.testing.assert_array_equal(eight["mirrored_0_1_2"], two["mirrored"])
    # A mirror is a reflection of the pattern: model tendon j sits at twist + 2 pi j / 3,
    # and the column driving it would sit (in the given order) at 2 pi perm[j] / 3 past
    # the twist: the two angles are reflections of each other about the twist direction.
    j = np.arange(3)
    ang_tendon = 2 * np.pi * j / 3
    ang_column = 2 * np.pi * two["mirrored"][:3] / 3
    np.testing.assert_allclose(np.cos(ang_tendon + ang_column), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.sin(ang_tendon + ang_column), 0.0, atol=1e-12)
    d = jnp.arange(18.0).reshape(2, 9)
    phi = DisplacementLoads(d, 2 * d, -d, jnp.zeros((2, 3)), jnp.zeros((2, 3)))
    q = permute_loads(phi, two["mirrored"])
    np.testing.assert_array_equal(q.displacements[1], d[1, two["mirrored"]])
    np.testing.assert_array_equal(q.direction[0], -d[0, two["mirrored"]])
    with pytest.raises(ValueError, match="permutation"):
        permute_loads(phi, np.zeros(9, int))


def test_calibrate_command_bad_mapping(tmp_path):
    from jaxcontinuum.cli.calibrate import calibrate_command

    train = _write(tmp_path, HEADER, [_row(servo=0.1 * i) for i in range(20)])
    with pytest.raises(ValueError, match="mapping must be"):
        calibrate_command("ftdcr_v4", train, tmp_path / "out", mapping="sideways", verbose=False)
    with pytest.raises(ValueError, match="select must be"):
        calibrate_command("ftdcr_v4", train, tmp_path / "out", select="random", verbose=False)
    with pytest.raises(ValueError, match="internal_friction=True needs friction=True"):
        calibrate_command("ftdcr_v4", train, tmp_path / "out", friction=False, internal_friction=True, verbose=False)


def test_neighbour_guesses_follow_recorded_order():
    from jaxcontinuum._calibrate import _neighbour_guesses

    values = np.arange(5.0)[:, None] * np.ones((1, 2))
    ok = np.array([False, True, False, False, True])
    cold = -np.ones((5, 2))
    g, changed = _neighbour_guesses(values, ok, cold)
    # Sample 0 has no converged predecessor: the next one (1); 2 and 3 take 1; 1, 4 keep cold.
    np.testing.assert_array_equal(g[:, 0], [1.0, -1.0, 1.0, 1.0, -1.0])
    np.testing.assert_array_equal(changed, [True, False, True, True, False])
    g, changed = _neighbour_guesses(values, np.zeros(5, bool), cold)
    assert not changed.any() and np.all(g == cold)


def test_select_samples():
    from jaxcontinuum import select_samples

    # A recording that stays near the origin but for a few far excursions.
    rng = np.random.default_rng(0)
    p = rng.normal(scale=1e-3, size=(200, 3))
    far = np.array([17, 83, 150])
    p[far] += np.array([[0.1, 0, 0], [0, -0.1, 0], [0, 0, 0.1]])
    even = select_samples(p, 10)
    np.testing.assert_array_equal(even, np.linspace(0, 199, 10).astype(int))
    spread = select_samples(p, 10, "spread")
    assert spread.size == 10 and np.all(np.diff(spread) > 0)
    # Half evenly spaced, then the farthest rows first: the three excursions.
    assert set(np.linspace(0, 199, 5).astype(int)) <= set(spread)
    assert set(far) <= set(spread) and not set(far) & set(even)
    np.testing.assert_array_equal(select_samples(p, 500, "spread"), np.arange(200))
    with pytest.raises(ValueError, match="method"):
        select_samples(p, 10, "random")
    with pytest.raises(ValueError, match="integer >= 1"):
        select_samples(p, 0)
    with pytest.raises(ValueError, match="non-empty"):
        select_samples(np.zeros((0, 3)), 3)


def test_internal_friction_needs_friction():
    with pytest.raises(ValueError, match="internal_friction=True needs friction=True"):
        ftdcr_v4_calibration(friction=False, internal_friction=True)
    system, params, bounds, _ = ftdcr_v4_calibration(internal_friction=True)
    assert "internal_friction" in params and bounds["internal_friction"] == (0.0, 1.0)
    assert system.model.internal_friction.shape == (9,)
    assert ftdcr_v4().internal_friction is None


def test_motion_direction_with_memory():
    # Pull 1 mm, hold twice, release by one smoothing length (0.05 mm), hold, release far.
    u = np.array([0.0, 1.0, 1.0, 1.0, 0.95, 0.95, 0.0])[:, None] * 1e-3
    s = motion_direction(u, memory=True)
    e = np.exp(-1.0)
    expected = [0.0, 1 - np.exp(-20.0), 0, 0, 0, 0, 0]
    expected[2] = expected[3] = expected[1]  # holding keeps the state
    expected[4] = -1 + (expected[3] + 1) * e  # one smoothing length of release
    expected[5] = expected[4]
    expected[6] = -1 + (expected[5] + 1) * np.exp(-19.0)
    np.testing.assert_allclose(s[:, 0], expected, rtol=0, atol=1e-15)
    assert -0.3 < s[4, 0] < 0  # ln 2 smoothing lengths of reversal sweep it through 0
    # Without memory a hold has no direction.
    assert motion_direction(u)[2, 0] == 0.0
    # Columns are independent and the state stays in [-1, 1].
    rng = np.random.default_rng(1)
    w = np.cumsum(rng.normal(scale=0.1e-3, size=(200, 3)), axis=0)
    m = motion_direction(w, memory=True)
    assert np.all(np.abs(m) <= 1)
    np.testing.assert_allclose(m[:, 1], motion_direction(w[:, 1:2], memory=True)[:, 0])
