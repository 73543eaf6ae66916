"""Held shafts (`ShaftDrivenRobot.hold`, `HeldShaftRobot`): once the motors halt, a shaft
keeps its displacement, and its axial stiffness `k` adds a rotational spring `k r^2` to the
bending of its segment (seed 001, section 4.1).

A small robot (one flexible segment, two antagonistic shafts at +-r through frictionless
tubes, a massless wrist, a weightless rod) against the small-deflection closed form: a
cantilever of length L under the payload's force P and moment P c at its tip (c the
wrist's length to the gripper), restrained by the two held shafts,

    EI theta = P L^2 / 2 + P c L - 2 k r^2 L theta,
    y_tip = P L^3 / (3 EI) + P c L^2 / (2 EI) - k r^2 L^2 theta / EI,
    y_gripper = y_tip + c theta,

since a tip rotation theta shortens one shaft's path by r theta and lengthens the other's,
and the tension changes -+k r theta act as the opposing tip moment 2 k r^2 theta. One
compiled solve for all stiffnesses (vmap)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcontinuum as jc
from jaxcontinuum.presets._dong2025 import dong2025_shaft_stiffness, dong2025_wrist
from jaxcontinuum.rod import (
    FlexibleSegment,
    GuideTubes,
    HeldShaftRobot,
    ShaftDrivenRobot,
    ShaftLoads,
    straight,
    TendonRobot,
)

L, R, E, RADIUS, G = 0.07, 5e-3, 30e9, 0.5e-3, 9.81
TAU0 = 0.5  # [N] each shaft's drive tension: the robot stays straight


def _robot():
    seg = FlexibleSegment(
        length=L,
        youngs_modulus=E,
        shear_modulus=E / 2.6,
        outer_radius=RADIUS,
        routing=straight(R, np.deg2rad([90.0, 270.0])),
        density=1e-9,
        disk_mass=0.0,
        num_disks=2,
        steps_per_disk=4,
    )
    rod = TendonRobot(segments=(seg,), termination=(0, 0), gravity=jnp.asarray([0.0, -G, 0.0]))
    tubes = GuideTubes(np.zeros(2), np.zeros(2), np.zeros(2))
    return ShaftDrivenRobot(rod=rod, tubes=tubes, wrist=dong2025_wrist(mass=0.0))


def _closed_form(k, p, c, ei):
    theta = (p * L**2 / 2 + p * c * L) / (ei + 2 * k * R**2 * L)
    y = p * L**3 / (3 * ei) + p * c * L**2 / (2 * ei) - k * R**2 * L**2 * theta / ei
    return -(y + c * theta)  # gravity along -y


@pytest.mark.slow  # two compilations of rod solves (~20 s each on an idle core)
def test_held_shaft_stiffness_closed_form():
    robot = _robot()
    drive = ShaftLoads(jnp.full(2, TAU0))
    # With a guess, the drive and the force-held payload share one compiled solve.
    sol = jc.solve(robot, drive, guess=robot.initial_guess(drive), throw=True)
    ei = float(robot.rod.segments[0].k_bt[0])
    c = float(robot.wrist.a0 + robot.wrist.a1 + robot.wrist.a2)
    mass = 5e-4  # [kg]: tip rotation 0.017 rad without shafts, so linear to theta^2 ~ 3e-4
    payload = ShaftLoads(jnp.full(2, TAU0), tip_mass=jnp.asarray(mass))
    # k = 0 (nearly): the force-held robot; EA / 0.5 m and EA / 0.15 m of a 1 mm shaft.
    ks = jnp.asarray([1e-6, 14e3, 47e3])

    def sag(k):
        held, guess = robot.hold(drive, sol.outputs, sol.value, k)
        s = jc.solve(held, payload, guess=guess)
        g0 = sol.outputs.gripper_frame[1, 3]
        return s.outputs.gripper_frame[1, 3] - g0, s.outputs.tensions, s.converged

    dy, tau, converged = jax.vmap(sag)(ks)
    assert np.all(np.asarray(converged))
    want = np.array([_closed_form(float(k), mass * G, c, ei) for k in ks])
    np.testing.assert_allclose(np.asarray(dy), want, rtol=1e-3)
    # The held shafts cut the sag several times (k r^2 L / EI = 3.5 and 12 here).
    assert want[1] / want[0] < 0.25 and want[2] / want[0] < 0.1
    # Antagonistic tension changes -+ k r theta about the drive tension.
    dtau = np.asarray(tau) - TAU0
    np.testing.assert_allclose(dtau[:, 0], -dtau[:, 1], rtol=1e-3, atol=1e-9)
    # And the force-held robot itself agrees: the same sag with the shafts at their force.
    force_held = jc.solve(robot, payload, guess=sol.value)
    dy_f = float(force_held.outputs.gripper_frame[1, 3] - sol.outputs.gripper_frame[1, 3])
    assert dy_f == pytest.approx(float(dy[0]), rel=1e-6)


def test_bad_held_structure():
    robot = _robot()
    k, d0 = jnp.ones(2), jnp.zeros(2)
    with pytest.raises(ValueError, match="HeldShaftRobot.held"):
        HeldShaftRobot(robot, k, d0, (True,))
    with pytest.raises(ValueError, match="HeldShaftRobot.held"):
        HeldShaftRobot(robot, k, d0, (False, False))
    with pytest.raises(ValueError, match="HeldShaftRobot.stiffness"):
        HeldShaftRobot(robot, jnp.ones(3), d0, (True, True))
    with pytest.raises(ValueError, match="tube_length"):
        dong2025_shaft_stiffness(-1.0)
    # Proximal shafts (4-6) are shorter, so stiffer; held in the tube stiffer still.
    k_motor, k_tube = dong2025_shaft_stiffness(), dong2025_shaft_stiffness(0.0)
    assert np.all(k_motor[3:] > k_motor[:3]) and np.all(k_tube > k_motor)
    assert k_tube[0] == pytest.approx(8945.91e6 * np.pi * 0.5e-3**2 / 0.149, rel=1e-12)
