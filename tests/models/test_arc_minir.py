"""MINIR-II: central routing (eqs. 1-2), joints (5-7), PoE (8-16), spatial Jacobian
(17-22), force model (23-24), the equilibrium model on the shared layer, the preset."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference

import jaxcontinuum as jc
from jaxcontinuum import arc
from jaxcontinuum.cli._adapters._arc import MINIR2
from jaxcontinuum.presets._minir2 import max_displacement, minir2

MODEL = minir2()
ARC_MODEL = minir2(kinematics="arc")
S = 20e-3
R1, R2 = float(MODEL.r1), float(MODEL.r2)


@jax.jit
def _solve(model, phi):
    return jc.solve(model, phi)


@pytest.fixture(scope="module")
def bent():
    """A 3D configuration: every segment bent in its own plane."""
    alpha = jnp.array([[0.5, 0.3], [-0.2, 0.6], [0.7, -0.1]])
    return alpha, MODEL.displacements(alpha)


# ---- eqs. 1-2: the law of cosines ------------------------------------------------------


@pytest.mark.parametrize("alpha", [1e-4, 0.3, 1.2, -0.8])
def test_chord_law_of_cosines_and_exact_chord(alpha):
    R = S / alpha
    # Eq. 1 verbatim (with its square root): the triangle A'CD'.
    eq1 = np.sqrt((R - R1) ** 2 + (R - R2) ** 2 - 2 * (R - R1) * (R - R2) * np.cos(S / R))
    l = float(arc.chord_length(alpha, S, R1, R2))
    # The verbatim form cancels ~R^2 eps / l^2 ~ 2e-8 relative at alpha = 1e-4 (R = 200 m).
    np.testing.assert_allclose(l, eq1, rtol=1e-12 if abs(alpha) > 1e-3 else 1e-6)
    # Planar bending towards the tendon at 0 deg: the true 3D distance between the holes.
    frame_b = arc.arc_transform(jnp.array([0.0, alpha / S]), S)
    np.testing.assert_allclose(l, arc.exact_chord_length(frame_b, 0.0, R1, R2), rtol=1e-13)


def test_straight_chord_and_small_bend_slope():
    l0 = float(arc.straight_chord_length(S, R1, R2))
    np.testing.assert_allclose(l0, np.hypot(S, R1 - R2), rtol=1e-15)
    np.testing.assert_allclose(float(arc.chord_length(0.0, S, R1, R2)), l0, rtol=1e-15)
    # dl/dalpha at 0 = -S (r1 + r2) / (2 l0) (expanding l^2 to first order in alpha).
    slope = float(jax.grad(lambda a: arc.chord_length(a, S, R1, R2))(0.0))
    np.testing.assert_allclose(slope, -S * (R1 + R2) / (2 * l0), rtol=1e-12)


# ---- eqs. 5-16: joints and the product of exponentials --------------------------------


def _rx(a):
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def _ry(a):
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def test_poe_equals_eq16_and_disk_position_is_the_arc(bent):
    alpha, _ = bent
    psi = MODEL.joints(alpha)
    frames = np.asarray(arc.poe_frames(psi))
    cc = np.asarray(arc.compose(jnp.stack([-alpha[:, 1], alpha[:, 0]], 1) / S, jnp.full(3, S)))
    # Eq. 16 (in our axes): g = G Trans(d3 e_z) G, G = R_y(-theta_1) R_x(theta_2).
    t1, t2, d3 = np.asarray(psi[0])
    G = _ry(-t1) @ _rx(t2)
    np.testing.assert_allclose(frames[1, :3, :3], G @ G, atol=1e-15)
    np.testing.assert_allclose(frames[1, :3, 3], d3 * G[:, 2], atol=1e-17)
    # The seed's entries of eq. 16, last column, in its axes (y_seed = z, z_seed = -y):
    # (-C2 S1 d3, C1 C2 d3, S2 d3).
    np.testing.assert_allclose(
        [frames[1, 0, 3], frames[1, 2, 3], -frames[1, 1, 3]],
        [-np.cos(t2) * np.sin(t1) * d3, np.cos(t1) * np.cos(t2) * d3, np.sin(t2) * d3],
        atol=1e-17,
    )
    # The model's closed form of eq. 16 is the product of exponentials, for all disks.
    np.testing.assert_allclose(MODEL.frames(alpha), frames, atol=1e-15)
    # Disk b of the first segment is exactly at the end of the CC arc (eqs. 5-7).
    np.testing.assert_allclose(frames[1, :3, 3], cc[1, :3, 3], atol=1e-17)
    # Its tangent too? Only in the plane of one pair; in between the PoE orientation
    # carries a twist: measured here, of order theta^2 sin(2 delta).
    twist = np.arccos(np.clip((np.trace(frames[1, :3, :3].T @ cc[1, :3, :3]) - 1) / 2, -1, 1))
    assert 1e-3 < twist < 0.05


@pytest.mark.parametrize("delta", [0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi])
def test_poe_equals_arc_in_the_tendon_planes(delta):
    theta = np.pi / 4
    alpha = jnp.tile(jnp.array([2 * theta * np.cos(delta), 2 * theta * np.sin(delta)]), (3, 1))
    np.testing.assert_allclose(MODEL.frames(alpha), ARC_MODEL.frames(alpha), atol=1e-15)
    psi = np.asarray(MODEL.joints(alpha))[0]
    # Eqs. 5-7: planar bending towards x (delta = 0) is theta_1 = -theta, theta_2 = 0.
    if delta == 0.0:
        np.testing.assert_allclose(psi, [-theta, 0.0, S * np.sin(theta) / theta], atol=1e-15)
    # Eq. 5 as printed, atan(1 / (tan theta cos delta)) - pi/2, holds for cos delta > 0
    # and is off by -pi for cos delta < 0; ours is branch-correct.
    if delta == np.pi:
        np.testing.assert_allclose(psi[0], theta, atol=1e-15)
        printed = np.arctan(1 / (np.tan(theta) * np.cos(delta))) - np.pi / 2
        np.testing.assert_allclose(printed, psi[0] - np.pi, atol=1e-12)


def test_joints_smooth_at_straight():
    J = np.asarray(jax.jacfwd(lambda a: arc.segment_joints(a, S))(jnp.zeros(2)))
    # theta_1 = -alpha_x / 2, theta_2 = -alpha_y / 2 to first order; d3 stationary.
    np.testing.assert_allclose(J, [[-0.5, 0.0], [0.0, -0.5], [0.0, 0.0]], atol=1e-15)


def _tip_frame(p):
    return arc.poe_frames(p.reshape(-1, 3))[-1]


_tip_frame_and_jacobian = jax.jit(lambda p: (_tip_frame(p), jax.jacfwd(_tip_frame)(p)))


def _spatial_velocity_jacobian(psi):
    """(dg/dpsi) g^-1, vee'd, by autodiff: an independent spatial Jacobian."""
    G, dG = (np.asarray(a) for a in _tip_frame_and_jacobian(psi.reshape(-1)))
    cols = []
    for i in range(dG.shape[-1]):
        Xi = dG[..., i] @ np.linalg.inv(G)
        cols.append(np.concatenate([Xi[:3, 3], [Xi[2, 1], Xi[0, 2], Xi[1, 0]]]))
    return np.stack(cols, axis=1)


def test_spatial_jacobian_against_autodiff(bent):
    alpha, _ = bent
    psi = MODEL.joints(alpha)
    J = np.asarray(jax.jit(arc.spatial_jacobian)(psi))
    assert J.shape == (6, 9)
    np.testing.assert_allclose(J, _spatial_velocity_jacobian(psi), atol=1e-14)
    # Eqs. 17, 22: the theta_1 column is xi_1 + xi'_4: joint 1 through the origin about
    # -y (seed: z), v = 0, plus joint 4 about G (-y) through disk b.
    t1, t2, _ = np.asarray(psi[0])
    G = _ry(-t1) @ _rx(t2)
    np.testing.assert_allclose(J[3:, 0], [0, -1, 0] + G @ [0, -1, 0], atol=1e-15)
    p_b = np.asarray(arc.poe_frames(psi))[1, :3, 3]
    np.testing.assert_allclose(J[:3, 0], -np.cross(G @ [0, -1, 0], p_b), atol=1e-16)


# ---- section V: the force model --------------------------------------------------------


def test_force_model_virtual_work_and_energy(bent):
    alpha, _ = bent
    psi = MODEL.joints(alpha)
    F = jnp.array([0.03, -0.02, 0.05])
    M = jnp.array([1e-4, 2e-4, -1e-4])
    beta = MODEL.flexural_rigidity
    tau = np.asarray(jax.jit(arc.tip_generalized_forces)(psi, F, M, beta, MODEL.lengths))
    # Second formulation: the virtual work of F and M. d/dpsi (F . p) + (M . omega) with
    # omega from dR R^T, plus grad E_e with its d3 entry dropped.
    G, dG = (np.asarray(a) for a in _tip_frame_and_jacobian(psi.reshape(-1)))
    work = []
    for i in range(9):
        W = dG[:3, :3, i] @ G[:3, :3].T
        omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
        work.append(dG[:3, 3, i] @ np.asarray(F) + omega @ np.asarray(M))
    grad_e = np.array(jax.grad(arc.elastic_energy)(psi, beta, MODEL.lengths))
    grad_e[:, 2] = 0.0
    np.testing.assert_allclose(tau.reshape(-1), np.array(work) + grad_e.reshape(-1), atol=1e-14)


def test_elastic_energy_closed_form():
    beta = MODEL.flexural_rigidity
    for theta in (1e-4, 0.3, 0.7):
        psi = jnp.tile(jnp.array([-theta, 0.0, S]), (3, 1))
        # Planar: E = 2 beta theta^2 / S per segment; dE/dtheta_1 = 4 beta theta_1 / S (eq. 23).
        np.testing.assert_allclose(
            arc.elastic_energy(psi, beta, MODEL.lengths), 3 * 2 * 3.7e-5 * theta**2 / S, rtol=1e-12
        )
        g = np.asarray(jax.grad(arc.elastic_energy)(psi, beta, MODEL.lengths))
        np.testing.assert_allclose(g[:, 0], 4 * 3.7e-5 * (-theta) / S, rtol=1e-9)
    # 3D: theta from cos(theta) = cos(theta_1) cos(theta_2); equals |alpha| / 2.
    alpha = jnp.array([[0.5, 0.3], [0.0, 0.0], [0.2, -0.6]])
    th2 = jax.vmap(lambda p: arc._poe.bending_angle_sq(p))(MODEL.joints(alpha))
    np.testing.assert_allclose(th2, 0.25 * jnp.sum(alpha**2, 1), rtol=1e-12, atol=1e-30)
    assert np.all(np.isfinite(np.asarray(jax.grad(arc.elastic_energy)(MODEL.joints(alpha), beta, MODEL.lengths))))


def test_wahl_flexural_rigidity():
    # beta = 2 S E I G / (pi n R (2G + E)), G = E / 2.6 (section V's numbers), by hand:
    # 2 * 0.02 * 3e8 * 1.02e-13 * 1.1538e8 / (pi * 5 * 2.1e-3 * (2.3077e8 + 3e8)).
    G = 300e6 / 2.6
    hand = 2 * 0.02 * 300e6 * 1.02e-13 * G / (np.pi * 5 * 2.1e-3 * (2 * G + 300e6))
    np.testing.assert_allclose(float(minir2("formula").flexural_rigidity[0]), hand, rtol=1e-14)
    np.testing.assert_allclose(hand, 8.066e-6, rtol=1e-3)
    np.testing.assert_allclose(float(MODEL.flexural_rigidity[0]), 3.7e-5)  # section II


def test_blocked_force_ratio_closed_form_at_straight():
    # At theta = 0: -dl/dtheta = S (r1 + r2) / l0, and both conjugate displacements (the
    # chord d3, the lateral dx/dtheta) are S, so either ratio is (r1 + r2) / l0.
    for component in ("lateral", "perpendicular"):
        r = float(arc.blocked_force_ratio(0.0, S, R1, R2, component=component))
        np.testing.assert_allclose(r, (R1 + R2) / np.hypot(S, R1 - R2), rtol=1e-12)
    # The perpendicular component against a central difference of the chord (h = 1e-6
    # rad: error ~ h^2 l^(3) ~ 1e-15) over the chord d3 = S sin(theta) / theta.
    for theta in (np.radians(15), np.radians(30)):
        dl = central_difference(lambda t: arc.chord_length(2 * t[0], S, R1, R2), [theta], 1e-6)[0]
        d3 = S * np.sin(theta) / theta
        r = float(arc.blocked_force_ratio(theta, S, R1, R2, component="perpendicular"))
        np.testing.assert_allclose(r, -dl / d3, rtol=1e-7)


# `blocked_force_ratio` before the `component` argument (it computed the perpendicular
# component only), at theta = 0, 5, 15, 30, 45 deg, S = 20 mm: the regression values.
_PERPENDICULAR_BEFORE = {
    (1.5e-3, 2.7e-3): [
        0.2096230175478135,
        0.2384467516200227,
        0.2932587455862406,
        0.3694882316641608,
        0.4401321800429556,
    ],
    (0.0, 6.17e-3): [
        0.2947908184830807,
        0.32926239668322155,
        0.39488333964480254,
        0.48518816592631964,
        0.5648385878772813,
    ],
    (1e-3, 4e-3): [
        0.24723408821707443,
        0.2772464321430343,
        0.33400619163403583,
        0.4118126636739356,
        0.48171082566249684,
    ],
}


@pytest.mark.parametrize("radii", list(_PERPENDICULAR_BEFORE))
def test_blocked_force_ratio_perpendicular_is_unchanged(radii):
    thetas = np.radians([0.0, 5.0, 15.0, 30.0, 45.0])
    r = arc.blocked_force_ratio(thetas, S, *radii, component="perpendicular")
    np.testing.assert_allclose(r, _PERPENDICULAR_BEFORE[radii], rtol=1e-13)


def _virtual_work_ratio_numpy(theta, r1, r2, h=1e-6):
    """`F_kx / F_T` from the virtual-work balance `F_T dl + F_kx dx = 0` at fixed arc
    length, in NumPy only: the chord `l` by eq. 1 verbatim (R = S / (2 theta)) and the
    tip's lateral coordinate `x = R (1 - cos(S / R))` of the arc, both differentiated by
    central differences in theta."""

    def chord(t):
        R = S / (2 * t)
        return np.sqrt((R - r1) ** 2 + (R - r2) ** 2 - 2 * (R - r1) * (R - r2) * np.cos(S / R))

    def lateral(t):
        R = S / (2 * t)
        return R * (1 - np.cos(S / R))

    dl = (chord(theta + h) - chord(theta - h)) / (2 * h)
    dx = (lateral(theta + h) - lateral(theta - h)) / (2 * h)
    return -dl / dx, dx


@pytest.mark.parametrize("radii", [(R1, R2), (0.0, 5.1e-3), (3e-3, 1e-3)])
def test_blocked_force_ratio_lateral_against_virtual_work(radii):
    thetas = np.radians([5.0, 15.0, 30.0, 45.0, 60.0])
    lat = np.asarray(arc.blocked_force_ratio(thetas, S, *radii))  # the default: lateral
    np.testing.assert_array_equal(lat, arc.blocked_force_ratio(thetas, S, *radii, component="lateral"))
    for theta, r in zip(thetas, lat, strict=True):
        expected, dx = _virtual_work_ratio_numpy(theta, *radii)
        # Eq. 1 verbatim loses ~R^2 eps / l^2 relative; the differences h^2 ~ 1e-12.
        np.testing.assert_allclose(r, expected, rtol=1e-7)
        # The conjugate displacement in closed form: dx/dtheta = S (sin 2t / t - sin^2 t / t^2).
        np.testing.assert_allclose(dx, S * (np.sin(2 * theta) / theta - np.sin(theta) ** 2 / theta**2), rtol=1e-8)
    # dx/dtheta < d3 for theta > 0 (the chord shortens as it turns): the lateral ratio is
    # the larger one.
    perp = np.asarray(arc.blocked_force_ratio(thetas, S, *radii, component="perpendicular"))
    assert np.all(lat > perp)
    # Smooth through the straight segment (where eq. 1 verbatim cancels): the slope at 0
    # by autodiff is finite and that of the function itself.
    slope = float(jax.grad(lambda t: arc.blocked_force_ratio(t, S, *radii))(0.0))
    h = 1e-4
    fd = (arc.blocked_force_ratio(h, S, *radii) - arc.blocked_force_ratio(-h, S, *radii)) / (2 * h)
    np.testing.assert_allclose(slope, float(fd), rtol=1e-6)


def test_blocked_force_ratio_component_is_validated():
    with pytest.raises(ValueError, match="'normal'"):
        arc.blocked_force_ratio(0.1, S, R1, R2, component="normal")


def test_blocked_force_refit_of_the_hole_radii():
    # Fig. 11: 0.19 / 0.37 / 0.59 at 0 / 15 / 30 deg. Least squares over r1, r2 within the
    # disk (0 to 6.3 mm, the robot's radius), from several starts: the lateral component
    # fits at r1 = 0 (the bound; eq. 1 is symmetric in r1, r2, so equally r2 = 0),
    # r2 = 5.13 mm, rms 0.039; the perpendicular one only to rms 0.087 (the notebook).
    from scipy.optimize import least_squares

    measured = np.array([0.19, 0.37, 0.59])
    thetas = jnp.radians(jnp.array([0.0, 15.0, 30.0]))
    fits = {}
    for component in ("lateral", "perpendicular"):
        f = jax.jit(lambda p, c=component: arc.blocked_force_ratio(thetas, S, p[0] * 1e-3, p[1] * 1e-3, component=c))
        best = None
        for x0 in ([1.5, 2.7], [0.5, 5.0], [3.0, 3.0]):
            res = least_squares(lambda p: np.asarray(f(p)) - measured, x0, bounds=([0, 0], [6.3, 6.3]), xtol=1e-12)
            if best is None or res.cost < best.cost:
                best = res
        fits[component] = (np.sort(best.x), np.sqrt(np.mean(best.fun**2)))
    (lo, hi), rms = fits["lateral"]
    np.testing.assert_allclose([lo, hi], [0.0, 5.1255], atol=2e-3)
    np.testing.assert_allclose(rms, 0.03948, atol=1e-4)
    (lo, hi), rms = fits["perpendicular"]
    np.testing.assert_allclose([lo, hi], [0.0, 6.119], atol=2e-3)
    np.testing.assert_allclose(rms, 0.0867, atol=1e-4)
    # With the preset's design radii: rms 0.075 (lateral) and 0.135 (perpendicular).
    for component, expected in (("lateral", 0.0752), ("perpendicular", 0.1353)):
        r = np.asarray(arc.blocked_force_ratio(thetas, S, R1, R2, component=component))
        np.testing.assert_allclose(np.sqrt(np.mean((r - measured) ** 2)), expected, atol=1e-4)


def test_chord_angles_actuated_segment_and_distal_neighbour_read_alike():
    # Section IV, Figs. 8-10: the angle between consecutive chords. Pulling one segment's
    # tendon bends it by theta (its chord turns by theta from the proximal chord) and
    # leaves the distal segments straight, tangent to its end: the next chord turns by
    # 2 theta - theta = theta as well, the one after by 0.
    for seg in (0, 1):
        sol = _solve(MODEL, jnp.zeros(12).at[4 * seg].set(2e-3))
        theta = float(sol.outputs.bending_angles[seg])
        assert theta > 0.1
        measured = np.asarray(arc.chord_angles(sol.outputs.disk_frames))
        expected = np.zeros(3)
        expected[seg : seg + 2] = theta
        np.testing.assert_allclose(measured, expected, atol=1e-12)
        # The model's own bending angle (half the arc angle) is theta for the pulled
        # segment only.
        np.testing.assert_allclose(sol.outputs.bending_angles, np.eye(3)[seg] * theta, atol=1e-12)


# ---- the equilibrium model --------------------------------------------------------------


def test_solve_recovers_the_arc_and_is_feasible(bent):
    alpha, phi = bent
    sol = _solve(MODEL, phi)
    assert bool(sol.converged)
    np.testing.assert_allclose(sol.value.reshape(3, 2), alpha, atol=1e-9)
    assert bool(sol.outputs.feasible)
    np.testing.assert_allclose(sol.outputs.tendon_slack, 0.0, atol=1e-11)
    np.testing.assert_allclose(sol.outputs.bending_angles, 0.5 * jnp.hypot(alpha[:, 0], alpha[:, 1]), atol=1e-9)
    assert sol.outputs.disk_frames.shape == (4, 4, 4)


def test_central_routing_independence():
    # Pulling only the end segment's tendon leaves the base and middle segments straight:
    # the tendon's length in them is the (constant) centreline length (section II).
    phi = jnp.zeros(12).at[8].set(2e-3)
    sol = _solve(MODEL, phi)
    assert bool(sol.converged)
    np.testing.assert_allclose(sol.outputs.arc_angles[:2], 0.0, atol=1e-15)
    assert float(sol.outputs.arc_angles[2, 0]) > 0.1
    # Released tendons are slack: straight, feasible.
    sol = _solve(MODEL, -1e-3 * jnp.ones(12))
    np.testing.assert_allclose(sol.value, 0.0, atol=1e-15)
    assert bool(sol.converged) and bool(sol.outputs.feasible)


def test_antagonist_stretched_is_infeasible():
    # Tendon 0 pulled 2 mm, its antagonist (180 deg) paid out only 0.1 mm: the arc the
    # first needs would stretch the second by ~1.9 mm.
    phi = jnp.zeros(12).at[0].set(2e-3).at[2].set(-0.1e-3)
    sol = _solve(MODEL, phi)
    assert bool(sol.converged)
    assert not bool(sol.outputs.feasible)
    assert float(sol.outputs.tendon_slack[0, 2]) < -0.5e-3


def test_pulls_no_admissible_arc_produces():
    # Eq. 1 shortens the chord by 11.6 mm at alpha = pi (disk b turned 180 deg) and by
    # l0 - |r1 - r2| = 18.8 mm as the segment curls into a circle: a 15 mm pull has a root
    # beyond the admissible bend (flagged); a 25 mm pull, longer than the chord itself, has
    # none (a result code).
    l0 = float(arc.straight_chord_length(S, R1, R2))
    np.testing.assert_allclose(l0 - float(arc.chord_length(np.pi, S, R1, R2)), 11.6e-3, atol=0.1e-3)
    sol = _solve(MODEL, jnp.zeros(12).at[4].set(15e-3).at[6].set(-30e-3))
    assert not bool(sol.outputs.feasible)
    if bool(sol.converged):
        assert float(jnp.abs(sol.outputs.arc_angles[1, 0])) > np.pi
    sol = _solve(MODEL, jnp.zeros(12).at[4].set(25e-3))
    assert not bool(sol.converged)
    assert sol.result == jc.RESULTS.continuation_failed


def _tip_and_disk2(p):
    o = _solve(MODEL, p).outputs
    return jnp.concatenate([o.tip_position, o.disk_frames[2, :3, 3]])


_jac_tip_and_disk2 = jax.jit(jax.jacfwd(_tip_and_disk2))


def test_implicit_gradient_and_actuation_jacobian(bent):
    _, phi = bent
    J = np.asarray(_jac_tip_and_disk2(phi))
    sol = _solve(MODEL, phi)
    Ja = np.asarray(jc.actuation_jacobian(MODEL, sol, phi, lambda o: o.tip_position))
    # h = 1e-7 m on displacements of ~1 mm: truncation ~ h^2 * 1e3 m^-1, well below 1e-8.
    Jfd = central_difference(lambda p: _tip_and_disk2(jnp.asarray(p)), np.asarray(phi), 1e-7)
    np.testing.assert_allclose(J, Jfd, atol=1e-7)
    np.testing.assert_allclose(Ja, J[:3], atol=1e-12)
    # Independence in the Jacobian: segment 3's tendons do not move disk 3 (rows 3-5).
    np.testing.assert_allclose(J[3:, 8:], 0.0, atol=1e-16)
    assert np.abs(J[:3, 8:]).max() > 1.0


def test_bad_model_and_actuation_inputs():
    with pytest.raises(ValueError, match="12 tendon displacements"):
        jc.solve(MODEL, jnp.zeros(8))
    with pytest.raises(ValueError, match="lengths must be > 0"):
        arc.MinirII(lengths=jnp.array([0.02, -0.02, 0.02]), r1=1e-3, r2=2e-3, flexural_rigidity=jnp.full(3, 1e-5))
    with pytest.raises(ValueError, match="r2 must be >= 0"):
        arc.MinirII(lengths=jnp.full(3, 0.02), r1=1e-3, r2=-2e-3, flexural_rigidity=jnp.full(3, 1e-5))
    with pytest.raises(ValueError, match="kinematics"):
        minir2(kinematics="dh")
    with pytest.raises(ValueError, match="flexural_rigidity"):
        minir2(flexural_rigidity=-1.0)


# ---- the preset -------------------------------------------------------------------------


def test_preset_functions():
    model = MINIR2.build()
    assert MINIR2.name == "minir2" and MINIR2.jacobian_key == "tendon_displacements"
    (key,) = MINIR2.case_keys
    assert key.name == "tendon_displacements" and key.length(model) == 12 and key.unit == "m"
    cases = {"tendon_displacements": np.zeros((2, 12))}
    cases["tendon_displacements"][1, 4] = 3e-3  # middle segment, tendon at 0 deg
    cases["tendon_displacements"][1, 6] = -3e-3
    phi = MINIR2.actuation(model, cases)
    sol = jc.solve_batch(model, phi)
    assert np.all(sol.converged)
    rep = MINIR2.report(model, sol.outputs)
    assert rep["tip_position"].shape == (2, 3)
    assert rep["tip_rotation"].shape == (2, 3, 3)
    assert rep["disk_positions"].shape == (2, 4, 3)
    np.testing.assert_allclose(rep["tip_position"][0], [0, 0, 0.06], atol=1e-15)
    # Bending towards +x in the middle segment: the tip moves to +x, disk 2 does not move.
    assert rep["tip_position"][1, 0] > 0.01
    np.testing.assert_allclose(rep["disk_positions"][1, 1], [0, 0, 0.02], atol=1e-15)
    assert rep["feasible"].tolist() == [True, True]
    one = _solve(model, phi[1]).outputs
    np.testing.assert_allclose(MINIR2.tip_position(one), rep["tip_position"][1], atol=1e-15)
    # Sampling: reproducible, within 45 deg per segment, feasible.
    s1, s2 = MINIR2.sample(model, 6, 3), MINIR2.sample(model, 6, 3)
    np.testing.assert_array_equal(s1["tendon_displacements"], s2["tendon_displacements"])
    sol = jc.solve_batch(model, MINIR2.actuation(model, s1))
    assert np.all(sol.converged) and np.all(sol.outputs.feasible)
    assert np.all(sol.outputs.bending_angles <= np.pi / 4 + 1e-9)
    assert np.max(s1["tendon_displacements"]) <= max_displacement(model) + 1e-12
    backbone, disks = MINIR2.shape(sol.outputs, 0)
    np.testing.assert_allclose(backbone[-1], disks[-1], atol=1e-15)
    np.testing.assert_allclose(backbone[20], disks[1], atol=1e-15)


def test_preset_rejects_both_tendons_of_a_pair_pulled():
    model = MINIR2.build()
    d = np.zeros((2, 12))
    d[1, 5] = 1e-3  # middle segment, 90 deg
    d[1, 7] = 1e-3  # middle segment, 270 deg
    with pytest.raises(ValueError, match="case 1: segment 1 pulls both"):
        MINIR2.actuation(model, {"tendon_displacements": d})
    d[1, 7] = np.nan
    with pytest.raises(ValueError, match="finite"):
        MINIR2.actuation(model, {"tendon_displacements": d})


def test_radius_and_bending_plane_from_rx_rz():
    # The seed's composition (Fig. 3): R = Rx Rz / sqrt(Rx^2 + Rz^2), delta = atan(Rx / Rz),
    # with Rx set by the pair at 0/180 deg (eq. 1) and Rz by the pair at 90/270 deg (eq. 2).
    dx, dy = 1.5e-3, 0.8e-3
    phi = jnp.zeros(12).at[0].set(dx).at[2].set(-5e-3).at[1].set(dy).at[3].set(-5e-3)
    out = _solve(MODEL, phi).outputs
    # Each radius from its own planar law of cosines (bisection on eq. 1, independent of
    # the model's Newton): l(S / R) = l0 - Delta.
    l0 = float(arc.straight_chord_length(S, R1, R2))

    def radius(delta):
        lo, hi = 1e-9, 3.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if float(arc.chord_length(mid, S, R1, R2)) > l0 - delta:
                lo = mid
            else:
                hi = mid
        return S / (0.5 * (lo + hi))

    Rx, Rz = radius(dx), radius(dy)
    R = Rx * Rz / np.hypot(Rx, Rz)
    np.testing.assert_allclose(float(out.bending_angles[0]), S / (2 * R), rtol=1e-10)
    np.testing.assert_allclose(float(out.bending_planes[0]), np.arctan(Rx / Rz), rtol=1e-10)
    np.testing.assert_allclose(out.arc_angles[1:], 0.0, atol=1e-15)


def test_preset_actuation_is_traceable_for_the_cli_jacobian():
    # The command line differentiates through `actuation` (--jacobian): traced input
    # passes through unchanged.
    J = jax.jacfwd(lambda x: MINIR2.actuation(MODEL, {"tendon_displacements": x[None]})[0])(jnp.zeros(12))
    np.testing.assert_array_equal(J, np.eye(12))


def test_one_trace_across_parameter_values():
    # Geometry and stiffness are traced arrays: new values reuse the compiled function.
    @eqx.debug.assert_max_traces(max_traces=1)
    def f(model, phi, v):
        return model.residual(v, phi), model.outputs(v, phi).tip_position

    f = eqx.filter_jit(f)
    v = jnp.full(6, 0.3)
    phi = jnp.zeros(12).at[0].set(1e-3)
    a = f(minir2(r1=1.0e-3, r2=2.0e-3), phi, v)
    b = f(minir2(r1=1.5e-3, r2=3.0e-3, flexural_rigidity=2e-5), phi, v)
    assert not np.allclose(a[0], b[0])


def test_jacobian_at_the_straight_robot_is_that_of_pulling():
    # d alpha_x / d Delta_0 at 0 = -1 / (dl/dalpha) = 2 l0 / (S (r1 + r2)) (see
    # test_straight_chord_and_small_bend_slope). Disk 3 (end of segment 2) then moves by
    # (S/2 + S) d alpha in x (the chord of segment 1 at alpha/2, segment 2 tilted by
    # alpha), so d x_3 / d Delta_0 = 3 l0 / (r1 + r2); released tendons do nothing.
    l0 = float(arc.straight_chord_length(S, R1, R2))
    J = np.asarray(_jac_tip_and_disk2(jnp.zeros(12)))  # rows: tip (0-2), disk 3 (3-5)
    np.testing.assert_allclose(J[3, 0], 3 * l0 / (R1 + R2), rtol=1e-10)
    np.testing.assert_allclose(J[:, 2], 0.0, atol=1e-15)  # the antagonist at 180 deg
    phi = -1e-3 * jnp.ones(12)
    Jr = np.asarray(jc.actuation_jacobian(MODEL, _solve(MODEL, phi), phi, lambda o: o.tip_position))
    np.testing.assert_array_equal(Jr, 0.0)
