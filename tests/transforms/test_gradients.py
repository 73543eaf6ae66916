"""Implicit-function-theorem derivatives against central differences; transformations."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from helpers import central_difference, loads, rao, single_rod

import jaxcontinuum as jc

T0 = np.array([2.0, 0.1, 0.5, 0.2, 1.0, 0.3])  # all > 0: central differences stay feasible
F0 = np.array([0.02, -0.01, 0.0])


def _tip(tensions, robot=None):
    robot = rao() if robot is None else robot
    return jc.solve(robot, jc.RodLoads(jnp.asarray(tensions), jnp.asarray(F0))).outputs.tip_position


def test_actuation_jacobian_matches_finite_differences_and_autodiff():
    robot = rao()
    ld = loads(T0, F0)
    sol = jc.solve(robot, ld)
    J = jc.actuation_jacobian(robot, sol, ld, lambda o: o.tip_position)
    assert J.shape == (3, 12)  # tensions (6), tip force (3), tip moment (3)
    J_t = np.asarray(J[:, :6])
    # Central differences of the forward solve; h = 1e-4 N gives O(h^2) ~ 1e-9 error.
    J_fd = central_difference(lambda t: _tip(t), T0, 1e-4)
    np.testing.assert_allclose(J_t, J_fd, rtol=1e-5, atol=1e-8)
    # The same matrix by forward-mode autodiff through `solve` (implicit JVP).
    J_ad = jax.jacfwd(lambda t: _tip(t))(jnp.asarray(T0))
    np.testing.assert_allclose(J_t, J_ad, rtol=1e-9, atol=1e-12)


def test_reverse_mode_gradient_wrt_parameters():
    ld = loads(T0, F0)

    def objective(robot):
        return jnp.sum(jc.solve(robot, ld).outputs.tip_position ** 2)

    grads = eqx.filter_grad(objective)(rao())
    g_E = float(grads.segments[0].youngs_modulus)
    g_L = float(grads.segments[1].length)

    # Strongly typed float64 like the preset's own fields: a weakly typed Python scalar
    # would compile the solve anew for each of the two perturbed fields.
    def with_E(E):
        return float(objective(eqx.tree_at(lambda r: r.segments[0].youngs_modulus, rao(), jnp.asarray(E, jnp.float64))))

    def with_L(L):
        return float(objective(eqx.tree_at(lambda r: r.segments[1].length, rao(), jnp.asarray(L, jnp.float64))))

    fd_E = (with_E(54e9 * (1 + 1e-5)) - with_E(54e9 * (1 - 1e-5))) / (2 * 54e9 * 1e-5)
    fd_L = (with_L(0.2 + 1e-6) - with_L(0.2 - 1e-6)) / 2e-6
    np.testing.assert_allclose(g_E, fd_E, rtol=1e-5)
    np.testing.assert_allclose(g_L, fd_L, rtol=1e-5)


def test_vmap_matches_loop_and_grad_of_vmap():
    # On the one-segment rod: each new transformation of `solve` compiles anew, and the
    # property under test does not depend on the robot.
    robot = single_rod()
    cases = np.array([[0.5], [1.0], [2.0]])
    forces = np.array([[0.01, 0.0, 0.0], [0.0, 0.02, 0.0], [0.005, 0.0, -0.01]])

    def batch(t):
        ld = jc.RodLoads(t, jnp.asarray(forces), jnp.zeros((3, 3)))
        return eqx.filter_vmap(lambda l: jc.solve(robot, l))(ld)

    sols = batch(jnp.asarray(cases))
    assert sols.converged.shape == (3,) and bool(jnp.all(sols.converged))

    def one(t, f):
        return jc.solve(robot, jc.RodLoads(t, f)).outputs.tip_position

    for i in range(3):
        np.testing.assert_allclose(
            sols.outputs.tip_position[i],
            one(jnp.asarray(cases[i]), jnp.asarray(forces[i])),
            rtol=1e-10,
            atol=1e-13,
        )
    # grad of a vmapped objective equals the per-case derivatives, here by central
    # differences of the (already compiled) batched solve: case i's tip depends on its
    # own tension only, so one perturbation of all three tensions gives all three.
    # h = 1e-4 N on 0.5-2 N: truncation ~1e-8 relative, well inside rtol 1e-6.
    g_batched = jax.grad(lambda t: jnp.sum(batch(t).outputs.tip_position[:, 1]))(jnp.asarray(cases))
    h = 1e-4
    up = np.asarray(batch(jnp.asarray(cases + h)).outputs.tip_position[:, 1])
    down = np.asarray(batch(jnp.asarray(cases - h)).outputs.tip_position[:, 1])
    np.testing.assert_allclose(np.asarray(g_batched)[:, 0], (up - down) / (2 * h), rtol=1e-6)


def test_one_compilation_across_parameter_values():
    # On the one-segment rod (the property does not depend on the robot; it compiles
    # in about half the time of rao2021).
    ld = loads([1.0], F0)

    @eqx.debug.assert_max_traces(max_traces=1)
    def tip(robot):
        return jc.solve(robot, ld).outputs.tip_position

    f = eqx.filter_jit(tip)
    robot = single_rod()
    a = f(robot)
    # Same dtype and weak type as the original field: only the value changes.
    E = robot.segments[0].youngs_modulus
    b = f(eqx.tree_at(lambda r: r.segments[0].youngs_modulus, robot, E * 1.2))
    assert not np.allclose(a, b)  # a stiffer rod bends less
