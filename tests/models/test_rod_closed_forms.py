"""The rod against closed forms (DESIGN.md verification 1)."""

import jax.numpy as jnp
import numpy as np
import pytest
from _closed_forms import (
    elastica_tip_force,
    euler_bernoulli_tip_force,
    tendon_arc,
    tip_moment_arc,
)
from helpers import disk_rod, loads, single_rod, STEEL

import jaxcontinuum as jc

L, E, G, R = STEEL["length"], STEEL["youngs_modulus"], STEEL["shear_modulus"], STEEL["outer_radius"]
EI = E * np.pi * R**4 / 4


@pytest.mark.parametrize("tau", [0.2, 1.0, 3.0])
def test_single_tendon_constant_curvature(tau):
    # One straight tendon: u = tau r / EI along the whole segment, axial strain
    # 1 - tau / EA; the tip lies on the arc of reference length L (to 1e-9 relative).
    robot = single_rod()
    sol = jc.solve(robot, loads([tau]))
    assert sol.converged
    o = sol.outputs
    lateral, axial, angle = tendon_arc(L, E, G, R, tau, 10e-3)
    # Tendon at +y bends the rod towards +y.
    np.testing.assert_allclose(o.tip_position, [0.0, lateral, axial], rtol=1e-9, atol=1e-12)
    # Curvature from the frames: the rotation angle about -x grows linearly with s.
    R_nodes = np.asarray(o.node_rotations)
    angles = np.arctan2(R_nodes[:, 1, 2], R_nodes[:, 2, 2])
    np.testing.assert_allclose(angles, np.asarray(o.node_arclength) * tau * 10e-3 / EI, rtol=1e-9, atol=1e-13)
    # Tendon path: |q| = v_z + u_x r_y = 1 - tau/EA - tau r^2/EI along the segment, so it is
    # pulled in by L (tau/EA + tau r^2/EI) (compression plus the offset from the neutral axis).
    EA = E * np.pi * R**2
    pulled = L * (tau / EA + tau * 10e-3**2 / EI)
    np.testing.assert_allclose(o.tendon_displacements, [pulled], rtol=1e-9)
    np.testing.assert_allclose(o.tendon_lengths, [L - pulled], rtol=1e-12)


def test_small_tip_force_euler_bernoulli():
    P = 1e-4  # PL^2/EI = 4e-4: nonlinear terms below 1e-7 relative
    sol = jc.solve(single_rod(), loads([0.0], tip_force=[P, 0.0, 0.0]))
    assert sol.converged
    dx, _ = euler_bernoulli_tip_force(L, EI, P)
    # Timoshenko: the shear stiffness GA (shear coefficient 1 in K_se) adds P L / (G A),
    # 1.2e-5 of the bending deflection here.
    dx = dx + P * L / (G * np.pi * R**2)
    np.testing.assert_allclose(sol.outputs.tip_position[0], dx, rtol=1e-6)


def test_large_tip_force_elastica():
    # The check: steel, L = 0.2 m, r = 0.5 mm, 0.1 N lateral -> 26.665 mm.
    P = 0.1
    sol = jc.solve(single_rod(), loads([0.0], tip_force=[P, 0.0, 0.0]))
    assert sol.converged
    dx, dz, _ = elastica_tip_force(L, EI, P)
    assert abs(dx - 26.665e-3) < 1e-6
    # Shear (absent from the elastica) moves the tip by ~PL/(GA) = 0.3 um.
    np.testing.assert_allclose(sol.outputs.tip_position[0], dx, atol=5e-7)
    # With a near-rigid shear stiffness the Cosserat rod is the elastica (extension
    # P/EA ~ 1e-7 remains).
    import equinox as eqx

    stiff = eqx.tree_at(lambda r: r.segments[0].shear_modulus, single_rod(), jnp.asarray(1e3 * E))
    sol = jc.solve(stiff, loads([0.0], tip_force=[P, 0.0, 0.0]))
    np.testing.assert_allclose(sol.outputs.tip_position[0], dx, atol=1e-8)
    np.testing.assert_allclose(sol.outputs.tip_position[2], dz, atol=1e-8)


def test_pure_tip_moment_is_arc():
    M = 0.02
    sol = jc.solve(single_rod(), loads([0.0], tip_moment=[0.0, M, 0.0]))
    assert sol.converged
    lateral, axial, angle = tip_moment_arc(L, EI, M)
    np.testing.assert_allclose(sol.outputs.tip_position, [lateral, 0.0, axial], rtol=1e-9, atol=1e-12)


def test_self_weight_small_deflection():
    # Distributed weight q = rho A g: tip deflection q L^4 / (8 EI) + q L^2 / (2 GA)
    # (Timoshenko, shear coefficient 1).
    import equinox as eqx

    robot = eqx.tree_at(
        lambda r: (r.segments[0].density, r.gravity), single_rod(), (jnp.asarray(7800.0), jnp.array([-1e-3, 0.0, 0.0]))
    )
    sol = jc.solve(robot, loads([0.0]))
    assert sol.converged
    q = 7800.0 * np.pi * R**2 * 1e-3
    GA = G * np.pi * R**2
    expected = -(q * L**4 / (8 * EI) + q * L**2 / (2 * GA))
    np.testing.assert_allclose(sol.outputs.tip_position[0], expected, rtol=1e-7)


def test_discrete_disk_weights_superpose():
    # Ten point weights P at a_k = k L / 10: tip deflection
    # sum P a^2 (3L - a) / (6 EI) + P a / (GA).
    import equinox as eqx

    P = 1e-5
    robot = eqx.tree_at(
        lambda r: (r.segments[0].disk_mass, r.gravity), disk_rod(), (jnp.asarray(P), jnp.array([1.0, 0.0, 0.0]))
    )
    sol = jc.solve(robot, loads([0.0]))
    assert sol.converged
    a = L * np.arange(1, 11) / 10
    GA = G * np.pi * R**2
    expected = np.sum(P * a**2 * (3 * L - a) / (6 * EI) + P * a / GA)
    np.testing.assert_allclose(sol.outputs.tip_position[0], expected, rtol=1e-7)
    # The averaged model of the same mass deflects less (weight nearer the base on average).
    robot_avg = eqx.tree_at(
        lambda r: (r.segments[0].disk_mass, r.gravity), single_rod(), (jnp.asarray(P), jnp.array([1.0, 0.0, 0.0]))
    )
    avg = jc.solve(robot_avg, loads([0.0])).outputs.tip_position[0]
    q = 10 * P / L
    np.testing.assert_allclose(avg, q * L**4 / (8 * EI) + q * L**2 / (2 * GA), rtol=1e-7)
    assert avg < expected
