"""`solve_batch` re-solves the failures of its direct pass from the model's start
actuation (`continuation_start` hook) before the load continuation from the unloaded
state: for a rod robot, from the tendon-only shape, which its guess solves exactly.

The four cases are from `benchmarks/bench_rod.py`'s mix (`batch_pool(2560, 0)`, cases
302, 376, 492 and 641, tip forces of 0.26-0.30 N): 12 Broyden steps from the default
guess (the base wrench balancing the loads on the straight robot) miss all four, and so
do 32, which is what the load-continuation stage's direct attempt takes; 32 steps from
the tendon-only shape reach each in 13-16 (measured when the hook was added). So a
re-solve that ends with no continuation step was the one from the hook's start.
"""

import jax
import numpy as np
import pytest
from helpers import global_imbalance

import jaxcontinuum as jc

TENSIONS = np.array(
    [
        [0.0, 1.0846735794587263, 4.472019137005291, 0.0, 0.0, 0.0],
        [4.76828865378904, 2.5500851728738185, 0.0, 3.0945803420590927, 0.7312398347858651, 0.0],
        [4.76465086764359, 2.3293233782020977, 0.0, 3.6337056205043976, 0.0, 3.0796530603486074],
        [1.2370421061709236, 0.0, 2.5165784469337065, 2.1881775155769594, 0.0, 0.0],
    ]
)
TIP_FORCES = np.array(
    [
        [0.04873127647838519, -0.03400992872989499, -0.29089876219606536],
        [-0.01271131300187118, -0.2243156424186376, -0.15766767549308872],
        [0.07905700712676453, 0.2609555859520538, -0.04777744845698893],
        [0.11904084874125795, 0.15006901322929284, 0.2244116583320424],
    ]
)


def test_rod_start_is_the_tendon_only_load():
    robot = jc.presets.rao2021()
    phi = jc.RodLoads(TENSIONS[0], TIP_FORCES[0], np.array([0.0, 0.01, 0.0]))
    start = robot.continuation_start(phi)
    np.testing.assert_array_equal(start.tensions, phi.tensions)
    np.testing.assert_array_equal(start.tip_force, np.zeros(3))
    np.testing.assert_array_equal(start.tip_moment, np.zeros(3))


@pytest.mark.slow  # solve_batch's direct and resolve programs
def test_solve_batch_resolves_from_the_tendon_only_shape():
    robot = jc.presets.rao2021()
    batch = jc.RodLoads(TENSIONS, TIP_FORCES, np.zeros((4, 3)))
    sol = jc.solve_batch(robot, batch, chunk_size=8)
    assert np.all(sol.converged) and np.all(np.asarray(sol.residual) <= 1e-9)
    # The direct pass failed (12 steps), the re-solve took no continuation step.
    assert np.all(np.asarray(sol.num_steps) > 12)
    assert np.all(np.asarray(sol.num_continuation_steps) == 0)
    # Whole-robot balance with the tip force (a re-solve of the tendon-only load, or a
    # wrong start carried into the result, would miss it by the tip force itself).
    for i in range(4):
        one = jax.tree_util.tree_map(lambda x: np.asarray(x)[i], sol)
        force, moment = global_imbalance(robot, one, jc.RodLoads(TENSIONS[i], TIP_FORCES[i], np.zeros(3)))
        # The balance holds to the 40-step RK4 discretisation of these strongly bent
        # shapes: 8e-9 to 7.8e-7 N and 1e-9 to 8.9e-8 N m on these four, the same to
        # 1e-14 for Newton's solve of the matrix form from the default start. A wrong
        # load would miss it by the tip force, 0.26-0.30 N, and its moment.
        assert np.max(np.abs(force)) < 2e-6
        assert np.max(np.abs(moment)) < 2e-7
