"""Displacement-controlled tendons (jaxcontinuum.rod.DisplacementControlledRobot) against
closed forms: a straight tendon on a rod in pure planar bending.

For a tendon at offset r pulled by d through a cable of stiffness k (gain g k with the
friction factor g = exp(-mu s)), the rod bends at constant curvature kappa = tau r / EI and
shortens by tau / EA (Cosserat, no shear: the tendon force is along the backbone), so the
tendon's path shortens by delta = L (tau / EA + kappa r) and

    tau = g k (d + d0 - delta)  =>  tau = g k (d + d0) / (1 + g k L (1/EA + r^2/EI)).

With a second, tension-controlled tendon of tension T at -r (opposite side):
kappa = (tau - T) r / EI, delta = L ((tau + T)/EA + kappa r), so
tau (1 + g k L (1/EA + r^2/EI)) = g k (d + d0 - L T / EA + L r^2 T / EI).
The tip is at v3 (0, (1 - cos kL)/kappa, sin(kL)/kappa) with v3 = 1 - (tau + T)/EA.
Tolerances: tensions to 1e-7 relative (Newton stops at a 1e-9 dimensionless residual);
tips to 5e-8 L: 8 fixed RK4 steps of a circle of angle theta <= 0.35 rad have a global error
of about theta (h kappa)^4 / 120 ~ 7e-9 relative (measured 6.4e-9).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcontinuum as jc
from jaxcontinuum.rod import (
    DisplacementControlledRobot,
    DisplacementLoads,
    FlexibleSegment,
    straight,
    TendonRobot,
)

L, RADIUS, E, OFFSET_R = 0.2, 0.5e-3, 200e9, 10e-3
G = E / 2.6
EI = E * np.pi * RADIUS**4 / 4
EA = E * np.pi * RADIUS**2
K = 1000.0  # N/m: k L r^2 / EI = 2.04, so the rod's compliance matters


def _robot(offset=0.0, friction=0.0):
    seg = FlexibleSegment(
        length=L,
        youngs_modulus=E,
        shear_modulus=G,
        outer_radius=RADIUS,
        routing=straight(OFFSET_R, [np.pi / 2, -np.pi / 2]),
        num_disks=1,
        steps_per_disk=8,
    )
    rod = TendonRobot(segments=(seg,), termination=(0, 0), disk_gravity="averaged")
    return DisplacementControlledRobot(
        rod,
        stiffness=np.array([K, 1.0]),
        offset=np.array([offset, 0.0]),
        friction=np.array([friction, 0.0]),
        controlled=(True, False),
    )


@eqx.filter_jit
def _solve(model, d, t, s):
    def one(d, t, s):
        phi = DisplacementLoads(jnp.stack([d, 0.0]), jnp.stack([0.0, t]), jnp.stack([s, 0.0]))
        sol = jc.solve(model, phi)
        return sol.outputs.tensions[0], sol.outputs.tip_position, sol.converged

    return jax.vmap(one)(d, t, s)


def _closed(d, t, g, d0=0.0):
    gk = g * K
    tau = gk * (d + d0 - L * t / EA + L * OFFSET_R**2 * t / EI) / (1 + gk * L * (1 / EA + OFFSET_R**2 / EI))
    tau = max(tau, 0.0)
    kappa = (tau - t) * OFFSET_R / EI
    v3 = 1 - (tau + t) / EA
    if kappa == 0:
        return tau, np.array([0.0, 0.0, v3 * L])
    th = kappa * L
    return tau, v3 * np.array([0.0, (1 - np.cos(th)) / kappa, np.sin(th) / kappa])


@pytest.fixture(scope="module")
def cases():
    d = np.array([5e-3, 1e-3, -2e-3, 5e-3, 5e-3, 4e-3])
    t = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5])
    s = np.array([0.0, 0.0, 0.0, 1.0, -1.0, 0.0])
    return d, t, s


def test_closed_form_tension_curvature_slack_friction_mixed(cases):
    d, t, s = cases
    mu = 0.2
    tau, tip, ok = _solve(_robot(friction=mu), d, t, s)
    assert np.all(ok)
    for i in range(len(d)):
        tau_ref, tip_ref = _closed(d[i], t[i], np.exp(-mu * s[i]))
        assert tau[i] == pytest.approx(tau_ref, rel=1e-7, abs=1e-10), i
        np.testing.assert_allclose(tip[i], tip_ref, rtol=0, atol=5e-8 * L)
    # The released tendon (case 2) is slack: zero tension, straight robot.
    assert tau[2] == 0.0 or abs(tau[2]) < 1e-12
    # Pull (s = +1) transmits less than release (s = -1) at the same command: hysteresis.
    assert tau[3] < tau[0] < tau[4]


def test_pretension_offset(cases):
    d, t, s = cases
    d0 = 1e-3
    tau, tip, ok = _solve(_robot(offset=d0), d, t, s * 0)
    assert np.all(ok)
    for i in range(len(d)):
        tau_ref, tip_ref = _closed(d[i], t[i], 1.0, d0)
        assert tau[i] == pytest.approx(tau_ref, rel=1e-7, abs=1e-10), i
        np.testing.assert_allclose(tip[i], tip_ref, rtol=0, atol=5e-8 * L)
    # -2 mm + 1 mm offset: still slack.
    assert abs(tau[2]) < 1e-12


@pytest.mark.slow  # compiles forward mode through the vmapped IFT solve (~5 min loaded)
def test_gradient_wrt_stiffness_and_displacement_vs_closed_form():
    """IFT gradients through the complementarity solve against the closed form's
    derivative (central differences of the closed form, step 1e-4 relative: error ~1e-8)."""
    model = _robot()

    def tip_y(k, d):
        # One solve for both cases (taut at 5 mm, slack at -1 mm): one compilation.
        m = eqx.tree_at(lambda m: m.stiffness, model, jnp.stack([k, 1.0]))
        _, tip, _ = _solve(m, jnp.stack([d, -1e-3]), jnp.zeros(2), jnp.zeros(2))
        return tip[:, 1]

    d0 = 5e-3
    (gk, gk_slack), (gd, gd_slack) = jax.jacfwd(tip_y, argnums=(0, 1))(jnp.asarray(K), jnp.asarray(d0))

    def ref(k, d):
        global K
        old, K = K, k
        try:
            return _closed(d, 0.0, 1.0)[1][1]
        finally:
            K = old

    hk, hd = 1e-4 * K, 1e-4 * d0
    fk = (ref(K + hk, d0) - ref(K - hk, d0)) / (2 * hk)
    fd = (ref(K, d0 + hd) - ref(K, d0 - hd)) / (2 * hd)
    assert float(gk) == pytest.approx(fk, rel=1e-5)
    assert float(gd) == pytest.approx(fd, rel=1e-5)
    # The slack tendon has no effect: zero gradient (away from the switch).
    assert abs(float(gk_slack)) < 1e-14


def test_bad_input():
    model = _robot()
    # check_actuation is what jc.solve calls first; called directly to skip a compilation.
    with pytest.raises(ValueError, match="shape"):
        model.check_actuation(DisplacementLoads(jnp.zeros(3)))
    with pytest.raises(ValueError, match="controlled has 1 entries"):
        DisplacementControlledRobot(model.robot, np.ones(2), np.zeros(2), np.zeros(2), (True,))
    with pytest.raises(ValueError, match="stiffness must be positive"):
        DisplacementControlledRobot(model.robot, np.array([1.0, -1.0]), np.zeros(2), np.zeros(2))
    with pytest.raises(Exception, match="direction must lie"):
        model.check_actuation(DisplacementLoads(jnp.zeros(2), direction=jnp.array([2.0, 0.0])))
    with pytest.raises(Exception, match="tension-controlled tendons must be >= 0"):
        model.check_actuation(DisplacementLoads(jnp.zeros(2), tensions=jnp.array([0.0, -1.0])))
