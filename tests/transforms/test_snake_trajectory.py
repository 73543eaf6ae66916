"""Trajectory optimisation through the equilibrium (`jaxcontinuum._trajectory`) on the
snake (seed 003, section 3.2): reaching, bounds, the antagonistic rule, unreachable goals.

Slow: compiling the optimiser (a forward-mode solve inside Levenberg-Marquardt inside a
scan) takes about 1.5 min on a loaded 2-core CPU; it is compiled once for the module."""

import functools

import numpy as np
import pytest

import jaxcontinuum as jc
from jaxcontinuum._trajectory import optimise_trajectory
from jaxcontinuum.presets._snake import PAIRS
from jaxcontinuum.vertebra import head_trajectory_3d, lateral_undulation, tip_xy, VertebraLoads

pytestmark = pytest.mark.slow


@functools.cache
def robot():
    return jc.presets.snake()


def run(targets, **kw):
    return optimise_trajectory(robot(), targets, VertebraLoads, tip_xy, num_actuators=4, upper=2.5, pairs=PAIRS, **kw)


def test_reaches_goals_within_bounds_and_the_antagonistic_rule():
    goals = np.concatenate([lateral_undulation(0.05), head_trajectory_3d(14)])
    res = run(goals)
    assert np.all(res.reachable) and np.all(res.converged)
    assert res.error.max() < 1e-6  # m (the seed accepted 10 mm)
    t = res.actuation
    assert np.all(t >= 0) and np.all(t <= 2.5)
    for i, j in PAIRS:
        assert np.all((t[:, i] == 0) | (t[:, j] == 0))
    # Independent check: a fresh solve at the returned tensions lands on the goal.
    tips = np.stack([jc.solve(robot(), VertebraLoads(tk)).outputs.tip_position for tk in t])
    np.testing.assert_allclose(tips[:, :2], goals, atol=2e-6)
    # The 2-position problem pulls tendon 1 then tendon 4 by symmetry.
    np.testing.assert_allclose(t[0, 0], t[1, 3], rtol=1e-5)


def test_unreachable_goal_reports_the_closest_point():
    # 0.2 m laterally is beyond the 164 mm robot, stops or not.
    goals = np.array([[0.03, 0.0], [0.2, 0.0], [0.03, 0.01]])
    res = run(goals)
    assert list(res.reachable) == [True, False, True]
    err = np.linalg.norm(res.achieved - goals, axis=1)
    np.testing.assert_allclose(res.error, err, rtol=1e-9, atol=1e-12)
    assert res.error[1] > 0.1
    # The closest reachable point pushes x as far as the stops allow (~83 mm, on the
    # x axis), and the restarts were used before giving up.
    assert 0.07 < res.achieved[1, 0] < 0.09 and abs(res.achieved[1, 1]) < 1e-3
    assert res.restarts[1] > 0
    # The point after it is warm-started from the last converged point and reached.
    assert res.error[2] < 1e-6
