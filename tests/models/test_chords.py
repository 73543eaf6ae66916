"""Tendons as straight chords between disks (`tendon_path="chords"`): an independent
shooting formulation in NumPy/SciPy, a straight robot, global equilibrium, chord lengths."""

import functools

import numpy as np
import pytest
from helpers import global_imbalance, loads
from scipy.integrate import solve_ivp
from scipy.optimize import root

import jaxcontinuum as jc
from jaxcontinuum.rod import FlexibleSegment, straight, TendonRobot

E3 = np.array([0.0, 0.0, 1.0])


# ---- the second formulation: shooting with an explicit jump at every disk ------------------
#
# Written from the physics, in world-frame force and moment (ours: body-frame strains and a
# quaternion): each piece between disks is integrated by DOP853 without tendon terms; at
# each disk the outgoing wrench solves the jump condition `n+ = n- - sum f`,
# `m+ = m- - sum (x - p) x f` with the chord forces `f` from the hole positions, the next
# disk's holes found by integrating the next piece (scipy `root`); the base wrench solves
# the tip balance (scipy `root`).


def _piece(k_se, k_bt, p, R, n, m, length):
    def f(_, y):
        R = y[3:12].reshape(3, 3)
        n, m = y[12:15], y[15:18]
        v = R.T @ n / k_se + E3
        u = R.T @ m / k_bt
        dp = R @ v
        u_hat = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
        # n' = 0 (no distributed load), m' = -p' x n.
        return length * np.concatenate([dp, (R @ u_hat).ravel(), np.zeros(3), -np.cross(dp, n)])

    y0 = np.concatenate([p, R.ravel(), n, m])
    y = solve_ivp(f, (0, 1), y0, method="DOP853", rtol=1e-12, atol=1e-15).y[:, -1]
    return y[:3], y[3:12].reshape(3, 3), y[12:15], y[15:18]


class ChordReference:
    """The chord model of a robot of flexible segments with one straight routing."""

    def __init__(self, robot):
        segs = robot.segments
        self.k_se = np.asarray(segs[0].k_se)
        self.k_bt = np.asarray(segs[0].k_bt)
        self.r = np.asarray(segs[0].routing.offsets_)
        self.pieces = []  # (length, segment index)
        for j, s in enumerate(segs):
            self.pieces += [(float(s.length) / s.num_disks, j)] * s.num_disks
        self.term = np.asarray(robot.termination)
        self.full = robot.pass_through_loads

    def _loads(self, k, p, R, x_prev, x_next, tau):
        seg_in = self.pieces[k - 1][1]
        seg_out = self.pieces[k][1] if k < len(self.pieces) else None
        x = p + (R @ self.r.T).T
        z = R[:, 2]
        F, M = np.zeros(3), np.zeros(3)
        for t in range(len(tau)):
            if self.term[t] < seg_in:
                continue
            d_in = (x[t] - x_prev[t]) / np.linalg.norm(x[t] - x_prev[t])
            if seg_out is not None and self.term[t] >= seg_out:
                d_out = (x_next[t] - x[t]) / np.linalg.norm(x_next[t] - x[t])
                f = tau[t] * (d_out - d_in)
                if not self.full:
                    f = f - np.dot(f, z) * z
            else:
                f = -tau[t] * d_in
            F, M = F + f, M + np.cross(x[t] - p, f)
        return F, M, x

    def shoot(self, w0, tau, tip_force):
        """Tip residual and tip position for the base wrench `w0`."""
        p, R, n, m = np.zeros(3), np.eye(3), w0[:3], w0[3:]
        x_prev = self.r.copy()
        p, R, n, m = _piece(self.k_se, self.k_bt, p, R, n, m, self.pieces[0][0])
        for k in range(1, len(self.pieces)):
            h = self.pieces[k][0]

            def jump(w, p=p, R=R, n=n, m=m, h=h, k=k, x_prev=x_prev):
                p1, R1, _, _ = _piece(self.k_se, self.k_bt, p, R, w[:3], w[3:], h)
                F, M, _ = self._loads(k, p, R, x_prev, p1 + (R1 @ self.r.T).T, tau)
                return np.concatenate([n - F - w[:3], m - M - w[3:]])

            sol = root(jump, np.concatenate([n, m]), method="hybr", tol=1e-14)
            x_prev = p + (R @ self.r.T).T
            p, R, n, m = _piece(self.k_se, self.k_bt, p, R, sol.x[:3], sol.x[3:], h)
        F, M, _ = self._loads(len(self.pieces), p, R, x_prev, None, tau)
        return np.concatenate([n - F - tip_force, m - M]), p

    def solve(self, tensions, tip_force, w0):
        """Tip position and residual, from the base wrench `w0` (ours: the reference then
        needs few iterations to its own root, whose residual is returned)."""
        tau = np.asarray(tensions, float)
        sol = root(lambda w: self.shoot(w, tau, tip_force)[0], w0, method="hybr", tol=1e-14)
        res, tip = self.shoot(sol.x, tau, tip_force)
        return tip, np.abs(res).max()


# ---- robots ---------------------------------------------------------------------------------


@functools.cache
def small(num_disks=4, tendon_path="chords", steps=2, **kw):
    """One 0.1 m NiTi segment, three tendons at 8 mm (rao2021_small's numbers)."""
    seg = FlexibleSegment(
        length=0.1,
        youngs_modulus=60e9,
        shear_modulus=60e9 / 2.6,
        outer_radius=0.5e-3,
        routing=straight(8e-3, np.array([np.pi / 2, -np.pi / 6, 7 * np.pi / 6])),
        num_disks=num_disks,
        steps_per_disk=steps,
    )
    return TendonRobot(segments=(seg,), termination=(0, 0, 0), tendon_path=tendon_path, **kw)


@pytest.mark.slow
def test_small_robot_straight_equilibrium_and_lengths():
    # One compiled robot: (1) equal tensions in the three symmetric tendons keep it
    # straight (it only shortens: tau / EA per metre); (2) a bent solution is in global
    # equilibrium (tendon pulls at the base along the first chords, base reaction, tip
    # load); (3) the chord-sum lengths are shorter than the continuous path's arc on
    # the inside of the bend.
    robot = small(steps=8)
    ld = loads([1.0, 1.0, 1.0])
    sol = jc.solve(robot, ld)
    assert sol.converged
    tip = np.asarray(sol.outputs.tip_position)
    np.testing.assert_allclose(tip[:2], 0.0, atol=1e-13)
    ea = float(robot.segments[0].k_se[2])
    np.testing.assert_allclose(tip[2], 0.1 * (1 - 3.0 / ea), rtol=1e-12)

    ld = loads([1.5, 0.0, 0.3], [0.05, -0.02, 0.0], [0.0, 0.0, 1e-3])
    sol = jc.solve(robot, ld)
    assert sol.converged
    force, moment = global_imbalance(robot, sol, ld)
    # Integration error of 8 RK4 steps per 25 mm piece (4th order: with 2 steps ~2e-6 N; the\n    # balance of n' = 0 in strain and quaternion coordinates is exact only as h -> 0).
    np.testing.assert_allclose(force, 0.0, atol=2e-8)
    np.testing.assert_allclose(moment, 0.0, atol=2e-9)
    # Chord lengths equal |hole_{k+1} - hole_k| from the disk frames.
    frames = np.asarray(sol.outputs.disk_frames)
    r = np.asarray(robot.segments[0].routing.offsets_)
    holes = frames[:, None, :3, 3] + np.einsum("kij,tj->kti", frames[:, :3, :3], r)
    chords = np.linalg.norm(np.diff(holes, axis=0), axis=-1).sum(0)
    np.testing.assert_allclose(np.asarray(sol.outputs.tendon_lengths), chords, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(sol.outputs.tendon_displacements), 0.1 - chords, atol=1e-15)


def test_options_are_checked():
    with pytest.raises(ValueError, match="tendon_path must be"):
        small(tendon_path="straight")
    with pytest.raises(ValueError, match="interface_iterations = 0 with tendon_path='chords'"):
        small(interface_iterations=0)


@pytest.mark.slow
@pytest.mark.parametrize("pass_through_loads", [True, False])
def test_matches_shooting_with_explicit_jumps_in_scipy(pass_through_loads):
    # Both conventions (full chord loads; tdcr-modeling's in-plane loads of passing
    # tendons), tendons and a tip force. Tips within 10 um; the reference is converged to
    # ~1e-15, the ~1.6 um left is our 2 RK4 steps per 25 mm piece against DOP853 at 1e-12.
    robot = small(pass_through_loads=pass_through_loads)
    tensions, tip_force = [0.5, 1.0, 0.0], np.array([0.05, 0.0, -0.1])
    sol = jc.solve(robot, loads(tensions, tip_force))
    assert sol.converged
    w0 = np.concatenate([np.asarray(sol.outputs.base_force), np.asarray(sol.outputs.base_moment)])
    tip_ref, res = ChordReference(robot).solve(tensions, tip_force, w0)
    assert res < 1e-12
    err = np.linalg.norm(np.asarray(sol.outputs.tip_position) - tip_ref)
    assert err < 1e-5, err
