"""TakoBot physics: energy gradient vs force/moment balance, closed forms, symmetry, the
envelope theorem for motor torques, stability, and every bad input of issue 3."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _takobot import BOUNDARY, FIXED, REV, SLIDING, solve, TWIST

import jaxcontinuum as jc
from jaxcontinuum.lumped import (
    stability,
    STATUS_DISC_PAST_ROD_END,
    status_message,
    STATUS_SPRING_SOLID,
    STATUS_WIRE_SLACK,
)
from jaxcontinuum.presets import takobot

MODELS = {"sliding": SLIDING, "fixed": FIXED, "twist": TWIST, "boundary": BOUNDARY}


@eqx.filter_jit
def _balance_and_gradient(model, v, phi):
    return model.residual(v, phi), jax.grad(model.energy)(v, phi)


@eqx.filter_jit
def _hessian_and_jacobian(model, v, phi):
    return model.hessian(v, phi), jax.jacfwd(model.residual)(v, phi)


def _scale(model):
    return float(model.spring_stiffness * model.segment_length**2)


@pytest.mark.parametrize("name", list(MODELS))
def test_unknown_counts(name):
    n = 4
    expected = {"sliding": 3 * n - 1, "fixed": 2 * n, "twist": 4 * n - 2, "boundary": 3 * n - 2}
    assert MODELS[name].num_unknowns == expected[name]
    seed = dataclasses.replace(takobot(units=(2, 2), twisting=True), tip_twists=True)
    assert seed.num_unknowns == 4 * n - 1  # the seed's count, sec. 3.3


@pytest.mark.parametrize("name", list(MODELS))
def test_energy_gradient_equals_force_balance(name):
    """Two formulations: the hand-written moment/force balance (eqs. 8-11) and `jax.grad`
    of the potential energy. They share only the kinematics, so agreement to rounding
    (1e-15 relative, allowing 1e-11) tests every load, arm and sign of the balance."""
    model = MODELS[name]
    rng = np.random.default_rng(3)
    for _ in range(3):
        v = jnp.asarray(rng.normal(size=model.num_unknowns) * 0.15)
        phi = jnp.asarray(rng.uniform(-2 * REV, 2 * REV, 4))
        w, g = _balance_and_gradient(model, v, phi)
        g = g / _scale(model)
        np.testing.assert_allclose(w, -g, rtol=0, atol=1e-11 * (1 + np.max(np.abs(w))))
        # The balance is not trivially zero here (far from equilibrium).
        assert np.max(np.abs(w)) > 1e-2


def test_hessian_is_minus_residual_jacobian():
    model = SLIDING
    v = jnp.asarray(np.random.default_rng(0).normal(size=model.num_unknowns) * 0.1)
    phi = jnp.array([1.0, -2.0, 0.5, 3.0])
    H, dw = _hessian_and_jacobian(model, v, phi)
    np.testing.assert_allclose(H, H.T, atol=1e-12)
    np.testing.assert_allclose(dw, -H, atol=1e-10)


def test_straight_closed_form():
    """Motors at 0, no gravity: the robot stays straight; every sliding disc balances
    the springs of its two gaps, and the boundary disc also the 4 proximal wires ending
    on it, so with equal gaps in each section `4 k (L_s - g_2) = 4 k (L_s - g_1) + 4 f_b`,
    and the gaps fill the fixed span `T = l_0 + (n - 1) L + l_n`. The proximal wires'
    tension follows from their shortened path (eqs. 13-14):
    f_b = k_p (u_p0 + (m g_2 - P_b0) / 2) / 2."""
    model = eqx.tree_at(lambda m: m.gravity, SLIDING, jnp.zeros(3))
    sol = solve(model, jnp.zeros(4))
    assert sol.converged
    o = sol.outputs
    n, m = model.num_units, model.num_proximal
    L, k, kp, u0 = 0.035, 800.0, 1600.0, 0.015
    T = 0.010 + (n - 1) * L + 0.025
    Pb0 = 0.010 + (m - 1) * L + 0.025
    # Unknown g_2 (proximal gap): f_b(g_2) = k (g_1 - g_2), g_1 = (T - m g_2) / (n - m).
    a = np.array([[kp / 4 * m + k * (1 + m / (n - m))]])
    rhs = k * T / (n - m) - kp / 2 * (u0 - Pb0 / 2)
    g2 = float(np.linalg.solve(a, [rhs])[0])
    g1 = (T - m * g2) / (n - m)
    gaps = np.array([g2] * m + [g1] * (n - m))
    z = np.cumsum(gaps)
    joints_z = 0.010 + L * np.arange(n)
    np.testing.assert_allclose(o.slides, z - joints_z, atol=1e-12)
    np.testing.assert_allclose(o.tip_position, [0, 0, T], atol=1e-12)
    fb = kp / 2 * (u0 + (m * g2 - Pb0) / 2)
    np.testing.assert_allclose(o.wire_tensions, [kp / 2 * u0] * 4 + [fb] * 4, atol=1e-9)
    np.testing.assert_allclose(o.spring_forces[:, 0], k * (0.060 - gaps), atol=1e-9)
    # The boundary disc slides towards the base (seed Fig. 21b: "at the first, all of
    # them slide largely"), by millimetres.
    assert o.slides[m - 1] < 0.025 - 2e-3


def test_symmetry_of_motor_pairs():
    """Gravity along the backbone keeps the robot symmetric. Mirroring x maps the
    universal joint R_y(ty) R_x(tx) to R_y(-ty) R_x(tx) and the eyelets of b (45 deg) to
    those of d (135 deg): motor d is motor b mirrored, exactly. Reversing motor a mirrors
    y. Motor c is motor a turned by -90 degrees (planar bending about one joint axis);
    a 90-degree turn is *not* an exact symmetry for bends off the joint axes (it swaps
    the order of the joint's two rotations): b and d differ from it by ~1e-4 m."""
    phi = 2.5 * REV

    def tip(p):
        s = solve(SLIDING, jnp.asarray(p))
        assert s.converged
        return np.asarray(s.outputs.tip_position)

    ta, tc = tip([phi, 0, 0, 0]), tip([0, 0, phi, 0])
    tb, td = tip([0, phi, 0, 0]), tip([0, 0, 0, phi])
    tm = tip([-phi, 0, 0, 0])
    rz = lambda deg: np.array(
        [
            [np.cos(np.deg2rad(deg)), -np.sin(np.deg2rad(deg)), 0],
            [np.sin(np.deg2rad(deg)), np.cos(np.deg2rad(deg)), 0],
            [0, 0, 1],
        ]
    )
    np.testing.assert_allclose(tc, rz(-90) @ ta, atol=1e-10)
    np.testing.assert_allclose(td, tb * [-1, 1, 1], atol=1e-10)
    assert 1e-5 < np.max(np.abs(td - rz(90) @ tb)) < 1e-3
    np.testing.assert_allclose(tm, ta * [1, -1, 1], atol=1e-10)
    assert ta[1] > 0.02  # pulling wire a (at +y) bends towards +y, by centimetres


def test_motor_torque_is_energy_derivative():
    """Envelope theorem: at equilibrium dV*/dphi = dV/dphi|_v = (f_s - f_s^) lambda/2pi,
    the lead-screw torque. Central differences of the *solved* energy (h = 0.05 rad,
    error O(h^2 V''') ~ 1e-8 N m) check the torques and the pretension law together."""
    phi0 = jnp.array([2.0 * REV, -1.0 * REV, 0.5 * REV, 1.5 * REV])
    sol = solve(SLIDING, phi0)
    tau = np.asarray(sol.outputs.motor_torques)
    h = 0.05
    fd = []
    for i in range(4):
        e = jnp.zeros(4).at[i].set(h)
        vp = solve(SLIDING, phi0 + e, guess=sol.value)
        vm = solve(SLIDING, phi0 - e, guess=sol.value)
        fd.append((SLIDING.energy(vp.value, phi0 + e) - SLIDING.energy(vm.value, phi0 - e)) / (2 * h))
    np.testing.assert_allclose(tau, fd, rtol=1e-5, atol=1e-8)
    assert np.max(np.abs(tau)) > 1e-3  # N m: the test is not about zeros


def test_stability():
    """The smallest Hessian eigenvalue: the pretensioned straight robot is stable; with
    the pretension doubled (l_p read as the spring's compression, 24 N per wire) the wires
    load the jointed backbone beyond the springs' bending stiffness and it buckles."""
    zero = jnp.zeros(4)
    for model in (SLIDING, FIXED):
        s = solve(model, zero)
        assert s.converged and stability(model, s.value, zero) > 0.1
    strong = eqx.tree_at(lambda m: m.pretension_compression, FIXED, 0.030)
    s = solve(strong, zero)
    assert s.converged and stability(strong, s.value, zero) < -0.05


@pytest.mark.slow
def test_twist_stability():
    """Disc turns without a twist spring are unstable (the seed's springs push along
    their chord only, and a compressed chord pushes a turned disc further round); a twist
    spring of 0.5 N m/rad restores stability."""
    zero = jnp.zeros(4)
    loose = eqx.tree_at(lambda m: m.twist_stiffness, TWIST, jnp.asarray(0.0))
    s = solve(loose, zero)
    assert s.converged and stability(loose, s.value, zero) < -0.1
    s = solve(TWIST, zero)
    assert s.converged and stability(TWIST, s.value, zero) > 0.0


def test_fixed_discs_do_not_move():
    s = solve(FIXED, jnp.array([3 * REV, 0, 0, 0]))
    assert s.converged
    np.testing.assert_array_equal(s.outputs.slides[:-1], 0.025)


@pytest.mark.slow
def test_fixed_boundary_disc():
    s = solve(BOUNDARY, jnp.array([3 * REV, 0, 0, 0]))
    assert s.converged and s.outputs.slides[BOUNDARY.num_proximal - 1] == 0.025


# ---- bad input ----------------------------------------------------------------------


def test_too_few_units():
    with pytest.raises(ValueError, match="num_units >= 2"):
        takobot(units=(1, 0))
    with pytest.raises(ValueError, match="num_proximal"):
        takobot(units=(2, 0))


def test_wrong_actuation_shape():
    with pytest.raises(ValueError, match=r"\(4,\) array"):
        jc.solve(SLIDING, jnp.zeros(3))


def test_wire_slack_is_reported():
    """10 revolutions pay out 60 mm of wire a^, more than the 30 mm the pretension
    took up plus what bending adds to its path: its tension would be negative."""
    s = solve(SLIDING, jnp.array([10 * REV, 0, 0, 0]))
    assert s.outputs.status & STATUS_WIRE_SLACK
    assert np.min(s.outputs.wire_tensions) < 0
    assert "slack" in status_message(s.outputs.status)
    ok = solve(SLIDING, jnp.array([3 * REV, 0, 0, 0]))
    assert ok.outputs.status == 0 and status_message(ok.outputs.status) == "ok"


def test_solid_spring_is_reported():
    """A spring shorter than its solid length (here a solid length just above the
    30 mm gaps of the straight proximal section) is flagged."""
    model = eqx.tree_at(lambda m: m.spring_solid_length, SLIDING, jnp.asarray(0.0305))
    s = solve(model, jnp.zeros(4))
    assert s.outputs.status == STATUS_SPRING_SOLID
    assert "solid" in status_message(s.outputs.status)


def test_disc_past_rod_end_is_reported():
    """With 32 N per wire the proximal wires drag the boundary disc below its slide
    range (5 mm from its joint; 24 N brings it to 5.0 mm)."""
    model = eqx.tree_at(lambda m: m.pretension_compression, SLIDING, jnp.asarray(0.040))
    s = solve(model, jnp.zeros(4))
    assert s.converged
    assert s.outputs.status & STATUS_DISC_PAST_ROD_END
    assert s.outputs.slides[model.num_proximal - 1] < model.slide_min


@pytest.mark.slow
def test_status_under_vmap():
    phis = jnp.array([[0.0, 0, 0, 0], [10 * REV, 0, 0, 0]])
    sols = jax.vmap(lambda p: jc.solve(SLIDING, p))(phis)
    np.testing.assert_array_equal(sols.outputs.status, [0, STATUS_WIRE_SLACK])
