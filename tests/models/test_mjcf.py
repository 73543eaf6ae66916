"""The MuJoCo export (`jaxcontinuum.export.to_mjcf`): the model MuJoCo loads has our
geometry, stiffness and masses, and its static shape under tendon tensions is the rod's,
to within a discretisation error that falls as 1 / links^2."""

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxcontinuum as jc  # noqa: E402
from jaxcontinuum.export import links_for, to_mjcf  # noqa: E402
from jaxcontinuum.rod import (  # noqa: E402
    DisplacementControlledRobot,
    DisplacementLoads,
    FlexibleSegment,
    RigidSegment,
    straight,
    TendonRobot,
)

mujoco = pytest.importorskip(
    "mujoco", reason="loading the exported model needs MuJoCo: pip install 'jaxcontinuum[mujoco]'"
)

E, NU, RADIUS, PITCH, LENGTH = 54e9, 0.3, 0.7e-3, 0.01, 0.2
ANGLES = np.array([np.pi / 2, -np.pi / 6, 7 * np.pi / 6])


def one_segment(disks=10, **kw):
    """One rao2021-like segment (NiTi, 0.2 m, tendons at 10 mm), all tendons at its end."""
    seg = FlexibleSegment(
        length=LENGTH,
        youngs_modulus=E,
        shear_modulus=E / (2 * (1 + NU)),
        outer_radius=RADIUS,
        routing=straight(PITCH, ANGLES),
        num_disks=disks,
        steps_per_disk=1,
        **kw,
    )
    return TendonRobot(segments=(seg,), termination=(0, 0, 0), max_tension=np.full(3, 5.0))


def load(robot, **kw):
    model = mujoco.MjModel.from_xml_string(to_mjcf(robot, **kw))
    return model, mujoco.MjData(model)


def body(model, data, name):
    i = model.body(name).id
    return data.xpos[i].copy(), data.xmat[i].reshape(3, 3).copy()


def settle(model, data, tensions, steps=20000):
    """MuJoCo's own dynamics, damped, run until the joints stop (|qvel| < 1e-10 rad/s)."""
    data.ctrl[:] = tensions
    for k in range(steps):
        mujoco.mj_step(model, data)
        if k % 500 == 499 and np.abs(data.qvel).max() < 1e-10:
            return k + 1
    raise AssertionError(f"not settled after {steps} steps: |qvel| = {np.abs(data.qvel).max():.3g}")


def test_mjcf_geometry_stiffness_and_masses():
    robot = jc.presets.rao2021()
    model, data = load(robot, links_per_gap=2)
    mujoco.mj_forward(model, data)
    assert (model.nbody, model.ntendon, model.nu) == (1 + 1 + 40, 6, 6)
    assert model.njnt == 3 * 40
    # Unloaded: disk k at s_k = 20 mm k on the z axis, with the tendon holes at the offsets.
    offsets = np.asarray(robot.segments[0].routing.offsets_)
    for k in range(21):
        p, R = body(model, data, f"disk_{k}")
        np.testing.assert_allclose(p, [0, 0, 0.02 * k], atol=1e-15)
        np.testing.assert_allclose(R, np.eye(3), atol=0)
        for i in range(6 if k <= 10 else 3):
            t = i if k <= 10 else i + 3
            np.testing.assert_allclose(data.site_xpos[model.site(f"t{t}_disk_{k}").id], p + offsets[t], atol=1e-15)
    # Tendons 1-3 end at the end of segment 1, 4-6 at the tip.
    np.testing.assert_allclose(data.ten_length, [0.2] * 3 + [0.4] * 3, rtol=1e-14)
    # Springs: EI / l in bending, G J / l = 2 G I / l in torsion, l = 10 mm.
    seg = robot.segments[0]
    ei, gj = float(seg.k_bt[0]), float(seg.k_bt[2])
    np.testing.assert_allclose(model.jnt_stiffness[:3], [ei / 0.01, ei / 0.01, gj / 0.01], rtol=1e-15)
    np.testing.assert_allclose(model.actuator_ctrlrange, [[0.0, 5.0]] * 6)
    np.testing.assert_allclose(model.opt.gravity, 0.0)

    # A precurved segment with weight: the unloaded disks lie on the arc of curvature
    # u* = (kappa, 0, 0): p(s) = (0, (cos ks - 1) / k, sin ks / k), R = Rx(ks).
    kappa, rho, disk_mass, tip_mass = 4.0, 6450.0, 2e-3, 0.01
    curved = one_segment(disks=5, precurvature=[kappa, 0.0, 0.0], density=rho, disk_mass=disk_mass)
    (seg,) = curved.segments
    curved = TendonRobot(
        segments=(seg, RigidSegment(0.01, mass=0.005), seg),
        termination=(2, 2, 0),
        gravity=np.array([0.0, 0.0, -9.81]),
        tip_mass=tip_mass,
    )
    model, data = load(curved, links_per_gap=3)
    mujoco.mj_forward(model, data)
    for k in range(6):
        s = 0.04 * k
        c, sn = np.cos(kappa * s), np.sin(kappa * s)
        p, R = body(model, data, f"disk_{k}")
        np.testing.assert_allclose(p, [0, (c - 1) / kappa, sn / kappa], atol=1e-15)
        np.testing.assert_allclose(R, [[1, 0, 0], [0, c, -sn], [0, sn, c]], atol=1e-15)
    np.testing.assert_allclose(model.opt.gravity, [0, 0, -9.81])
    # Everything that moves: the backbone less the base's half link (l = 40 mm / 3), the
    # disks, the rigid segment and the tip body.
    area = np.pi * RADIUS**2
    moving = rho * area * (2 * LENGTH - 0.04 / 6) + 10 * disk_mass + 0.005 + tip_mass
    np.testing.assert_allclose(model.body_subtreemass[model.body("link_0_1").id], moving, rtol=1e-12)
    # Tendons 0 and 1 run on through the rigid segment (entering the second flexible
    # segment at its end) to the tip; tendon 2 ends at disk 5.
    assert model.site("t0_rigid_1").bodyid == model.body("rigid_1").id
    # Sites: the base and 5 x 3 links, then the rigid end and 15 more links.
    np.testing.assert_array_equal(model.tendon_num, [1 + 15 + 1 + 15] * 2 + [1 + 15])


def test_mjcf_settles_to_the_constant_curvature_arc():
    """One tendon at the tip, no gravity: the rod takes the arc of curvature tau r / EI
    (the pure-moment closed form). MuJoCo's damped chain, stepped until it stops, reaches
    it to within the lumping error, which falls by 4 per halving of the links."""
    robot = one_segment()
    tau = 3.0  # N: a 34 degree bend
    kappa = tau * PITCH / float(robot.segments[0].k_bt[0])
    exact = np.array([0.0, (1 - np.cos(kappa * LENGTH)) / kappa, np.sin(kappa * LENGTH) / kappa])
    errors, turns = {}, {}
    for joint, links in (("hinge", 1), ("hinge", 2), ("ball", 1)):
        model, data = load(robot, links_per_gap=links, joint=joint)
        settle(model, data, [tau, 0.0, 0.0])
        tip, R = body(model, data, "disk_10")
        errors[joint, links] = np.linalg.norm(tip - exact) / LENGTH
        # The tip's tangent turns towards the tendon (+y) by kappa L.
        turns[joint, links] = np.arctan2(R[1, 2], R[2, 2]) / (kappa * LENGTH) - 1
    # Measured: 0.87 % and 0.21 % of the length; the bend 3.0 % and 0.73 % too large (a
    # straight tendon crosses a joint at r + l theta / 4 from it, theta the joint's angle).
    assert errors["hinge", 1] < 0.01
    assert 3.5 < errors["hinge", 1] / errors["hinge", 2] < 4.5  # second order
    assert 0 < turns["hinge", 1] < 0.035 and 3.5 < turns["hinge", 1] / turns["hinge", 2] < 4.5
    # A bend about one axis: the ball joint's single stiffness is the bending one.
    np.testing.assert_allclose(errors["ball", 1], errors["hinge", 1], rtol=1e-3)


def test_mjcf_displacement_controlled_tendons():
    """Elastic cables pulled in by d_i: tensions k (d_i + d0 - delta_i), delta_i the
    shortening of a path. An inextensible rod bending towards +y by kappa shortens the
    tendon at height y_i by y_i kappa L; with the three tendons at y = r, -r/2, -r/2
    (sum y_i = 0) the balance EI kappa = sum tau_i y_i gives the closed form
    kappa = k d_0 r / (EI + 1.5 k L r^2). MuJoCo's cable actuators, settled, give it to
    within the lumping error."""
    rod = one_segment()
    k, d0, d = 3000.0, 0.5e-3, 2e-3
    robot = DisplacementControlledRobot(rod, stiffness=np.full(3, k), offset=np.full(3, d0), friction=np.zeros(3))
    ei = float(rod.segments[0].k_bt[0])
    kappa = k * d * PITCH / (ei + 1.5 * k * LENGTH * PITCH**2)
    y = PITCH * np.sin(ANGLES)
    tensions = k * (np.array([d, 0.0, 0.0]) + d0 - y * kappa * LENGTH)
    errors = []
    for links in (1, 2):
        model, data = load(robot, links_per_gap=links, extensible=False)
        assert [model.actuator(i).name for i in range(3)] == ["displacement_0", "displacement_1", "displacement_2"]
        mujoco.mj_forward(model, data)
        # Straight and unloaded: every cable at its pretension k d0.
        np.testing.assert_allclose(-data.actuator_force, k * d0, rtol=1e-12)
        settle(model, data, [d, 0.0, 0.0])
        errors.append(np.abs(-data.actuator_force / tensions - 1).max())
        exact = np.array([0.0, (1 - np.cos(kappa * LENGTH)) / kappa, np.sin(kappa * LENGTH) / kappa])
        assert np.linalg.norm(body(model, data, "disk_10")[0] - exact) / LENGTH < 0.005
    # Measured: 1.25 % and 0.31 % (the tensions), second order.
    assert errors[0] < 0.02 and 3.5 < errors[0] / errors[1] < 4.5
    # The preset: nine cables at 1.5 N of pretension, and a slide joint per link for
    # the backbone's compression (EA / l), on by default for displacement control.
    # By default at least 20 links: ftdcr_v4 has a disk per segment, so 7 per spacing.
    assert links_for(jc.presets.ftdcr_v4()) == 7 and links_for(jc.presets.rao2021()) == 1
    model, data = load(jc.presets.ftdcr_v4(), links_per_gap=2)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(-data.actuator_force, 1.5, rtol=1e-12)
    assert model.joint("disk_1_extension").type == mujoco.mjtJoint.mjJNT_SLIDE


def test_mjcf_refuses_what_it_cannot_express():
    with pytest.raises(ValueError, match="exports a jaxcontinuum.rod.TendonRobot .* got a TakoBot"):
        to_mjcf(jc.presets.takobot())
    with pytest.raises(ValueError, match="Its tendon rod, `rod`, can be exported"):
        to_mjcf(jc.presets.dong2025())
    with pytest.raises(ValueError, match="links_per_gap must be an integer >= 1, got 0"):
        to_mjcf(one_segment(), links_per_gap=0)
    with pytest.raises(ValueError, match="joint must be one of 'hinge', 'ball', got 'slide'"):
        to_mjcf(one_segment(), joint="slide")


def _statics(model, tensions):
    """MuJoCo's static equilibrium: the joint forces (springs, tendon actuators, gravity)
    balance, solved for the configuration with SciPy (nv unknowns on the joint manifold)."""
    from scipy.optimize import root

    data = mujoco.MjData(model)
    data.ctrl[:] = tensions

    def forces(dq):
        data.qpos[:] = model.qpos0
        mujoco.mj_integratePos(model, data.qpos, dq, 1.0)
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        return data.qfrc_passive + data.qfrc_actuator - data.qfrc_bias

    # In units where every joint's stiffness is 1 (slide joints are far stiffer).
    scale = 1 / np.sqrt(model.jnt_stiffness[model.dof_jntid])
    sol = root(lambda y: forces(y * scale) * scale, np.zeros(model.nv), method="hybr", tol=1e-14)
    assert np.abs(forces(sol.x * scale)).max() < 1e-9
    return data


@pytest.mark.slow
def test_mjcf_matches_the_rod_solve():
    """rao2021 (two segments, six tendons): MuJoCo's static shape against `jc.solve`,
    disk by disk, for 1, 2 and 4 links per disk spacing."""
    robot = jc.presets.rao2021()
    length = float(robot.length)
    for tensions in ([2.0, 0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0, 0.5]):
        sol = jc.solve(robot, jc.RodLoads(np.asarray(tensions)))
        assert sol.converged
        frames = np.asarray(sol.outputs.disk_frames)
        errors = []
        for links in (1, 2, 4):
            model = mujoco.MjModel.from_xml_string(to_mjcf(robot, links_per_gap=links))
            data = _statics(model, tensions)
            ids = [model.body(f"disk_{k}").id for k in range(robot.num_disks)]
            errors.append(np.abs(data.xpos[ids] - frames[:, :3, 3]).max() / length)
            np.testing.assert_allclose(data.xmat[ids].reshape(-1, 3, 3), frames[:, :3, :3], atol=20 * errors[-1])
        # Measured: 0.55 / 0.13 / 0.034 % and 0.17 / 0.041 / 0.010 % of the length.
        assert errors[0] < 0.01
        assert all(3.5 < a / b < 4.5 for a, b in zip(errors, errors[1:]))


@pytest.mark.slow
def test_mjcf_displacement_control_matches_the_rod_solve():
    """A displacement-controlled one-segment robot (elastic cables, the backbone's
    compression included): MuJoCo's disks and cable tensions against `jc.solve`."""
    rod = one_segment()
    robot = DisplacementControlledRobot(
        rod, stiffness=np.full(3, 3000.0), offset=np.full(3, 0.5e-3), friction=np.full(3, 0.05)
    )
    d = np.array([2e-3, 0.0, 0.5e-3])
    # direction 0: no friction, which the MuJoCo model leaves out.
    sol = jc.solve(robot, DisplacementLoads(d, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)))
    assert sol.converged
    frames, tensions = np.asarray(sol.outputs.rod.disk_frames), np.asarray(sol.outputs.tensions)
    errors, tension_errors = [], []
    for links in (1, 2):
        model = mujoco.MjModel.from_xml_string(to_mjcf(robot, links_per_gap=links))
        data = _statics(model, d)
        ids = [model.body(f"disk_{k}").id for k in range(11)]
        errors.append(np.abs(data.xpos[ids] - frames[:, :3, 3]).max() / LENGTH)
        tension_errors.append(np.abs(-data.actuator_force / tensions - 1).max())
    # Measured: disks 0.062 % and 0.016 % of the length; tensions 1.1 % and 0.27 %.
    assert errors[0] < 0.005 and 3.5 < errors[0] / errors[1] < 4.5
    assert tension_errors[0] < 0.02 and 3.5 < tension_errors[0] / tension_errors[1] < 4.5
