"""The snake preset (CLI protocol), bad inputs, trajectory generators, CSV loading and
the work of forces (seed 003)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcontinuum as jc
from jaxcontinuum._trajectory import optimise_trajectory
from jaxcontinuum.cli._adapters import ADAPTERS as PRESETS
from jaxcontinuum.presets._snake import PAIRS
from jaxcontinuum.vertebra import (
    head_trajectory_3d,
    lateral_undulation,
    load_trajectory_csv,
    tip_xy,
    VertebraLoads,
    VertebraRobot,
    work_of_forces,
)

PRESET = PRESETS["snake"]


def _cases(t):
    n = len(t)
    return {
        "tensions": np.asarray(t, float),
        "tip_force": np.zeros((n, 3)),
        "tip_moment": np.zeros((n, 3)),
        "friction_sign": np.ones(n),
    }


def test_preset_build_actuation_report_and_projection():
    robot = PRESET.build()
    assert isinstance(robot, VertebraRobot) and robot.num_vertebrae == 8
    assert PRESET.jacobian_key == "tensions"
    assert [k.name for k in PRESET.case_keys][0] == "tensions"
    # Case 2 pulls both tendons of pair (1, 4): projected to the net pull on tendon 1.
    phi = PRESET.actuation(robot, _cases([[0.5, 0.0, 0.0, 0.0], [0.8, 0.0, 0.0, 0.3]]))
    # One solve per case (reusing the single-solve compilation of the model tests),
    # stacked into the batched outputs `report` takes, as solve_batch returns them.
    sols = [jc.solve(robot, jax.tree_util.tree_map(lambda x, k=k: x[k], phi)) for k in range(2)]
    assert all(bool(s.converged) for s in sols)
    sol = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *sols)
    rep = PRESET.report(robot, sol.outputs)
    assert rep["tip_position"].shape == (2, 3)
    assert rep["tip_rotation"].shape == (2, 3, 3)
    assert rep["disk_positions"].shape == (2, 9, 3)
    np.testing.assert_allclose(rep["disk_positions"][:, -1], rep["tip_position"])
    np.testing.assert_allclose(rep["applied_tensions"][1], [0.5, 0, 0, 0], atol=1e-15)
    assert list(rep["antagonistic_projected"]) == [False, True]
    # The projected case is the same robot state as pulling 0.5 N on tendon 1 alone.
    np.testing.assert_allclose(rep["tip_position"][1], rep["tip_position"][0], atol=1e-12)
    # Rotations are orthonormal.
    R = rep["tip_rotation"]
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    # Tendon 1 (+x) bends the tip towards +x (seed numbering, eq. 5 with pairs 1-4, 2-3).
    assert rep["tip_position"][0, 0] > 0.02 and abs(rep["tip_position"][0, 1]) < 1e-12
    backbone, disks = PRESET.shape(sol.outputs, 0)
    np.testing.assert_allclose(backbone[-1], disks[-1], atol=1e-14)


def test_preset_sample_follows_the_seed_scan():
    robot = PRESET.build()
    a = PRESET.sample(robot, 50, 3)
    b = PRESET.sample(robot, 50, 3)
    np.testing.assert_array_equal(a["tensions"], b["tensions"])
    t = a["tensions"]
    assert t.shape == (50, 4) and np.all(t >= 0) and np.all(t <= 1.2)
    for i, j in PAIRS:  # the antagonistic rule, eqs. 49-50
        assert np.all((t[:, i] == 0) | (t[:, j] == 0))


def test_bad_inputs_raise_clear_errors():
    robot = PRESET.build()
    with pytest.raises(ValueError, match="must be >= 0"):
        PRESET.actuation(robot, _cases([[0.5, -0.1, 0, 0]]))
    with pytest.raises(ValueError, match="must be >= 0"):
        VertebraLoads(jnp.array([0.1, -1.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="friction_sign"):
        VertebraLoads(jnp.zeros(4), friction_sign=2.0)
    kw = dict(lengths=[0.02, 0.02], stiffness=0.1, tendon_offset=0.01)
    for bad in (0.0, -0.1, [[0.1, 0.1], [0.1, 0.0]]):
        with pytest.raises(ValueError, match="zero or negative width"):
            VertebraRobot(**kw, limits=bad)
    with pytest.raises(ValueError, match="lengths"):
        VertebraRobot(lengths=[0.02, -0.01], stiffness=0.1, tendon_offset=0.01)
    with pytest.raises(ValueError, match="antagonistic_pairs"):
        VertebraRobot(**kw, antagonistic_pairs=((0, 0),))
    with pytest.raises(ValueError, match="environment"):
        jc.presets.snake("space")


def test_trajectory_generators_and_csv(tmp_path):
    two = lateral_undulation(0.05)
    np.testing.assert_allclose(two, [[0.05, 0.0], [-0.05, 0.0]])
    traj = head_trajectory_3d()
    assert traj.shape == (241, 2)
    np.testing.assert_allclose(traj[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(np.abs(traj).max(0), [0.05, 0.015], rtol=1e-3)
    path = tmp_path / "t.csv"
    path.write_text("t,y,x\n0,1.5,2\n1,-3,4.25\n")
    np.testing.assert_allclose(load_trajectory_csv(path, scale=1e-3), [[2e-3, 1.5e-3], [4.25e-3, -3e-3]])
    with pytest.raises(ValueError, match="no column 'z'"):
        load_trajectory_csv(path, columns=("x", "z"))
    path.write_text("x,y\n1,oops\n")
    with pytest.raises(ValueError, match="line 2"):
        load_trajectory_csv(path)


def test_work_of_forces_closed_forms():
    # Constant force along a straight path: W = F . (d_end - d_start), in steps.
    d = np.linspace([0, 0, 0], [0.03, 0.0, 0.04], 7)
    f = np.tile([[0.2, 0.0, 0.0], [0.0, 0.0, -0.1], [0.0, 0.0, 0.0], [0.1, 0.0, 0.0]], (7, 1, 1))
    out = work_of_forces(d, f)
    np.testing.assert_allclose(out["equivalent_force"][0], [0.3, 0.0, -0.1])
    np.testing.assert_allclose(out["total_work"], 0.3 * 0.03 - 0.1 * 0.04, rtol=1e-14)
    # A force growing linearly along x: the trapezoid rule is exact, W = k x^2 / 2.
    x = np.linspace(0.0, 0.05, 11)
    d = np.stack([x, 0 * x, 0 * x], 1)
    F = np.stack([4.0 * x, 0 * x, 0 * x], 1)
    np.testing.assert_allclose(work_of_forces(d, F, rule="trapezoid")["total_work"], 2.0 * 0.05**2, rtol=1e-13)
    back = work_of_forces(d[::-1], F[::-1], rule="trapezoid")
    assert back["energy"] == pytest.approx(2.0 * 0.05**2) and back["total_work"] < 0
    with pytest.raises(ValueError, match="rule"):
        work_of_forces(d, F, rule="simpson")


def test_bad_optimiser_inputs():
    with pytest.raises(ValueError, match="lower bound 0"):
        optimise_trajectory(
            jc.presets.snake(),
            np.zeros((1, 2)),
            VertebraLoads,
            tip_xy,
            num_actuators=4,
            upper=2.5,
            lower=0.1,
            pairs=PAIRS,
        )
    with pytest.raises(ValueError, match="upper > lower"):
        optimise_trajectory(
            jc.presets.snake(), np.zeros((1, 2)), VertebraLoads, tip_xy, num_actuators=4, upper=0.0, pairs=PAIRS
        )
    with pytest.raises(ValueError, match="NaN"):
        optimise_trajectory(
            jc.presets.snake(),
            np.array([[np.nan, 0.0]]),
            VertebraLoads,
            tip_xy,
            num_actuators=4,
            upper=2.5,
            pairs=PAIRS,
        )
    with pytest.raises(ValueError, match="distinct"):
        optimise_trajectory(
            jc.presets.snake(),
            np.zeros((1, 2)),
            VertebraLoads,
            tip_xy,
            num_actuators=4,
            upper=2.5,
            pairs=((0, 3), (3, 2)),
        )


# ---- tendon lengths and pulley angles (issue 28) ------------------------------------


def _chords_closed_form(u, lengths, r, a):
    """Chord of a tendon at angle `a`, offset `r` across each joint bent by `u = (ux, uy)`:
    the arc of angle `theta = |u|` and radius `l / theta` towards `phi`,
    `(cos phi, sin phi) = (uy, -ux) / theta`; the hole sits `r cos(a - phi)` towards the
    centre of curvature, so the chord is `2 sin(theta / 2) (l / theta - r cos(a - phi))`."""
    theta = np.hypot(u[:, 0], u[:, 1])
    phi = np.arctan2(-u[:, 0], u[:, 1])
    return 2 * np.sin(theta / 2) * (lengths / theta - r * np.cos(a - phi))


def test_tendon_lengths_straight_and_closed_form_bends():
    from jaxcontinuum.presets._snake import LENGTHS, TENDON_ANGLES, TENDON_OFFSET

    robot = jc.presets.snake(stops=False)  # outputs would clip the angles to the stops
    v = robot.num_vertebrae
    straight = np.asarray(robot.tendon_lengths(jnp.zeros((v, 2))))
    np.testing.assert_allclose(straight, LENGTHS.sum(), rtol=0, atol=1e-15)
    phi = VertebraLoads(np.zeros(4))
    out = robot.outputs(jnp.zeros(2 * v), phi)
    np.testing.assert_allclose(out.tendon_lengths, LENGTHS.sum(), atol=1e-15)
    np.testing.assert_array_equal(out.tendon_displacements, 0.0)
    # Planar bend, every joint by the same angle q towards +x (u = (0, q)).
    for q in (1e-3, 0.1, 0.5):
        u = np.tile([0.0, q], (v, 1))
        expected = [np.sum(_chords_closed_form(u, LENGTHS, TENDON_OFFSET, a)) for a in TENDON_ANGLES]
        np.testing.assert_allclose(robot.tendon_lengths(jnp.asarray(u)), expected, rtol=0, atol=1e-15)
        # The pair's displacements differ by sum 2 sin(q/2) (2 r) (holes at +-r from the
        # backbone chord), whatever the backbone's own chord.
        d = LENGTHS.sum() - np.asarray(expected)
        np.testing.assert_allclose(d[0] - d[3], 4 * v * TENDON_OFFSET * np.sin(q / 2), rtol=1e-12)
        out = robot.outputs(jnp.asarray(u.reshape(-1)), phi)
        np.testing.assert_allclose(out.tendon_displacements, d, rtol=0, atol=1e-15)
        assert out.tendon_displacements[0] > 0 > out.tendon_displacements[3]  # inside pulled in
    # A general bend (each joint its own direction) against the per-joint closed form.
    u = np.random.default_rng(0).uniform(-0.3, 0.3, (v, 2))
    expected = [np.sum(_chords_closed_form(u, LENGTHS, TENDON_OFFSET, a)) for a in TENDON_ANGLES]
    np.testing.assert_allclose(robot.tendon_lengths(jnp.asarray(u)), expected, rtol=0, atol=1e-15)
    # Holes at different offsets on neighbouring disks: the straight chord is slanted.
    r = np.linspace(12e-3, 9e-3, v + 1)
    tapered = VertebraRobot(LENGTHS, 1.0, tendon_offset=r)
    np.testing.assert_allclose(
        tapered.tendon_lengths(jnp.zeros((v, 2))), np.sum(np.hypot(LENGTHS, np.diff(r))), rtol=1e-14
    )


@pytest.mark.parametrize("twist", [False, True])
def test_tendon_length_gradient_is_the_virtual_work_moment_arm(twist):
    """Second formulation: `generalized_forces` sums the tendon's forces on the disks
    (eqs. 14-16) through the arc Jacobians; for one frictionless tendon of unit tension
    that is `-dl/du` of our length, by autodiff (gravity cancels in the difference)."""
    robot = jc.presets.snake("air", friction=False, twist=twist)
    dof = robot.dof
    u = jnp.asarray(np.random.default_rng(1).uniform(-0.25, 0.25, (robot.num_vertebrae, dof)))
    grad = jax.jacfwd(robot.tendon_lengths)(u)  # (tendons, v, dof)
    q0 = robot.generalized_forces(u, VertebraLoads(np.zeros(4)))
    for c in range(4):
        q = robot.generalized_forces(u, VertebraLoads(np.eye(4)[c]))
        np.testing.assert_allclose(q - q0, -grad[c], rtol=0, atol=1e-12)
        assert np.abs(grad[c]).max() > 1e-3  # a moment arm of about r_c = 12 mm


def test_pulley_angles():
    from jaxcontinuum.vertebra import pulley_angles

    d = np.array([1e-3, -2e-3, 0.0])
    np.testing.assert_allclose(pulley_angles(d, 5e-3), [0.2, -0.4, 0.0], rtol=1e-15)
    np.testing.assert_allclose(pulley_angles(d, np.array([5e-3, 1e-2, 1.0])), [0.2, -0.2, 0.0], rtol=1e-15)
    np.testing.assert_allclose(jax.jit(pulley_angles)(d, 5e-3), [0.2, -0.4, 0.0], rtol=1e-15)
    for bad in (0.0, -1e-3, np.nan, np.inf):
        with pytest.raises(ValueError, match=f"pulley_radius must be positive and finite.*{bad}"):
            pulley_angles(d, bad)
