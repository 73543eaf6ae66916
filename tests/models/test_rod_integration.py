"""The rod's integration loop and its interfaces: other Runge-Kutta tableaus through the
stage loop (their order of accuracy on a closed form), and the two ways of
differentiating the interface balances."""

import dataclasses

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _closed_forms import tendon_arc
from helpers import hybrid_robot, loads, single_rod, STEEL

import jaxcontinuum as jc

TAU = 2.0  # N: a bend of 0.2 rad over the segment


def _arc_error(robot):
    sol = jc.solve(robot, loads([TAU]))
    assert sol.converged
    lateral, axial, _ = tendon_arc(
        STEEL["length"], STEEL["youngs_modulus"], STEEL["shear_modulus"], STEEL["outer_radius"], TAU, 10e-3
    )
    return float(np.max(np.abs(np.asarray(sol.outputs.tip_position) - [0.0, lateral, axial])))


def test_tableaus_reach_their_order_on_the_tendon_arc():
    # The stage loop takes any explicit tableau: Heun (2 stages, order 2) on 40 and 80
    # steps must show its order (error ratio 4 when the step halves), and Tsit5 (7
    # stages, the last one FSAL and skipped, order 5) meets the closed form as RK4 does.
    # Measured: Heun 1.7e-6 and 4.3e-7 m (ratio 4.00), Tsit5 8e-17 m, RK4 4.4e-12 m.
    heun_40 = _arc_error(dataclasses.replace(single_rod(), solver=dfx.Heun()))
    seg = dataclasses.replace(single_rod().segments[0], steps_per_disk=8)
    heun_80 = _arc_error(dataclasses.replace(single_rod(), segments=(seg,), solver=dfx.Heun()))
    assert 1e-9 < heun_40 < 1e-5
    assert 3.6 < heun_40 / heun_80 < 4.4
    assert _arc_error(dataclasses.replace(single_rod(), solver=dfx.Tsit5())) < 1e-12


@pytest.fixture(scope="module")
def both():
    # Disk weights, oblique gravity, a rigid segment and a tip body: interfaces whose
    # balance the Newton steps actually change.
    robot = hybrid_robot()
    return robot, dataclasses.replace(robot, interface_derivative="iterations")


def _inputs(robot):
    phi = loads([1.0, 0.2, 0.6, 0.0], tip_force=[0.01, -0.02, 0.0])
    v = robot.initial_guess(phi) + 0.05
    return v, phi


@pytest.mark.slow  # six programs of the hybrid robot (two interface derivatives x three transforms)
def test_implicit_interface_derivative_same_values_and_derivatives(both):
    implicit, iterations = both
    v, phi = _inputs(implicit)
    # The same iterates: the values are equal to the bit.
    w_i, out_i = eqx.filter_jit(implicit.residual_and_outputs)(v, phi)
    w_n, out_n = eqx.filter_jit(iterations.residual_and_outputs)(v, phi)
    np.testing.assert_array_equal(w_i, w_n)
    np.testing.assert_array_equal(out_i.tip_position, out_n.tip_position)
    # dw/dv by forward mode, and the reverse-mode gradient w.r.t. every parameter: the
    # root's derivative against the derivative of the two Newton steps, which differ by
    # the balance's residual after one sweep and one step (quadratic convergence).
    # Measured: 2e-15 (dw/dv) and 7e-16 (gradient) relative; with one Newton step fewer
    # the gradients differ by 2e-9, so 1e-12 would catch a derivative of the wrong root.
    jac = eqx.filter_jit(lambda r: jax.jacfwd(lambda v: r.residual(v, phi))(v))
    J_i, J_n = jac(implicit), jac(iterations)
    np.testing.assert_allclose(J_i, J_n, rtol=1e-12, atol=1e-12 * float(jnp.max(jnp.abs(J_n))))

    @eqx.filter_jit
    @eqx.filter_grad
    def grad(r):
        w, out = r.residual_and_outputs(v, phi)
        return jnp.sum(w) + jnp.sum(out.tip_position) / 0.1

    g_i = jax.tree_util.tree_leaves(eqx.filter(grad(implicit), eqx.is_inexact_array))
    g_n = jax.tree_util.tree_leaves(eqx.filter(grad(iterations), eqx.is_inexact_array))
    scale = max(float(np.max(np.abs(x))) for x in g_n)
    worst = max(float(np.max(np.abs(a - b))) for a, b in zip(g_i, g_n))
    assert 0.0 < worst < 1e-12 * scale  # not the same program, yet the same derivative


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("interface_derivative", "exact", "interface_derivative"),
        ("interface_iterations", -1, "interface_iterations"),
        # Every iteration is unrolled: a huge count made tracing run for ever.
        ("interface_iterations", 10**12, r"interface_iterations must be an integer in \[0, 100\]"),
        ("interface_iterations", True, "interface_iterations"),
        # The fixed steps use the lower triangle only: an implicit tableau's diagonal
        # would be dropped silently.
        ("solver", dfx.Kvaerno5(), "Kvaerno5 is an implicit method"),
        ("solver", dfx.Euler(), "explicit Runge-Kutta method"),
        ("tip_mass", -1.0, "tip_mass must be >= 0"),
        ("termination", (0.0,), r"termination\[0\] must be an integer"),
    ],
)
def test_bad_interface_options(field, value, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(single_rod(), **{field: value})


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("num_disks", 10.5, "num_disks must be an integer"),
        ("num_disks", True, "num_disks must be an integer"),
        ("steps_per_disk", 10**7, "steps_per_disk must be an integer in"),
        ("youngs_modulus", 1e-300, "youngs_modulus must be positive \\(at least 1 Pa\\) and finite"),
        ("shear_modulus", np.inf, "shear_modulus must be positive \\(at least 1 Pa\\) and finite"),
        ("outer_radius", 1e-100, "E I = 0 is not a normal positive number"),
    ],
)
def test_bad_segment_values(field, value, match):
    """Non-physical or non-integer values are refused at construction (the Python API
    and robot files alike), before anything is traced."""
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(single_rod().segments[0], **{field: value})


def test_explicit_diffrax_tableaus_are_accepted():
    assert isinstance(dataclasses.replace(single_rod(), solver=dfx.Tsit5()).solver, dfx.Tsit5)
