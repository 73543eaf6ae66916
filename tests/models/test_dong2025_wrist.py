"""The rigid wrist of seed 001: modified DH chain (Table 1, eq. 5), gear trains and lead
screw (eqs. 6-8), gripper linkage closure (eqs. 9-11). No rod solves: fast."""

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
from helpers import central_difference

from jaxcontinuum.presets._dong2025 import dong2025_wrist

W = dong2025_wrist()
A0, A1, A2 = 13.63e-3, 14.7e-3, 7.36e-3


def _eq5(t1, t2):
    """Eq. 5 with the signs restored (see `jaxcontinuum.rod._wrist`), written out by hand."""
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    return np.array(
        [
            [-s2, -c2, 0.0, 0.0],
            [c1 * c2, -c1 * s2, -s1, -s1 * (A0 + A1)],
            [s1 * c2, -s1 * s2, c1, A2 + (A0 + A1) * c1],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


@pytest.mark.parametrize("t1,t2", [(0.0, 0.0), (0.3, 0.7), (-0.6, 2.5), (0.78, -3.0)])
def test_dh_chain_matches_eq5(t1, t2):
    # The product of the four modified-DH transforms of Table 1 vs the closed form of
    # eq. 5: identical up to rounding.
    T = np.asarray(W.gripper_transform(jnp.asarray(t1), jnp.asarray(t2)))
    np.testing.assert_allclose(T, _eq5(t1, t2), atol=1e-15)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)


def test_dh_geometry():
    # Straight wrist: the gripper frame sits a2 + a1 + a0 = 35.69 mm along the backbone.
    T = np.asarray(W.gripper_transform(jnp.asarray(0.0), jnp.asarray(0.0)))
    np.testing.assert_allclose(T[:3, 3], [0, 0, A0 + A1 + A2], atol=1e-15)
    # Pitch is a rotation about an axis through (0, 0, a2): the gripper keeps its
    # distance a0 + a1 from it; roll does not move the gripper origin.
    for t1 in np.linspace(-0.7, 0.78, 5):
        p = np.asarray(W.gripper_transform(jnp.asarray(t1), jnp.asarray(1.1)))[:3, 3]
        assert np.linalg.norm(p - [0, 0, A2]) == pytest.approx(A0 + A1, rel=1e-14)
        q = np.asarray(W.gripper_transform(jnp.asarray(t1), jnp.asarray(-2.0)))[:3, 3]
        np.testing.assert_allclose(p, q, atol=1e-16)


def test_gear_trains_and_lead_screw():
    # Eq. 8: one turn of the gripper shaft (ratio 1, rigid spring) moves the nut by the
    # lead, 0.25 mm; eqs. 6-7 with ratio 1 pass the twist through.
    pitch, roll, travel = W.joints(jnp.asarray([0.4, 2 * np.pi, -0.3]))
    assert float(travel) == pytest.approx(0.25e-3, rel=1e-14)
    assert float(pitch) == pytest.approx(-0.3, rel=1e-14)
    assert float(roll) == pytest.approx(0.4, rel=1e-14)
    # Spring twist subtracts before the roll gear and after the gripper gear.
    _, roll, travel = W.joints(jnp.asarray([0.4, 2 * np.pi, 0.0]), jnp.asarray([0.1, np.pi]))
    assert float(roll) == pytest.approx(0.3, rel=1e-14)
    assert float(travel) == pytest.approx(0.125e-3, rel=1e-14)
    # With gear ratios, joints o shaft_angles is the identity.
    w2 = dong2025_wrist()
    import equinox as eqx

    w2 = eqx.tree_at(
        lambda w: (w.pitch_ratio, w.roll_ratio, w.grip_ratio),
        w2,
        (jnp.asarray(3.5), jnp.asarray(2.0), jnp.asarray(0.8)),
    )
    back = w2.joints(w2.shaft_angles(jnp.asarray(0.2), jnp.asarray(-1.0), jnp.asarray(0.7e-3)))
    np.testing.assert_allclose(np.asarray(back), [0.2, -1.0, 0.7e-3], rtol=1e-14)


def _closed_form_linkage(d):
    """J2 as the intersection of two circles (centre J1 radius a4, centre J3 radius a5):
    both candidate angles theta_3."""
    j1 = np.array([0.5e-3, 0.0])
    j3 = np.array([0.0, -(3.3e-3 - d)])
    a4, a5 = 5.1e-3, 3.0e-3
    dvec = j3 - j1
    dist = np.linalg.norm(dvec)
    along = (a4**2 - a5**2 + dist**2) / (2 * dist)
    h = np.sqrt(a4**2 - along**2)
    base = j1 + along * dvec / dist
    perp = np.array([-dvec[1], dvec[0]]) / dist
    cands = [base + h * perp, base - h * perp]
    return [np.arctan2(c[0] - j1[0], c[1] - j1[1]) % (2 * np.pi) for c in cands]


def test_seed_linkage_closes():
    # The seed's numbers are consistent: with theta_3 = 154.4 deg closed, |J2 - J3| = a5
    # to 5 um (154.4 is rounded to 0.1 deg, which moves J2 by ~9 um).
    t3 = np.deg2rad(154.4)
    j2 = np.array([0.5e-3 + 5.1e-3 * np.sin(t3), 5.1e-3 * np.cos(t3)])
    assert np.linalg.norm(j2 - [0.0, -3.3e-3]) == pytest.approx(3.0e-3, abs=5e-6)


@pytest.mark.parametrize("d", [0.0, 0.3e-3, 0.8e-3, 1.2e-3])
def test_linkage_root_find_vs_circle_intersection(d):
    t3, t4, result = W.linkage(jnp.asarray(d))
    assert result == optx.RESULTS.successful
    # Newton lands on one of the two exact intersections, on the branch of the closed
    # state (within the ~29 deg the jaw turns over the stroke, not the mirror branch).
    cands = _closed_form_linkage(d)
    assert min(abs(float(t3) - c) for c in cands) < 1e-10
    assert abs(float(t3) - np.deg2rad(154.4)) < np.deg2rad(30.0)
    # Both loop equations (9) and (10) hold.
    np.testing.assert_allclose(5.1e-3 * np.sin(float(t3)), 3e-3 * np.sin(float(t4)) - 0.5e-3, atol=1e-15)
    np.testing.assert_allclose(5.1e-3 * np.cos(float(t3)), 3e-3 * np.cos(float(t4)) - (3.3e-3 - d), atol=1e-15)


def test_gripper_opening_range():
    # Closed at d = 0; opens monotonically over the nut range; 57.6 deg at the end of the
    # stated range (z_max - d = 2.1 mm, hand-checked with the circle intersection). The seed measured a 53 deg maximum: within 10 %.
    ds = jnp.linspace(0.0, 1.2e-3, 13)
    alpha = np.rad2deg(np.asarray(jax.vmap(W.opening_angle)(ds)))
    assert alpha[0] == pytest.approx(0.0, abs=1e-9)
    assert np.all(np.diff(alpha) > 0)
    assert alpha[-1] == pytest.approx(57.57, abs=0.01)
    assert abs(alpha[-1] - 53.0) / 53.0 < 0.1


def test_opening_gradient_implicit_vs_fd():
    # d alpha / d d through the Newton root find (implicit function theorem) vs central
    # differences (h = 1e-9 m; alpha is smooth, error ~1e-7 relative).
    d0 = 0.9e-3
    g = float(jax.grad(W.opening_angle)(jnp.asarray(d0)))
    fd = central_difference(lambda x: np.asarray(W.opening_angle(jnp.asarray(x[0]))), [d0], 1e-9)
    np.testing.assert_allclose(g, fd[0], rtol=1e-6)


def test_limits():
    W.check(np.deg2rad(-40.0), 0.0)
    W.check(np.deg2rad(45.0), 1.2e-3)
    with pytest.raises(ValueError, match="outside the wrist's range"):
        W.check(np.deg2rad(-41.0), 0.0)
    with pytest.raises(ValueError, match="outside the wrist's range"):
        W.check(np.deg2rad(46.0), 0.0)
    with pytest.raises(ValueError, match="past closure"):
        W.check(0.0, -0.01e-3)
    with pytest.raises(ValueError, match="past full opening"):
        W.check(0.0, 1.3e-3)


def test_bad_parameters():
    with pytest.raises(ValueError, match="RigidWrist.mass"):
        dong2025_wrist(mass=-1e-3)


def test_dh_twist_signs_are_not_unique():
    # The OCR lost every minus sign of Table 1 and eq. 5. Flipping both twists gives
    # the same entries up to sign: the flipped chain at pitch theta is ours at -theta.
    flipped = dong2025_wrist(twist_sign=-1)
    for t1, t2 in [(0.3, 0.7), (-0.6, 2.5), (0.78, -3.0)]:
        a = np.asarray(W.gripper_transform(jnp.asarray(t1), jnp.asarray(t2)))
        b = np.asarray(flipped.gripper_transform(jnp.asarray(t1), jnp.asarray(t2)))
        np.testing.assert_allclose(np.abs(b), np.abs(a), atol=1e-15)
        mirrored = np.asarray(W.gripper_transform(jnp.asarray(-t1), jnp.asarray(t2)))
        np.testing.assert_allclose(b, mirrored, atol=1e-15)
        assert np.abs(b - a).max() > 1e-3  # they are different chains
    # The seed's pitch range, -40 to +45 deg (4.5), as it measured it: the angle between
    # the gripper's axis before and after, signed positive for the larger excursion
    # "forward". Both chains sweep exactly 85 deg over the range, 45 one way and 40 the
    # other, in the same plane (x_11 = 0); only the side of the 45 differs.
    pitch = np.deg2rad(np.linspace(-40.0, 45.0, 18))
    swings = []
    for wrist in (W, flipped):
        z = np.array([np.asarray(wrist.gripper_transform(jnp.asarray(p), jnp.asarray(0.4)))[:3, 2] for p in pitch])
        assert np.abs(z[:, 0]).max() < 1e-15
        angle = np.rad2deg(np.arctan2(-z[:, 1], z[:, 2]))  # towards -y_11 positive
        np.testing.assert_allclose(np.abs(angle), np.abs(np.rad2deg(pitch)), atol=1e-12)
        swings.append(angle[-1])
    assert swings[0] == pytest.approx(45.0, abs=1e-12) and swings[1] == pytest.approx(-45.0, abs=1e-12)
    with pytest.raises(ValueError, match="twist_sign"):
        dong2025_wrist(twist_sign=0)
