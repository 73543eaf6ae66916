"""The shared rotation helpers (`jaxcontinuum._lie`): the SO(3) coefficients against their
power series on both sides of each Taylor switch, hat/vee, the elementary rotations, and
the one constant-curvature arc against what its two former callers expect."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from jaxcontinuum import _lie
from jaxcontinuum.arc import arc_transform
from jaxcontinuum.arc._cc import arc_components
from jaxcontinuum.vertebra import arc_transform as vertebra_arc_transform


def _power_series(t, first, derivative=False):
    """`sum_k (-t)^k / (2k + first)!` (or its t-derivative), summed far enough that it is
    exact to rounding for t <= 4 (no term exceeds the sum by much there)."""
    total = np.zeros_like(t)
    for k in range(30):
        c = (-1.0) ** k / math.factorial(2 * k + first)
        if derivative:
            if k:
                total = total + k * c * t ** (k - 1)
        else:
            total = total + c * t**k
    return total


# Points on both sides of the switches at 1e-4 and 1e-2, and far from them.
T = np.array([0.0, 1e-9, 0.9e-6, 1.1e-6, 0.9e-4, 1.1e-4, 0.9e-2, 1.1e-2, 0.3, 2.0, 4.0])


@pytest.mark.parametrize(
    # sinc3's closed form cancels (relative error ~6 eps / t just above its switch).
    "fn, first, rtol",
    [(_lie.sinc_sq, 1, 2e-15), (_lie.cosc_sq, 2, 2e-15), (_lie.sinc3_sq, 3, 2e-13)],
)
def test_coefficients_match_series(fn, first, rtol):
    np.testing.assert_allclose(np.asarray(fn(jnp.asarray(T))), _power_series(T, first), rtol=rtol, atol=0)


@pytest.mark.parametrize("fn, first", [(_lie.sinc_sq_derivative, 1), (_lie.cosc_sq_derivative, 2)])
def test_derivatives_match_series(fn, first):
    got = np.asarray(fn(jnp.asarray(T)))
    want = _power_series(T, first, derivative=True)
    # The closed forms cancel like 12 eps / t just above their switch at t = 1e-2.
    np.testing.assert_allclose(got, want, rtol=5e-13, atol=0)


@pytest.mark.parametrize(
    "fn, derivative",
    [(_lie.sinc_sq, _lie.sinc_sq_derivative), (_lie.cosc_sq, _lie.cosc_sq_derivative)],
)
def test_autodiff_matches_derivatives(fn, derivative):
    """Autodiff through the double `where` is finite at 0 and equals the closed forms."""
    t = jnp.asarray(T)
    np.testing.assert_allclose(jax.vmap(jax.grad(fn))(t), derivative(t), rtol=1e-8, atol=0)
    assert np.isfinite(jax.grad(jax.grad(fn))(jnp.asarray(0.0)))


def test_hat_vee_round_trip():
    x = np.random.default_rng(0).normal(size=(5, 3))
    y = np.random.default_rng(1).normal(size=(5, 3))
    H = _lie.hat(jnp.asarray(x))
    np.testing.assert_allclose(np.asarray(H + jnp.swapaxes(H, -1, -2)), 0.0, atol=0)
    np.testing.assert_allclose(np.asarray(_lie.vee(H)), x, rtol=0, atol=0)
    np.testing.assert_allclose(np.einsum("bij,bj->bi", H, y), np.cross(x, y), rtol=1e-14)


@pytest.mark.parametrize("axis, fn", [(0, _lie.rot_x), (1, _lie.rot_y), (2, _lie.rot_z)])
def test_elementary_rotations_are_exponentials(axis, fn):
    t = np.array([-2.0, 0.0, 0.3, 1.7])
    e = np.eye(3)[axis]
    want = np.stack([scipy.linalg.expm(np.asarray(_lie.hat(jnp.asarray(e * ti)))) for ti in t])
    np.testing.assert_allclose(np.asarray(fn(jnp.asarray(t))), want, rtol=0, atol=1e-15)


W = np.array([[0.0, 0.0], [1e-9, -2e-9], [3e-3, 1e-3], [0.4, -0.7], [-1.9, 2.3]])


@pytest.mark.parametrize("w", W)
def test_arc_frame_is_the_se3_exponential(w):
    length = 0.07
    R, p = _lie.arc_frame(jnp.asarray(w), length)
    xi = np.zeros((4, 4))
    xi[:3, :3] = np.asarray(_lie.hat(jnp.asarray([w[0], w[1], 0.0])))
    xi[2, 3] = length
    want = scipy.linalg.expm(xi)
    np.testing.assert_allclose(np.asarray(R), want[:3, :3], rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.asarray(p), want[:3, 3], rtol=0, atol=1e-15)
    comps = _lie.arc_frame_components(jnp.asarray(w[0]), jnp.asarray(w[1]), length)
    np.testing.assert_array_equal(np.asarray(jnp.stack([jnp.stack(r) for r in comps[0]])), R)
    np.testing.assert_array_equal(np.asarray(jnp.stack(comps[1])), p)


def test_arc_family_expectation():
    """The arc family's `arc_transform`: `p = ((1 - cos kL) cos phi, (1 - cos kL) sin phi,
    sin kL) / kappa` for the curvature vector `u = kappa (-sin phi, cos phi)` [1/m]."""
    kappa, phi, length = 12.0, 0.8, 0.05
    u = jnp.asarray([-kappa * np.sin(phi), kappa * np.cos(phi)])
    T4 = np.asarray(arc_transform(u, length))
    c = 1 - np.cos(kappa * length)
    np.testing.assert_allclose(
        T4[:3, 3],
        np.array([c * np.cos(phi), c * np.sin(phi), np.sin(kappa * length)]) / kappa,
        rtol=1e-14,
    )
    np.testing.assert_array_equal(T4[3], [0.0, 0.0, 0.0, 1.0])
    R, p = arc_components(u[0], u[1], length)
    np.testing.assert_allclose(np.asarray(jnp.stack(p)), T4[:3, 3], rtol=1e-15)


def test_vertebra_expectation():
    """The vertebra's transform (seed 003, eqs. 1 and 4): `R = Rz(phi) Ry(theta) Rz(-phi)
    Rz(eps)`, `d = l ((1 - cos t)/t^2 (uy, -ux), sin t / t)`, `(cos phi, sin phi) =
    (uy, -ux) / theta`."""
    ux, uy, eps, length = 0.3, -0.2, 0.1, 0.02
    theta = np.hypot(ux, uy)
    phi = np.arctan2(-ux, uy)
    Rz, Ry = (lambda a: np.asarray(_lie.rot_z(jnp.asarray(a)))), (lambda a: np.asarray(_lie.rot_y(jnp.asarray(a))))
    R, d = vertebra_arc_transform(jnp.asarray([ux, uy, eps]), jnp.asarray(length))
    np.testing.assert_allclose(np.asarray(R), Rz(phi) @ Ry(theta) @ Rz(-phi) @ Rz(eps), atol=1e-15)
    b = (1 - np.cos(theta)) / theta**2
    np.testing.assert_allclose(np.asarray(d), length * np.array([b * uy, -b * ux, np.sin(theta) / theta]), rtol=1e-14)
