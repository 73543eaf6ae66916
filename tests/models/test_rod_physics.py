"""Global equilibrium, the independent SciPy formulation, and hard cases."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import global_imbalance, hybrid_robot, loads, rao, rao_rw_convention, scipy_baseline

import jaxcontinuum as jc
from jaxcontinuum.rod import FlexibleSegment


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
    pts.append((np.asarray(o.tip_position) + tip_R @ np.asarray(robot.tip_center_of_mass), float(robot.tip_mass) * g))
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


def _dense_rucker_webster(seg, s, h, strain, u, tensions, f_dist):
    """`(v', u')` from the matrices of Rucker & Webster (2011, eq. 14) as printed, built
    tendon by tendon in NumPy and solved by LAPACK: an independent check of
    `rod_derivatives`, which solves the system by 3 x 3 blocks with explicit inverses."""
    from jaxcontinuum._lie import quat_to_rot

    def hat(x):
        return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])

    r, dr, ddr = (np.asarray(x) for x in seg.routing.derivatives(jnp.asarray(s)))
    R = np.asarray(quat_to_rot(jnp.asarray(h)))
    k_se, k_bt = np.asarray(seg.k_se), np.asarray(seg.k_bt)
    v = strain + np.array([0.0, 0.0, 1.0])
    A, G, B, H = (np.zeros((3, 3)) for _ in range(4))
    a, b = np.zeros(3), np.zeros(3)
    for i in range(len(tensions)):
        q = v + np.cross(u, r[i]) + dr[i]
        A_i = -tensions[i] * hat(q) @ hat(q) / np.linalg.norm(q) ** 3
        A, G, B, H = A + A_i, G - A_i @ hat(r[i]), B + hat(r[i]) @ A_i, H - hat(r[i]) @ A_i @ hat(r[i])
        a_i = A_i @ (np.cross(u, q) + np.cross(u, dr[i]) + ddr[i])
        a, b = a + a_i, b + np.cross(r[i], a_i)
    n_b, m_b = k_se * strain, k_bt * (u - np.asarray(seg.precurvature))
    d = -np.cross(u, n_b) - R.T @ f_dist - a
    c = -np.cross(u, m_b) - np.cross(v, n_b) - b
    lhs = np.block([[np.diag(k_se) + A, G], [B, np.diag(k_bt) + H]])
    return np.linalg.solve(lhs, np.concatenate([d, c]))


def test_vector_field_matches_dense_rucker_webster_system():
    # Second formulation of the vector field: helical routing (r' and r'' nonzero),
    # precurvature, gravity, random states. Both are float64 solves of the same 6 x 6
    # system (condition ~ K_se / K_bt ~ 1e6 before the dimensions are scaled out); 1e-9
    # relative leaves rounding margin (measured: ~2e-16).
    from jaxcontinuum.rod import HelicalRouting
    from jaxcontinuum.rod._vector_field import rod_derivatives

    seg = FlexibleSegment(
        length=0.2,
        youngs_modulus=54e9,
        shear_modulus=54e9 / 2.6,
        outer_radius=0.7e-3,
        routing=HelicalRouting(np.full(3, 8e-3), np.array([0.0, 2.0, 4.0]), np.array([5.0, -3.0, 10.0])),
        precurvature=np.array([0.5, -1.0, 0.2]),
    )
    rng = np.random.default_rng(3)
    states = [
        (
            rng.normal(size=4),
            1e-4 * rng.normal(size=3),
            5.0 * rng.normal(size=3),
            rng.uniform(0.0, 5.0, 3),
            rng.normal(size=3),
        )
        for _ in range(3)
    ]
    # One compiled, vmapped evaluation (eager dispatch would be slower than compiling).
    field = jax.jit(jax.vmap(lambda *x: rod_derivatives(seg, jnp.asarray(0.07), jnp.zeros(3), *x)[2:4]))
    dv, du = field(*(jnp.asarray(np.stack(x)) for x in zip(*states)))
    for k, (h, strain, u, tensions, f_dist) in enumerate(states):
        ref = _dense_rucker_webster(seg, 0.07, h, strain, u, tensions, f_dist)
        np.testing.assert_allclose(np.asarray(dv[k]), ref[:3], rtol=1e-9, atol=1e-9 * np.abs(ref[:3]).max())
        np.testing.assert_allclose(np.asarray(du[k]), ref[3:], rtol=1e-9, atol=1e-9 * np.abs(ref[3:]).max())
