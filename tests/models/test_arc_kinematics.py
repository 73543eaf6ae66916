"""Constant-curvature kinematics: closed forms, kappa = 0, derivatives, tendon lengths."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference

from jaxcontinuum import arc
from jaxcontinuum._lie import cosc_sq, sinc3_sq, sinc_sq
from jaxcontinuum.arc._cc import arc_components, tip_position_components

L = 0.05


def closed_form_position(kappa, phi, length):
    """Webster & Jones (2010) eq. for the tip of one arc, kappa > 0."""
    c = (1 - np.cos(kappa * length)) / kappa
    return np.array([c * np.cos(phi), c * np.sin(phi), np.sin(kappa * length) / kappa])


def closed_form_rotation(kappa, phi, length):
    """R_z(phi) R_y(kappa L) R_z(-phi)."""

    def rz(a):
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    t = kappa * length
    ry = np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])
    return rz(phi) @ ry @ rz(-phi)


_transform = jax.jit(arc.arc_transform_kappa_phi)


@pytest.mark.parametrize("kappa, phi", [(2.0, 0.3), (20.0, -2.0), (60.0, 3.0), (0.5, 1.5)])
def test_arc_closed_form(kappa, phi):
    T = np.asarray(_transform(kappa, phi, L))
    # Both evaluate the same trigonometric functions: agreement to rounding.
    np.testing.assert_allclose(T[:3, 3], closed_form_position(kappa, phi, L), atol=1e-15)
    np.testing.assert_allclose(T[:3, :3], closed_form_rotation(kappa, phi, L), atol=1e-14)
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])


def test_series_match_exact_functions_across_the_switch():
    # Just above and below the switch to the Taylor series (x^2 = 1e-4) the two branches
    # must agree to rounding; the first neglected term is ~x^8/9! ~ 3e-22.
    for t in (0.99e-4, 1.01e-4, 1e-3, 0.5, 4.0):
        x = np.sqrt(t)
        np.testing.assert_allclose(sinc_sq(jnp.asarray(t)), np.sin(x) / x, rtol=1e-13)
        np.testing.assert_allclose(cosc_sq(jnp.asarray(t)), 2 * np.sin(x / 2) ** 2 / t, rtol=1e-13)
    # (x - sin x) / x^3: the library switches at x^2 = 1e-2; the reference loses
    # ~6 eps / x^2 to cancellation, so compare where that is below 1e-13.
    for t in (0.99e-2, 1.01e-2, 0.5, 4.0):
        x = np.sqrt(t)
        np.testing.assert_allclose(sinc3_sq(jnp.asarray(t)), (x - np.sin(x)) / x**3, rtol=2e-15 / t + 1e-14)
    # Below, against the series evaluated in exact rational arithmetic's float image.
    t = 1e-5
    np.testing.assert_allclose(sinc3_sq(jnp.asarray(t)), 1 / 6 - t / 120 + t**2 / 5040, rtol=1e-15)


def test_straight_arc_and_its_exact_derivative():
    T0 = np.asarray(arc.arc_transform(jnp.zeros(2), L))
    np.testing.assert_array_equal(T0, np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, L], [0, 0, 0, 1]]))
    # d p / d u at u = 0: first order, p = (u_y, -u_x, 0) L^2 / 2 (from p = V L e3 with
    # V = I + W/2 + ...), d R / d u = L hat(u). Finite and exact, no NaN.
    J = np.asarray(jax.jit(jax.jacfwd(lambda u: arc.arc_transform(u, L)))(jnp.zeros(2)))
    assert np.all(np.isfinite(J))
    np.testing.assert_allclose(J[:3, 3], [[0, L**2 / 2], [-(L**2) / 2, 0], [0, 0]], atol=1e-18)
    np.testing.assert_allclose(J[0, 2], [0, L], atol=1e-18)
    np.testing.assert_allclose(J[1, 2], [-L, 0], atol=1e-18)
    # Second derivatives too (the Hessian of the tip z: -L^3/3 per unit curvature^2,
    # from z = sin(kL)/k = L - k^2 L^3 / 6).
    H = np.asarray(jax.jit(jax.hessian(lambda u: arc.arc_transform(u, L)[2, 3]))(jnp.zeros(2)))
    np.testing.assert_allclose(H, -np.eye(2) * L**3 / 3, rtol=1e-12)
    # (kappa, phi) form: exact at kappa = 0 for every phi.
    for phi in (0.0, 1.0, -2.5):
        np.testing.assert_array_equal(np.asarray(_transform(0.0, phi, L)), T0)


@pytest.mark.parametrize("u", [(1e-9, 0.0), (3.0, -4.0), (0.0, 25.0), (1e-3, 2e-3)])
def test_arc_jacobian_against_central_differences(u):
    u = np.array(u)
    f = jax.jit(lambda u: arc.arc_transform(u, L).reshape(-1))
    J = np.asarray(jax.jacfwd(f)(jnp.asarray(u)))
    # h = 1e-4 1/m: truncation ~ h^2 L^3 ~ 1e-12, rounding ~ 1e-16 / 1e-4.
    Jfd = central_difference(lambda x: f(jnp.asarray(x)), u, 1e-4)
    np.testing.assert_allclose(J, Jfd, atol=1e-11)


def test_tiny_curvature_is_continuous():
    # Across kappa = 1e-8 .. 1e-2 the transform is smooth: compare against the
    # (accurate for kL >= 1e-3) closed form where it is accurate, and check monotone
    # convergence to the straight arc below.
    for kappa in (1e-1, 1.0):
        np.testing.assert_allclose(
            np.asarray(_transform(kappa, 0.4, L))[:3, 3], closed_form_position(kappa, 0.4, L), atol=1e-16
        )
    p = [np.asarray(_transform(k, 0.4, L))[0, 3] for k in (1e-8, 1e-6, 1e-4)]
    # x = kappa L^2 cos(phi) / 2 to first order.
    np.testing.assert_allclose(p, np.array([1e-8, 1e-6, 1e-4]) * L**2 * np.cos(0.4) / 2, rtol=1e-8)


def test_components_form_equals_matrix_form():
    rng = np.random.default_rng(1)
    for _ in range(5):
        u = rng.normal(size=2) * 20
        R, p = arc_components(u[0], u[1], L)
        T = np.asarray(arc.arc_transform(jnp.asarray(u), L))
        np.testing.assert_allclose(np.array(R, dtype=float), T[:3, :3], atol=1e-15)
        np.testing.assert_allclose(np.array(p, dtype=float), T[:3, 3], atol=1e-17)
    us = rng.normal(size=(3, 2)) * 10
    lengths = jnp.array([0.03, 0.05, 0.02])
    np.testing.assert_allclose(
        tip_position_components(jnp.asarray(us.reshape(-1)), lengths),
        arc.compose(jnp.asarray(us), lengths)[-1, :3, 3],
        atol=1e-16,
    )


def test_compose_planar_equals_single_arc():
    # Two coplanar segments of equal curvature are one arc of the summed length.
    u = jnp.array([[0.0, 7.0], [0.0, 7.0]])
    frames = arc.compose(u, jnp.array([0.02, 0.03]))
    np.testing.assert_allclose(frames[-1], arc.arc_transform(u[0], 0.05), atol=1e-15)
    assert frames.shape == (3, 4, 4)
    # Frames stay rotations.
    R = np.asarray(frames[:, :3, :3])
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-14)


@pytest.mark.parametrize("phi", [0.0, 0.7, -2.5])
def test_chord_angles_planar_closed_form(phi):
    # Planar arcs of signed arc angles alpha_k in the plane phi: chord k lies at
    # alpha_1 + ... + alpha_{k-1} + alpha_k / 2 from the base axis, so the angle between
    # consecutive chords is |alpha_{k-1} + alpha_k| / 2 (|alpha_1| / 2 for the base).
    lengths = jnp.array([0.02, 0.03, 0.025, 0.02])
    alphas = np.array([0.4, -0.9, 1.3, 0.0])
    u = (jnp.asarray(alphas) / lengths)[:, None] * jnp.array([-np.sin(phi), np.cos(phi)])
    got = np.asarray(arc.chord_angles(arc.compose(u, lengths)))
    expected = np.abs(np.concatenate([[0.0], alphas[:-1]]) + alphas) / 2
    np.testing.assert_allclose(got, expected, atol=1e-14)


def test_chord_angles_3d_batched_and_differentiable():
    lengths = jnp.array([0.02, 0.03, 0.025])
    u = jnp.array([[[3.0, -4.0], [10.0, 2.0], [-6.0, 8.0]], [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]])
    frames = jax.vmap(arc.compose, in_axes=(0, None))(u, lengths)
    got = np.asarray(arc.chord_angles(frames))
    assert got.shape == (2, 3)
    # An independent evaluation: arccos of the normalised dot product, in NumPy.
    p = np.asarray(frames[0, :, :3, 3])
    c = np.diff(p, axis=0)
    prev = np.vstack([[0.0, 0.0, 1.0], c[:-1]])
    cos = np.sum(prev * c, 1) / np.linalg.norm(prev, axis=1) / np.linalg.norm(c, axis=1)
    np.testing.assert_allclose(got[0], np.arccos(cos), rtol=1e-10)
    np.testing.assert_array_equal(got[1], 0.0)  # straight robot
    # Gradients: against central differences where the angles are positive; finite (0)
    # at the straight robot.
    f = lambda x: arc.chord_angles(arc.compose(x.reshape(3, 2), lengths))  # noqa: E731
    x0 = u[0].reshape(-1)
    jac = np.asarray(jax.jacfwd(f)(x0))
    np.testing.assert_allclose(jac, central_difference(f, np.asarray(x0), 1e-6), rtol=1e-6, atol=1e-9)
    assert np.all(np.isfinite(np.asarray(jax.jacrev(f)(jnp.zeros(6)))))


def test_arc_parameters_roundtrip_and_straight():
    kappa, phi = arc.arc_parameters(arc.curvature_vector(3.0, -2.0))
    np.testing.assert_allclose([kappa, phi], [3.0, -2.0], atol=1e-15)
    kappa, phi = arc.arc_parameters(jnp.zeros(2))
    assert float(kappa) == 0.0 and float(phi) == 0.0


def _offset_tendon_length(u, length, d, sigma, n=4000):
    """Polyline length of a tendon hole path at (d, sigma) along one arc: an independent
    numerical formulation of the tendon length."""
    s = jnp.linspace(0.0, length, n + 1)
    frames = arc.arc_transform(jnp.broadcast_to(u, (n + 1, 2)), s)
    hole = jnp.array([d * np.cos(sigma), d * np.sin(sigma), 0.0, 1.0])
    pts = (frames @ hole)[:, :3]
    return float(jnp.sum(jnp.linalg.norm(jnp.diff(pts, axis=0), axis=1)))


@pytest.mark.parametrize("u", [(0.0, 12.0), (-5.0, 8.0), (9.0, 0.0)])
def test_webster_jones_tendon_lengths(u):
    u = jnp.asarray(u)
    d = 4e-3
    angles = np.array([0.0, 2 * np.pi / 3, 4 * np.pi / 3])
    short = np.asarray(arc.peripheral_length_change(u[None], jnp.array([L]), d, angles))[0]
    for i, sigma in enumerate(angles):
        # The polyline of 4000 chords under-estimates an arc by ~ (L/n)^2 kappa^2 L / 24.
        np.testing.assert_allclose(L - _offset_tendon_length(u, L, d, sigma), short[i], atol=1e-10)
    # Pulling the tendon at +x by Delta bends towards +x: kappa = Delta / (L d).
    planar = arc.peripheral_curvature(jnp.array([[1e-3, -0.5e-3, -0.5e-3]]), jnp.array([L]), d, angles)
    k, phi = arc.arc_parameters(planar[0])
    np.testing.assert_allclose([k, phi], [1e-3 / (L * d), 0.0], atol=1e-12)


def test_peripheral_inverse_roundtrip_multi_segment():
    rng = np.random.default_rng(2)
    u = jnp.asarray(rng.normal(size=(3, 2)) * 10)
    lengths = jnp.array([0.03, 0.04, 0.05])
    angles = np.arange(4) * np.pi / 2
    short = arc.peripheral_length_change(u, lengths, 5e-3, angles)
    np.testing.assert_allclose(arc.peripheral_curvature(short, lengths, 5e-3, angles), u, atol=1e-12)
