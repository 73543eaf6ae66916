"""Derivatives of a solve that did not converge are NaN, on every route of `_adjoint`,
in forward and reverse mode, and never a lineax error from the backward pass; those of a
converged solve are the implicit function theorem's (closed form of the toy springs).

The failing case is the spring with no linear stiffness, `v^3 = f`, from the guess
`v = 0`, where `dw/dv = 3 v^2 = 0`: Newton's first step is infinite and the solve fails
with a singular Jacobian at the returned point, which made lineax raise an opaque
`INTERNAL: CpuCallback error` in the backward pass before."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import loads, Springs, springs_root

import jaxcontinuum as jc
from jaxcontinuum.rod import FlexibleSegment, straight, TendonRobot


class SuppliedSprings(jc.AbstractEquilibriumModel):
    """`Springs` with its own `residual_jacobian` (`_solve_implicit` with the supplied `dw/dv`)."""

    k: jax.Array

    def residual(self, v, phi):
        return (self.k * v + v**3 - phi) / (1.0 + jnp.abs(phi))

    def residual_jacobian(self, v, phi):
        return jnp.diag((self.k + 3.0 * v**2) / (1.0 + jnp.abs(phi)))

    def initial_guess(self, phi):
        return jnp.zeros_like(phi)

    def outputs(self, v, phi):
        return {"v": v, "energy": jnp.sum(0.5 * self.k * v**2 + 0.25 * v**4)}


class JointSprings(jc.AbstractEquilibriumModel):
    """`Springs` with `residual_and_outputs` (the route `_solve_joint`)."""

    k: jax.Array

    def residual(self, v, phi):
        return (self.k * v + v**3 - phi) / (1.0 + jnp.abs(phi))

    def residual_and_outputs(self, v, phi):
        return self.residual(v, phi), self.outputs(v, phi)

    def initial_guess(self, phi):
        return jnp.zeros_like(phi)

    def outputs(self, v, phi):
        return {"v": v, "energy": jnp.sum(0.5 * self.k * v**2 + 0.25 * v**4)}


ROUTES = {"implicit": Springs, "supplied": SuppliedSprings, "joint": JointSprings}
PHI = jnp.array([1.0, 4.0])


# Reverse mode (where lineax raised) on every route; forward mode on the implicit route
# in the fast stage, on the other two in the slow one (each pair compiles ~2 s).
MODES = [
    ("implicit", "jacfwd"),
    ("implicit", "jacrev"),
    ("supplied", "jacrev"),
    ("joint", "jacrev"),
    pytest.param("supplied", "jacfwd", marks=pytest.mark.slow),
    pytest.param("joint", "jacfwd", marks=pytest.mark.slow),
]


@pytest.mark.parametrize("route, mode", MODES)
def test_failed_solve_has_nan_derivatives(route, mode):
    cls = ROUTES[route]

    def solved(k, phi):
        sol = jc.solve(cls(k), phi)
        return (sol.value, sol.outputs["energy"]), sol.result

    def check(derivatives, k):
        ((dv_dk, dv_dphi), (de_dk, de_dphi)), result = derivatives
        if k == 0.0:
            assert result != jc.RESULTS.successful
            for d in (dv_dk, dv_dphi, de_dk, de_dphi):
                assert np.all(np.isnan(d)), d
            return
        assert result == jc.RESULTS.successful
        # Implicit function theorem on k v + v^3 = f: dv/df = 1 / (k + 3 v^2),
        # dv/dk = -v / (k + 3 v^2); the energy E = k v^2 / 2 + v^4 / 4 has
        # dE/df = (k v + v^3) dv/df = f dv/df and dE/dk = v^2 / 2 + f dv/dk. The root is
        # solved to |w| <= 1e-9, so v and these to about 1e-9 relative: rtol 1e-8.
        v = springs_root(np.asarray(PHI), k)
        slope = 1.0 / (k + 3.0 * v**2)
        rtol = 1e-8
        np.testing.assert_allclose(dv_dphi, np.diag(slope), rtol=rtol, atol=1e-15)
        np.testing.assert_allclose(dv_dk, -v * slope, rtol=rtol)
        np.testing.assert_allclose(de_dphi, PHI * slope, rtol=rtol)
        np.testing.assert_allclose(de_dk, np.sum(0.5 * v**2 - PHI * v * slope), rtol=rtol)

    # One compilation, shared by the converged (k = 2) and the failed (k = 0) case.
    jac = getattr(jax, mode)(solved, argnums=(0, 1), has_aux=True)
    for k in (2.0, 0.0):
        check(jac(jnp.asarray(k), PHI), k)


def test_failed_element_of_a_batch_is_nan_alone():
    # Under `vmap` (a sweep's gradients) only the failed element's derivative in its own
    # actuation is NaN; a parameter shared by the batch gets NaN from it even where the
    # loss masks it out (`0 * NaN` in the backward pass), as the docs say. Element 0 is
    # solved at its guess; element 1 gets 2 Newton steps and no continuation: it fails.
    def loss(k, phis):
        sols = jax.vmap(lambda p: jc.solve(Springs(k), p, max_steps=2, max_continuation_steps=0))(phis)
        return jnp.sum(jnp.where(sols.converged, sols.value[:, 1], 0.0)), sols.converged

    (g_k, g_phi), converged = jax.grad(loss, argnums=(0, 1), has_aux=True)(
        jnp.asarray(2.0), jnp.array([[0.0, 0.0], PHI * 1e3])
    )
    assert list(converged) == [True, False]
    np.testing.assert_array_equal(g_phi[0], [0.0, 0.5])  # dv/df = 1 / k at v = 0
    assert np.all(np.isnan(g_phi[1])) and np.isnan(g_k)


def test_failed_solve_under_throw_raises_its_result():
    # With throw=True the forward pass already raises the solve's own message.
    with pytest.raises(Exception, match="did not converge"):
        jax.grad(lambda phi: jc.solve(Springs(jnp.asarray(0.0)), phi, throw=True).value[0])(PHI)


def _small_rao():
    """One segment of rao2021 (0.2 m NiTi, E = 54 GPa, r = 0.7 mm, tendons at 10 mm),
    with 3 disks and one RK4 step per disk: few steps to compile."""
    angles = np.array([np.pi / 2, -np.pi / 6, 7 * np.pi / 6])
    seg = FlexibleSegment(
        length=0.2,
        youngs_modulus=54e9,
        shear_modulus=54e9 / 2.6,
        outer_radius=0.7e-3,
        routing=straight(10e-3, angles),
        num_disks=3,
        steps_per_disk=1,
    )
    return TendonRobot(segments=(seg,), termination=(0, 0, 0), gravity=jnp.zeros(3), disk_gravity="averaged")


@pytest.mark.slow
def test_rod_gradient_of_failed_solve_is_nan():
    """The issue's two cases on a small rao2021: a 1000 N tip force (a solve that fails
    at a finite point, whose gradient was finite) and a 1e6 N tension (a solve that
    fails at a non-finite point, whose gradient raised from lineax)."""
    robot = _small_rao()

    def tip_x(x):
        sol = jc.solve(robot, loads(x[:3], tip_force=x[3:]))
        return sol.outputs.tip_position[0], sol.result

    grad = jax.grad(tip_x, has_aux=True)
    g, result = grad(jnp.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    assert result == jc.RESULTS.successful and np.all(np.isfinite(g)) and abs(g[0]) > 0
    for x in ([0.0, 0.0, 0.0, 1000.0, 0.0, 0.0], [1e6, 0.0, 0.0, 0.0, 0.0, 0.0]):
        g, result = grad(jnp.array(x))
        assert result != jc.RESULTS.successful
        assert np.all(np.isnan(g)), (x, g)
