"""The actuation Jacobian of TakoBot against finite differences of the forward solve,
and the shared resolved-rate inverse kinematics (`jaxcontinuum._ik`) on it."""

import jax.numpy as jnp
import numpy as np
import pytest
from _takobot import k_nz_squared, REV, SLIDING, solve, tip_pose, tip_position, wire_tension_spread
from helpers import central_difference

import jaxcontinuum as jc
from jaxcontinuum._ik import line_targets, resolved_rate_step, track_path

# A bent pose, away from the straight robot (where d tip_z / d phi = 0).
PHI = jnp.array([2.0 * REV, 1.0 * REV, 0.5 * REV, -0.5 * REV])


@pytest.fixture(scope="module")
def bent():
    sol = solve(SLIDING, PHI)
    assert sol.converged and sol.outputs.status == 0
    return sol


@pytest.mark.parametrize("output", [tip_position, tip_pose])
def test_jacobian_matches_central_differences(bent, output):
    """J = dp/dphi - dp/dv (dw/dv)^-1 dw/dphi (eq. 20) against central differences of
    solves warm-started at the solution (h = 1e-3 rad: truncation ~h^2 |p'''| ~ 1e-9,
    solver noise 1e-12 / h ~ 1e-9; both far below the 1e-6 relative tolerance times
    |J| ~ 5e-3 m/rad)."""
    J = np.asarray(jc.actuation_jacobian(SLIDING, bent, PHI, output))
    assert J.shape == ((3, 4) if output is tip_position else (6, 4))

    def f(phi):
        s = solve(SLIDING, phi, guess=bent.value)
        assert s.converged
        return np.asarray(output(s.outputs))

    fd = central_difference(f, np.asarray(PHI), 1e-3)
    np.testing.assert_allclose(J, fd, rtol=0, atol=1e-6 * np.max(np.abs(J)))
    assert np.max(np.abs(J)) > 1e-3  # m/rad


def test_resolved_rate_step_moves_tip_by_dp(bent):
    """A 1 mm step along x is met to first order: the remainder is second order
    (|dp|^2 / curvature scale ~ 1e-3^2 / 0.05 m = 2e-5 m); we allow 10 % of |dp|."""
    dp = jnp.array([1e-3, 0.0, 0.0])
    dphi = resolved_rate_step(SLIDING, bent, PHI, dp, tip_position)
    new = solve(SLIDING, PHI + dphi, guess=bent.value)
    moved = np.asarray(new.outputs.tip_position - bent.outputs.tip_position)
    assert np.linalg.norm(moved - dp) < 0.1 * 1e-3
    # The minimum-norm solution (no null-space term) is orthogonal to the null space.
    J = np.asarray(jc.actuation_jacobian(SLIDING, bent, PHI, tip_position))
    _, _, vt = np.linalg.svd(J)
    assert abs(vt[-1] @ np.asarray(dphi)) < 1e-10 * np.linalg.norm(dphi)


@pytest.mark.parametrize("potential", [k_nz_squared, wire_tension_spread])
def test_null_space_step_decreases_potential_not_position(bent, potential):
    """With dp = 0 the null-space step (eqs. 21-23) leaves the tip in place to first
    order and lowers the potential: the seed's k_nz^2 and a user-given potential of the
    wire tensions. The step is clipped to 0.5 rad so the first-order argument holds."""
    dphi = resolved_rate_step(
        SLIDING, bent, PHI, jnp.zeros(3), tip_position, potential, null_gain=1.0, max_null_step=0.5
    )
    assert 1e-3 < np.linalg.norm(dphi) <= 0.5 + 1e-12
    J = np.asarray(jc.actuation_jacobian(SLIDING, bent, PHI, tip_position))
    np.testing.assert_allclose(J @ np.asarray(dphi), 0.0, atol=1e-12)
    new = solve(SLIDING, PHI + dphi, guess=bent.value)
    assert new.converged
    moved = np.linalg.norm(np.asarray(new.outputs.tip_position - bent.outputs.tip_position))
    assert moved < 1e-3  # second order in |dphi| * |J| ~ 0.5 * 5e-3 m
    assert potential(new.outputs) < potential(bent.outputs)


@pytest.mark.slow
def test_track_line():
    """10 steps of 1 mm in the bending plane (sec. 4.2: lateral, then up) from a pose
    bent in the y-z plane: every step lands within the second-order error of one step
    of its target (largest on the first, where the motors move ~0.3 rev per mm: 0.34 mm
    measured, 0.4 mm allowed; tens of um after), and the error
    does not accumulate."""
    phi0 = jnp.array([3.0, 3.0, 0.0, 3.0]) * REV
    start = solve(SLIDING, phi0)
    for direction in ([0.0, -1.0, 0.0], [0.0, 0.0, -1.0]):
        targets = line_targets(start.outputs.tip_position, jnp.array(direction), 10e-3, 10)
        path = track_path(SLIDING, phi0, targets, tip_position, guess=start.value)
        assert np.all(path.converged) and np.all(path.outputs.status == 0)
        assert np.max(path.error) < 400e-6 and np.median(path.error[1:]) < 60e-6
        assert path.error[-1] < 60e-6
        # The tip really moved 10 mm.
        assert abs(np.linalg.norm(path.position[-1] - path.position[0]) - 10e-3) < 1e-4
