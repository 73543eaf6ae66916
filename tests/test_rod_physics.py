"""Global equilibrium, the independent SciPy formulation, and hard cases."""

import numpy as np
import pytest

import jaxcontinuum as jc
from helpers import global_imbalance, hybrid_robot, loads, rao, rao_rw_convention, scipy_baseline


def _hybrid_point_loads(robot, sol):
    """Weights of the disks, the rigid segment and the tip body, at their positions."""
    o = sol.outputs
    g = np.asarray(robot.gravity)
    frames = np.asarray(o.disk_frames)
    seg1, rigid, seg2 = robot.segments
    pts = []
    masses = [float(seg1.disk_mass)] * seg1.num_disks + [float(seg2.disk_mass)] * seg2.num_disks
    for frame, m in zip(frames[1:], masses):
        pts.append((frame[:3, 3], m * g))
    start = frames[seg1.num_disks]
    pts.append((start[:3, 3] + start[:3, :3] @ np.asarray(rigid.center_of_mass), float(rigid.mass) * g))
    tip_R = np.asarray(o.tip_rotation)
    pts.append((np.asarray(o.tip_position) + tip_R @ np.asarray(robot.tip_center_of_mass),
                float(robot.tip_mass) * g))
    return pts


@pytest.mark.parametrize(
    "tensions, tip_force, tip_moment",
    [
        ([1.0, 0.0, 0.0, 0.5], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
        ([0.0, 2.0, 0.0, 1.0], [0.05, -0.02, 0.01], [0.0, 0.0, 1e-3]),
        ([0.5, 0.5, 1.5, 0.0], [0.0, 0.1, 0.0], [2e-3, 0.0, 0.0]),
    ],
)
def test_global_equilibrium_hybrid(tensions, tip_force, tip_moment):
    # Sum of all external forces and moments on the whole robot (backbone, tendons, disks,
    # rigid segment, tip body) vanishes; the remainder is integration error (8 RK4 steps
    # per disk) against a force scale of ~4 N.
    robot = hybrid_robot()
    ld = loads(tensions, tip_force, tip_moment)
    sol = jc.solve(robot, ld)
    assert sol.converged
    force, moment = global_imbalance(robot, sol, ld, _hybrid_point_loads(robot, sol))
    np.testing.assert_allclose(force, 0.0, atol=1e-9)
    np.testing.assert_allclose(moment, 0.0, atol=1e-10)


def test_global_equilibrium_fails_without_pass_through_loads():
    # The check above can fail: the Rucker-Webster convention (no loads from tendons that
    # pass an interface) misses global equilibrium by ~tau |t+ - t-| when the rod twists.
    ld = loads([0.42, 4.16, 3.94, 0.0, 4.38, 0.29], [0.0, -0.2, 0.1])
    ours = jc.solve(rao(), ld)
    rw = jc.solve(rao_rw_convention(), ld)
    assert ours.converged and rw.converged
    f_ours, _ = global_imbalance(rao(), ours, ld)
    f_rw, _ = global_imbalance(rao_rw_convention(), rw, ld)
    assert np.abs(f_ours).max() < 1e-7
    assert np.abs(f_rw).max() > 1e-5


def _reference_cases():
    rng = np.random.default_rng(1)
    cases = [([4.0, 0, 0, 0, 2, 0], [0, 0, 0])]
    for _ in range(5):
        t = rng.uniform(0, 5, 6) * (rng.uniform(size=6) < 0.6)
        cases.append((t.tolist(), [0, 0, 0]))
    for _ in range(3):
        t = rng.uniform(0, 2.5, 6) * (rng.uniform(size=6) < 0.5)
        f = rng.normal(size=3)
        cases.append((t.tolist(), (0.3 * rng.uniform() * f / np.linalg.norm(f)).tolist()))
    return cases


@pytest.mark.parametrize("tensions, tip_force", _reference_cases())
def test_matches_independent_scipy_formulation(tensions, tip_force):
    # Same physics in NumPy/SciPy (DOP853 at rtol 1e-10, LM): tips within 10 um, and in
    # fact far closer. Both from the straight guess.
    sb = scipy_baseline()
    ref = sb.solve(sb.rao2021_spec(), np.array(tensions), tip_force=np.array(tip_force), reference=True)
    sol = jc.solve(rao_rw_convention(), loads(tensions, tip_force))
    assert sol.converged
    if ref["success"]:
        err = np.linalg.norm(np.asarray(sol.outputs.tip_position) - ref["tip_position"])
        assert err < 1e-6
    # The default model (with pass-through loads) also converges from straight.
    assert jc.solve(rao(), loads(tensions, tip_force)).converged


def test_hard_cases_converge_from_straight():
    # The example of tdcr-modeling c++/main.cpp, 5 N on several tendons, tip forces of
    # 0.3 N with tendons.
    cases = [
        ([4, 0, 0, 0, 2, 0], [0, 0, 0]),
        ([5, 5, 0, 5, 0, 0], [0, 0, 0]),
        ([5, 0, 0, 0, 5, 5], [0, 0, 0]),
        ([0, 5, 0, 5, 0, 0], [0.3, 0, 0]),
        ([3, 0, 0, 0, 2, 0], [0, -0.3, 0]),
        ([2, 0, 2, 0, 0, 2], [0, 0.0, -0.3]),
    ]
    for t, f in cases:
        sol = jc.solve(rao(), loads(t, f))
        assert sol.converged, (t, f, sol.residual)
        assert sol.residual < 1e-9


def test_nonconvergence_is_a_result_code():
    # A hard case (tendons and a 0.3 N tip force) within one Newton iteration and no
    # continuation: an honest failure code and a finite residual, no exception.
    sol = jc.solve(rao(), loads([0, 5, 0, 5, 0, 0], [0.3, 0, 0]), max_steps=1, max_continuation_steps=0)
    assert not sol.converged
    assert sol.result == jc.RESULTS.continuation_failed
    assert "continuation" in jc.RESULTS[sol.result]
    assert np.isfinite(sol.residual) and sol.residual > 1e-9
