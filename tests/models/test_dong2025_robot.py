"""The whole robot of seed 001 (`dong2025`): equilibrium of the coupled segments with
friction, disk and shaft weights and the wrist; the preset's CLI functions; bad input.

One compiled structure for the whole module: `dong2025(steps_per_disk=2)`. Robots that
differ only in array values (disk mass 0, no gravity) reuse its compilation."""

import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcontinuum as jc
from jaxcontinuum.cli._adapters._rod import DONG2025
from jaxcontinuum.presets._dong2025 import dong2025, TOTAL_LENGTH
from jaxcontinuum.rod import FlexibleSegment, RigidSegment, ShaftLoads


@pytest.fixture(scope="module")
def robot():
    return dong2025(steps_per_disk=2)


def loads(forces=(0.0,) * 6, angles=(0.0, 0.0, 0.0), tip_mass=0.0):
    return ShaftLoads(jnp.asarray(forces, float), jnp.asarray(angles, float), jnp.asarray(tip_mass, float))


def _simpson(x, y):
    """Composite Simpson over an odd number of equally spaced samples (axis 0)."""
    h = (x[-1] - x[0]) / (len(x) - 1)
    w = np.ones(len(x))
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    return h / 3.0 * np.tensordot(w, y, axes=(0, 0))


def imbalance(model, sol, phi):
    """Net external force [N] and moment about the base [N m] on spine + shafts + disks +
    wrist + payload: base reaction, shaft pulls at the base holes, the distributed weight
    of spine and shafts (Simpson over the integration nodes), disk weights, the rigid
    connection segment and the tip body at their centres of mass."""
    out = sol.outputs
    rod = model.rod
    g = np.asarray(rod.gravity)
    tau = np.asarray(out.tensions)
    pull = tau[:, None] * np.asarray(out.rod.base_tendon_tangents)
    x0 = np.asarray(rod.segments[0].routing.offsets(0.0))
    force = -np.asarray(out.rod.base_force) - pull.sum(0)
    moment = -np.asarray(out.rod.base_moment) - np.cross(x0, pull).sum(0)
    s, p, R = (np.asarray(a) for a in (out.rod.node_arclength, out.rod.node_positions, out.rod.node_rotations))
    prox, conn, dist = rod.segments
    n1 = prox.num_steps
    pieces = [(prox, slice(0, n1 + 1)), (dist, slice(n1 + 1, n1 + 2 + dist.num_steps))]
    for seg, sl in pieces:
        w = float(seg.density * seg.area) * g
        force = force + w * float(seg.length)
        moment = moment + _simpson(s[sl], np.cross(p[sl], w))
    disks = np.asarray(out.rod.disk_frames)[1:, :3, 3]
    wd = float(prox.disk_mass) * g
    force = force + len(disks) * wd
    moment = moment + np.cross(disks, wd).sum(0)
    c = p[n1] + R[n1] @ np.asarray(conn.center_of_mass)
    force = force + float(conn.mass) * g
    moment = moment + np.cross(c, float(conn.mass) * g)
    mass, com = (np.asarray(a) for a in model.tip_body(phi))
    c = np.asarray(out.rod.tip_position) + np.asarray(out.rod.tip_rotation) @ com
    force = force + mass * g
    moment = moment + np.cross(c, mass * g)
    return force, moment


CASES = {
    # (forces at the motors [N], shaft angles [rad], payload [kg]); section 4.4 of the seed.
    "unactuated": ((0.0,) * 6, (0.0, 0.0, 0.0), 0.0),
    "in-plane 5/2": ((0.0, 15.0, 0.0, 0.0, 26.0, 0.0), (0.0, 0.0, 0.0), 0.0),
    "out-of-plane 4/3/1, 20 g, pitched": ((5.0, 0.0, 8.0, 16.0, 0.0, 0.0), (1.0, 2 * np.pi, 0.5), 0.02),
}


def scale(model, phi, sol):
    """Force scale of a case [N]: shaft tensions plus the robot's whole weight."""
    mass, _ = model.tip_body(phi)
    weight = float(mass) * 9.81
    for seg in model.rod.segments:
        if isinstance(seg, FlexibleSegment):
            weight += float(seg.density * seg.area * seg.length + seg.num_disks * seg.disk_mass) * 9.81
        else:
            weight += float(seg.mass) * 9.81
    return float(np.sum(sol.outputs.tensions)) + weight


@pytest.mark.parametrize("name", list(CASES))
def test_global_equilibrium(robot, name):
    # Every external load on the robot balances, to the truncation error of RK4 at these
    # 7 mm steps: measured 6e-7 (unactuated) and 3.4e-6 (in-plane drive) of the force scale
    # (tensions + weight), falling 223- and 250-fold with 4x the steps (measured with
    # steps_per_disk=8: 9.3e-10 N and 4.2e-7 N; 4^4 = 256 for RK4), so it is the
    # integration error, not a missing load. A missing load would show at its own size: the
    # lightest, one disk, is 3.6e-2 of the unactuated scale. Moments: also the Simpson rule
    # over the nodes for the distributed weight, O(h^4) as well.
    phi = loads(*CASES[name])
    sol = jc.solve(robot, phi)
    assert sol.converged, name
    force, moment = imbalance(robot, sol, phi)
    f = scale(robot, phi, sol)
    assert np.max(np.abs(force)) < 1e-5 * f
    assert np.max(np.abs(moment)) < 1e-5 * f * TOTAL_LENGTH


def test_friction_enters_the_solve(robot):
    # The rod sees the tensions after the guide tubes: a frictionless robot driven with
    # exactly those tensions at its motors reaches the same shape (to the solver's
    # tolerance, 1e-9 of the scales: ~1e-10 m).
    phi = loads(*CASES["in-plane 5/2"])
    sol = jc.solve(robot, phi)
    ideal = eqx.tree_at(
        lambda r: (r.tubes.static_friction, r.tubes.friction_coefficient), robot, (jnp.zeros(6), jnp.zeros(6))
    )
    sol_ideal = jc.solve(ideal, eqx.tree_at(lambda p: p.shaft_forces, phi, sol.outputs.tensions))
    np.testing.assert_allclose(sol.outputs.rod.node_positions, sol_ideal.outputs.rod.node_positions, atol=1e-9)
    # ...and differs from the frictionless robot driven with the motor forces themselves
    # (friction costs 3.3 N on shaft 5 and 6.4 N on shaft 2: millimetres at the tip).
    sol_raw = jc.solve(ideal, phi)
    assert np.linalg.norm(sol_raw.outputs.rod.tip_position - sol.outputs.rod.tip_position) > 5e-3


def test_releasing_branch_full_solve(robot):
    # The whole robot through the releasing branch of the capstan law: shafts 2 and 5 are
    # paid out at the motor forces of the pulled case. Friction now holds the tension
    # *above* the motor force, (F + f_s) e^{mu phi}, instead of below it, so (1) the rod
    # sees exactly those tensions (second formulation: the frictionless robot driven by
    # them reaches the same shape, to the solver's tolerance, ~1e-10 m), and (2) the same
    # motor forces give a different shape pulling and releasing (the hysteresis of the
    # guide tubes: releasing over pulling tension is (F + f_s) / (F - f_s) e^{2 mu phi}).
    forces, angles, mass = CASES["in-plane 5/2"]
    releasing = jnp.array([False, True, False, False, True, False])
    phi = ShaftLoads(jnp.asarray(forces), jnp.asarray(angles), jnp.asarray(mass), releasing)
    sol = jc.solve(robot, phi)
    assert sol.converged
    f = np.asarray(forces)
    fs, gain = np.asarray(robot.tubes.static_friction), np.asarray(robot.tubes.gain)
    expected = np.where(np.asarray(releasing), (f + fs) * gain, np.maximum(f - fs, 0.0) / gain)
    np.testing.assert_allclose(sol.outputs.tensions, expected, rtol=1e-14)
    ideal = eqx.tree_at(
        lambda r: (r.tubes.static_friction, r.tubes.friction_coefficient), robot, (jnp.zeros(6), jnp.zeros(6))
    )
    sol_ideal = jc.solve(ideal, loads(expected, angles, mass))
    np.testing.assert_allclose(sol.outputs.rod.node_positions, sol_ideal.outputs.rod.node_positions, atol=1e-9)
    pulled = jc.solve(robot, loads(forces, angles, mass))
    t_release, t_pull = np.asarray(sol.outputs.tensions), np.asarray(pulled.outputs.tensions)
    assert np.all(t_release[[1, 4]] > 1.2 * t_pull[[1, 4]])
    assert np.linalg.norm(sol.outputs.rod.tip_position - pulled.outputs.rod.tip_position) > 1e-3


def test_below_static_friction_no_motion(robot):
    # Forces at or below every tube's static friction: no shaft moves, no tension reaches
    # the robot, the shape is the unactuated one; the outputs say so.
    below = 0.9 * np.asarray(robot.tubes.static_friction)
    sol = jc.solve(robot, loads(below))
    sol0 = jc.solve(robot, loads())
    assert not np.any(np.asarray(sol.outputs.moving))
    np.testing.assert_array_equal(sol.outputs.tensions, 0.0)
    np.testing.assert_allclose(sol.outputs.rod.tip_position, sol0.outputs.rod.tip_position, atol=1e-12)
    # The preset warns, naming the case and the shafts.
    cases = {"shaft_forces": np.stack([below, np.zeros(6)]), "shaft_angles": np.zeros((2, 3)), "tip_mass": np.zeros(2)}
    with pytest.warns(UserWarning, match=r"static friction.*\(0, \[1, 2, 3, 4, 5, 6\]\)"):
        DONG2025.actuation(robot, cases)


def test_disk_gravity_and_payload_sag(robot):
    # Adding weight sags the horizontal robot further (gravity along -y): disks, then a
    # payload. The seed found neglecting disk weight an error of 20.56 % of L at most; with
    # our assumed disk, wrist and shaft masses the disks move some disk by 5-40 % of L.
    # (zeros_like keeps the leaves' dtype and weak type: the same compiled solve.)
    light = eqx.tree_at(
        lambda r: (r.rod.segments[0].disk_mass, r.rod.segments[2].disk_mass, r.rod.segments[1].mass),
        robot,
        (jnp.zeros_like(robot.rod.segments[0].disk_mass),) * 3,
    )
    with_disks = jc.solve(robot, loads())
    without = jc.solve(light, loads())
    loaded = jc.solve(robot, loads(tip_mass=0.02))
    y = [float(s.outputs.rod.tip_position[1]) for s in (without, with_disks, loaded)]
    assert y[0] > y[1] > y[2]
    err = np.max(
        np.linalg.norm(
            np.asarray(with_disks.outputs.rod.disk_frames[:, :3, 3])
            - np.asarray(without.outputs.rod.disk_frames[:, :3, 3]),
            axis=-1,
        )
    )
    assert 0.05 < err / TOTAL_LENGTH < 0.40


def test_wrist_pitch_moves_its_weight(robot):
    # The wrist's centre of mass moves with the pitch (its tip body is rebuilt per case):
    # the pitch that puts the wrist's weight further out horizontally (along world z,
    # from the flexible tip) must sag the robot more.
    pitches = np.deg2rad([-40.0, 0.0, 45.0])
    sag, lever = [], []
    for pitch in pitches:
        phi = loads(angles=(0.0, 0.0, pitch))
        sol = jc.solve(robot, phi)
        _, com = robot.tip_body(phi)
        sag.append(-float(sol.outputs.rod.tip_position[1]))
        lever.append(float((np.asarray(sol.outputs.rod.tip_rotation) @ np.asarray(com))[2]))
    assert len(set(np.round(lever, 6))) == 3
    np.testing.assert_array_equal(np.argsort(sag), np.argsort(lever))
    down = sol
    # The gripper frame is the flexible tip frame times eq. 5.
    T11 = np.eye(4)
    T11[:3, :3] = np.asarray(down.outputs.rod.tip_rotation)
    T11[:3, 3] = np.asarray(down.outputs.rod.tip_position)
    T = T11 @ np.asarray(robot.wrist.gripper_transform(jnp.asarray(np.deg2rad(45.0)), jnp.asarray(0.0)))
    np.testing.assert_allclose(down.outputs.gripper_frame, T, atol=1e-14)


@pytest.mark.parametrize(
    "phi, match",
    [
        (loads(forces=(1.0, -2.0, 0.0, 0.0, 0.0, 0.0)), "a shaft can pull, not push"),
        (loads(tip_mass=-0.01), "tip_mass must be finite and >= 0"),
        (loads(angles=(0.0, 0.0, np.deg2rad(50.0))), "pitch outside its range"),
        (loads(angles=(0.0, -1.0, 0.0)), "past closure"),
        (loads(angles=(0.0, 2 * np.pi * 5.0, 0.0)), "past full opening"),
    ],
)
def test_bad_input_in_solve(robot, phi, match):
    with pytest.raises(Exception, match=match):
        jax.block_until_ready(jc.solve(robot, phi).value)


def test_bad_input_in_preset_and_factory(robot):
    base = {"shaft_forces": np.zeros((2, 6)), "shaft_angles": np.zeros((2, 3)), "tip_mass": np.zeros(2)}
    bad = dict(base, tip_mass=np.array([0.0, -0.1]))
    with pytest.raises(ValueError, match="case 1: tip_mass"):
        DONG2025.actuation(robot, bad)
    bad = dict(base, shaft_angles=np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.deg2rad(-45.0)]]))
    with pytest.raises(ValueError, match="case 1: shaft_angles: pitch"):
        DONG2025.actuation(robot, bad)
    bad = dict(base, shaft_angles=np.array([[0.0, -0.5, 0.0], [0.0, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="case 0: shaft_angles: gripper command past closure"):
        DONG2025.actuation(robot, bad)
    with pytest.raises(ValueError, match="masses must be >= 0"):
        dong2025(wrist_mass=-1e-3)
    with pytest.raises(ValueError, match="masses must be >= 0"):
        dong2025(disk_mass=-1e-3)


def test_preset_functions(robot):
    model = DONG2025.build()
    assert isinstance(model.rod.segments[0], FlexibleSegment)
    assert isinstance(model.rod.segments[1], RigidSegment)
    np.testing.assert_allclose(float(model.rod.length), TOTAL_LENGTH, rtol=1e-14)
    cases = {
        "shaft_forces": np.array([[0.0, 15.0, 0.0, 0.0, 26.0, 0.0], [0.0] * 6]),
        "shaft_angles": np.array([[0.0, 2 * np.pi, 0.3], [0.0, 0.0, 0.0]]),
        "tip_mass": np.array([0.0, 0.01]),
    }
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no shaft is stuck here
        phi = DONG2025.actuation(robot, cases)
    assert phi.shaft_forces.shape == (2, 6) and phi.tip_mass.shape == (2,)
    # Batched outputs from two single solves (no vmap compilation in the fast tests).
    sols = [jc.solve(robot, jax.tree_util.tree_map(lambda a: a[i], phi)) for i in range(2)]
    assert all(bool(s.converged) for s in sols)
    outs = jax.tree_util.tree_map(lambda *a: np.stack(a), *[s.outputs for s in sols])
    rep = DONG2025.report(robot, outs)
    assert rep["tip_position"].shape == (2, 3)
    assert rep["tip_rotation"].shape == (2, 3, 3)
    assert rep["disk_positions"].shape == (2, 11, 3)
    assert rep["delivered_tensions"].shape == (2, 6)
    assert rep["gripper_opening"].shape == (2,)
    np.testing.assert_allclose(rep["tip_position"][0], np.asarray(sols[0].outputs.gripper_frame[:3, 3]))
    np.testing.assert_allclose(rep["pitch"], [0.3, 0.0], rtol=1e-14)
    assert rep["gripper_opening"][0] > 0 and rep["gripper_opening"][1] == pytest.approx(0.0, abs=1e-12)
    assert DONG2025.tip_position(sols[0].outputs).shape == (3,)
    backbone, disks = DONG2025.shape(outs, 0)
    assert backbone.shape[1] == 3 and disks.shape == (11, 3)
    sample = DONG2025.sample(model, 5, 0)
    assert sample["shaft_forces"].shape == (5, 6) and sample["shaft_angles"].shape == (5, 3)
    assert np.all(sample["shaft_forces"] >= 0) and np.all(sample["shaft_forces"] <= 10.0)
    np.testing.assert_array_equal(sample["shaft_forces"], DONG2025.sample(model, 5, 0)["shaft_forces"])
    with warnings.catch_warnings():
        # Sampled wrist commands are inside the limits, active shafts above static friction.
        warnings.simplefilter("error")
        DONG2025.actuation(model, sample)
    assert DONG2025.jacobian_key == "shaft_forces"
    assert {k.name for k in DONG2025.case_keys} == {"shaft_forces", "shaft_angles", "tip_mass"}
