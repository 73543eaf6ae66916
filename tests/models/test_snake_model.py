"""Physics of the snake vertebra model (seed 003): closed forms, the energy formulation,
the friction law's own closed form, stops as constraints, buoyancy, gradients."""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
from helpers import central_difference

import jaxcontinuum as jc
from jaxcontinuum.vertebra import arc_jacobians, arc_transform, VertebraLoads, VertebraRobot


@functools.cache
def snake(**kw):
    return jc.presets.snake(**kw)


def loads(t, **kw):
    return VertebraLoads(jnp.asarray(t, float), **kw)


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


@pytest.mark.parametrize("u", [(0.3, -0.2), (-0.05, 0.7), (1e-5, 2e-5), (0.0, 0.0)])
def test_arc_matches_seed_eqs_1_to_4(u):
    """R = Rz(phi) Ry(theta) Rz(-phi), d = r (cos phi (1 - cos t), sin phi (1 - cos t), sin t)."""
    l = 0.02
    R, d = arc_transform(jnp.asarray(u), l)
    theta = np.hypot(*u)
    if theta == 0:
        np.testing.assert_allclose(R, np.eye(3), atol=1e-15)
        np.testing.assert_allclose(d, [0, 0, l], atol=1e-15)
        return
    phi = np.arctan2(-u[0], u[1])
    R_ref = _rot_z(phi) @ _rot_y(theta) @ _rot_z(-phi)
    r = l / theta
    d_ref = [r * np.cos(phi) * (1 - np.cos(theta)), r * np.sin(phi) * (1 - np.cos(theta)), r * np.sin(theta)]
    # The closed form itself loses digits as theta -> 0 (1 - cos t); 1e-12 m covers it.
    np.testing.assert_allclose(R, R_ref, atol=1e-12)
    np.testing.assert_allclose(d, d_ref, atol=1e-12)


@pytest.mark.parametrize("u", [(0.3, -0.2), (1e-4, -3e-4), (0.0, 0.0), (0.2, 0.5, 0.3)])
def test_arc_jacobians_match_autodiff(u):
    u = jnp.asarray(u)
    dd, jw = arc_jacobians(u, 0.02)
    dd_ad = jax.jacfwd(lambda x: arc_transform(x, 0.02)[1])(u)
    dR = jax.jacfwd(lambda x: arc_transform(x, 0.02)[0])(u)
    R = arc_transform(u, 0.02)[0]
    Om = jnp.einsum("ijk,lj->kil", dR, R)
    jw_ad = jnp.stack([Om[:, 2, 1], Om[:, 0, 2], Om[:, 1, 0]])
    np.testing.assert_allclose(dd, dd_ad, atol=1e-15)
    np.testing.assert_allclose(jw, jw_ad, atol=1e-13)
    np.testing.assert_allclose(Om + jnp.swapaxes(Om, 1, 2), 0.0, atol=1e-13)  # skew


def test_energy_gradient_is_the_virtual_work_balance():
    """Frictionless: the hand-written generalized forces equal minus the gradient of the
    potential energy (tendons, oblique gravity, buoyancy, tip force) at random angles."""
    robot = snake(environment="water_horizontal", friction=False, stops=False)
    robot = jc.vertebra.VertebraRobot(**{**_fields(robot), "gravity": (2.0, -9.0, -3.0)})
    rng = np.random.default_rng(0)
    for _ in range(3):
        u = jnp.asarray(rng.normal(size=(8, 2)) * 0.2)
        phi = loads(rng.uniform(0, 2, 4), tip_force=jnp.asarray(rng.normal(size=3) * 0.1))
        grad = _energy_gradient(robot, u, phi)
        w = _balance(robot, u, phi)
        # Both are sums of ~50 terms of size ~0.03 N m: rounding is ~1e-17.
        np.testing.assert_allclose(w, grad, atol=1e-14)


@eqx.filter_jit
def _energy_gradient(robot, u, phi):
    return jax.grad(robot.energy)(u, phi)


@eqx.filter_jit
def _balance(robot, u, phi):
    return robot._stiffness() * u - robot.generalized_forces(u, phi)


@eqx.filter_jit
def _residual(robot, v, phi):
    return robot.residual(v, phi)


def _fields(robot):
    names = [
        "lengths",
        "stiffness",
        "torsional_stiffness",
        "limits",
        "tendon_offset",
        "tendon_angles",
        "disk_masses",
        "joint_masses",
        "disk_volumes",
        "joint_volumes",
        "gravity",
        "fluid_density",
        "friction_coefficient",
        "friction_decay",
        "max_tension",
        "twist",
        "balance",
        "antagonistic_pairs",
        "antagonistic",
    ]
    return {n: getattr(robot, n) for n in names}


def _variant(robot, **changes):
    return VertebraRobot(**{**_fields(robot), **changes})


@pytest.mark.parametrize("balance", ["virtual_work", "seed"])
def test_pure_tip_moment_closed_form(balance):
    """A pure moment M about y0 bends every vertebra by exactly M / K_y (planar bending
    about a fixed axis: the angular Jacobian is the identity on it), in both balances."""
    robot = _variant(snake(friction=False, stops=False), gravity=(0.0, 0.0, 0.0), balance=balance)
    M = 0.02
    phi = loads(np.zeros(4), tip_moment=jnp.array([0.0, M, 0.0]))
    exact = jnp.stack([jnp.zeros(8), M / robot.stiffness[:, 1]], axis=1).reshape(-1)
    np.testing.assert_allclose(_residual(robot, exact, phi), 0.0, atol=1e-14)
    if balance == "virtual_work":  # one solve compilation is enough
        sol = jc.solve(robot, phi)
        assert sol.converged
        np.testing.assert_allclose(sol.value, exact, rtol=1e-10, atol=1e-14)


def test_single_tendon_planar_closed_form():
    """Tendon 1 alone, no gravity or friction: each vertebra solves its own scalar
    equation K theta = -F dL/dtheta, L(theta) the chord between its two holes
    (the tendon's potential is F * length, and each chord depends on one vertebra)."""
    robot = _variant(snake(friction=False, stops=False), gravity=(0.0, 0.0, 0.0))
    F, r = 0.8, float(robot.tendon_offset[0])
    sol = jc.solve(robot, loads([F, 0, 0, 0]))
    assert sol.converged

    def chord(theta, l):
        if abs(theta) < 1e-9:
            return l
        x = l * (1 - np.cos(theta)) / theta + r * np.cos(theta) - r
        z = l * np.sin(theta) / theta - r * np.sin(theta)
        return np.hypot(x, z)

    for i in range(8):
        l, K = float(robot.lengths[i]), float(robot.stiffness[i, 1])
        h = 1e-6

        def f(t):
            return K * t + F * (chord(t + h, l) - chord(t - h, l)) / (2 * h)

        theta = scipy.optimize.brentq(f, 1e-4, 1.0, xtol=1e-14)
        # The central difference of the chord length is accurate to ~1e-10 rad here.
        np.testing.assert_allclose(sol.outputs.angles[i, 1], theta, rtol=1e-7)


def test_friction_tension_drop_closed_form():
    """At the solution, every hole satisfies T_out = T_in - mu(sigma) |P f| with
    f = T_out e_out - T_in e_in recomputed from the disk frames (eqs. 22-27), sigma the
    angle between the chords, mu = 0.689 exp(-0.027 sigma)."""
    robot = snake()
    sol = jc.solve(robot, loads([1.0, 0.6, 0, 0]))
    assert sol.converged
    o = jax.device_get(sol.outputs)
    frames = o.disk_frames
    a = np.asarray(robot.tendon_angles)
    holes = np.stack([np.cos(a), np.sin(a), 0 * a], 1) * float(robot.tendon_offset[0])
    P = frames[:, None, :3, 3] + np.einsum("dij,tj->dti", frames[:, :3, :3], holes)
    e = np.diff(P, axis=0)
    e /= np.linalg.norm(e, axis=-1, keepdims=True)
    T = o.tensions
    for i in range(1, 8):
        n = frames[i, :3, 2]
        for c in range(4):
            sigma = np.degrees(np.arccos(np.clip(-e[i - 1, c] @ e[i, c], -1, 1)))
            mu = 0.689 * np.exp(-0.027 * sigma)
            f = T[i, c] * e[i, c] - T[i - 1, c] * e[i - 1, c]
            N = np.linalg.norm(f - (f @ n) * n)
            # arccos near 180 deg loses ~1e-8 rad; mu N ~ 1e-4 N, so 1e-12 N is ample.
            assert abs(T[i, c] - (T[i - 1, c] - mu * N)) < 1e-11
            np.testing.assert_allclose(o.wrap_angles[i - 1, c], sigma, atol=1e-5)
    # Pulled: tension decreases along the pulled tendons; slack ones stay slack.
    assert np.all(np.diff(T[:, 0]) < 0) and np.all(np.abs(T[:, 2:]) < 1e-20)
    # The seed's finding (Fig. 4): near-straight chords give mu ~ 0.005, a loss of <1 %.
    assert np.all(o.friction_coefficients < 0.02)
    assert 0.98 < T[-1, 0] / T[0, 0] < 1.0


def test_friction_direction_and_frictionless_limit():
    base = snake(stops=False)
    t = [1.0, 0.0, 0.0, 0.0]
    pulled = jc.solve(base, loads(t))
    released = jc.solve(base, loads(t, friction_sign=-1.0))
    none = jc.solve(snake(friction=False, stops=False), loads(t))
    Tp, Tr = pulled.outputs.tensions[:, 0], released.outputs.tensions[:, 0]
    assert np.all(np.diff(Tp) < 0) and np.all(np.diff(Tr) > 0)
    np.testing.assert_allclose(none.outputs.tensions[:, 0], 1.0, rtol=1e-14)
    # Pulled loses tension, so it bends less than frictionless, and released more.
    x = lambda s: float(s.outputs.tip_position[0])  # noqa: E731
    assert x(pulled) < x(none) < x(released)
    # mu0 -> 0 converges to the frictionless solution linearly in mu0.
    d = []
    for mu0 in (1e-2, 1e-3):
        s = jc.solve(_variant(base, friction_coefficient=mu0), loads(t))
        d.append(np.max(np.abs(s.outputs.tip_position - none.outputs.tip_position)))
    assert d[1] < 0.2 * d[0] and d[1] < 1e-5


def test_stops_are_complementarity_constraints():
    robot = snake()
    for t in ([1.2, 0, 0, 0], [0, 1.2, 0, 0], [1.2, 0, 1.2, 0], [2.5, 0, 0, 0]):
        sol = jc.solve(robot, loads(t))
        assert sol.converged
        o = jax.device_get(sol.outputs)
        lim = np.asarray(robot.limits)
        assert np.all(np.abs(o.angles) <= lim * (1 + 1e-14))
        lam = o.contact_moments
        on = o.contact
        assert on.any()
        np.testing.assert_allclose(np.abs(o.angles[on]), lim[on], rtol=1e-14)
        assert np.all(lam[on] * o.angles[on] > 0)  # the stop pushes back
        assert np.all(lam[~on] == 0)
        assert np.all(np.abs(o.angles[~on]) < lim[~on])
    # Below every stop the constrained and free robots agree exactly.
    small = loads([0.3, 0.2, 0, 0])
    a = jc.solve(robot, small).outputs.tip_position
    b = jc.solve(snake(stops=False), small).outputs.tip_position
    np.testing.assert_allclose(a, b, atol=1e-15)


def test_stops_shrink_the_workspace():
    t = loads([2.5, 0, 0, 0])
    free = jc.solve(snake(stops=False), t).outputs
    stopped = jc.solve(snake(), t).outputs
    assert stopped.tip_position[0] < free.tip_position[0] - 0.02


def test_buoyancy_is_reduced_weight():
    """Immersion = the same robot in air with masses reduced by rho V (eqs. 34-38)."""
    water = snake(environment="water_horizontal")
    rho = float(water.fluid_density)
    # eqx.tree_at bypasses the constructor's check (negative "masses" are the point here).
    dry = eqx.tree_at(
        lambda r: (r.fluid_density, r.disk_masses, r.joint_masses),
        water,
        (
            jnp.asarray(0.0, dtype=float),
            water.disk_masses - rho * water.disk_volumes,
            water.joint_masses - rho * water.joint_volumes,
        ),
    )
    t = loads([0.4, 0, 0.3, 0])
    a = jc.solve(water, t).outputs.tip_position
    b = jc.solve(dry, t).outputs.tip_position
    np.testing.assert_allclose(a, b, atol=1e-14)
    # PA12 (930 kg/m^3) floats, so only the aluminium sensors sag the horizontal robot:
    # it droops far less in water than in air.
    air = jc.solve(snake(environment="air_horizontal"), loads(np.zeros(4))).outputs
    wet = jc.solve(water, loads(np.zeros(4))).outputs
    assert air.tip_position[1] < wet.tip_position[1] < 0


@eqx.filter_jit
def _tip_and_jacobian(robot, t):
    def tip(t):
        return jc.solve(robot, VertebraLoads(t)).outputs.tip_position

    return tip(t), jax.jacfwd(tip)(t)


@pytest.mark.slow  # compiles the forward-mode solve (~1-2 min on a loaded 2-core CPU)
def test_gradient_matches_central_differences():
    robot = snake()  # with friction; the load keeps every angle off its stop
    t0 = np.array([0.5, 0.3, 0.0, 0.0])
    _, J = _tip_and_jacobian(robot, jnp.asarray(t0))

    def tip(t2):  # the two pulled tendons (the slack ones cannot go negative)
        t = np.concatenate([t2, t0[2:]])
        return _tip_and_jacobian(robot, jnp.asarray(t))[0]

    fd = central_difference(tip, t0[:2], 1e-5)
    # Central differences with h = 1e-5 N: truncation ~h^2 |third derivative| ~ 1e-10 m/N,
    # rounding ~1e-16 m / 1e-5 N; the tip moves ~0.05 m/N.
    np.testing.assert_allclose(J[:, :2], fd, atol=1e-8)
    # A slack tendon: compare a one-sided (forward) difference, error ~h |p''| ~ 1e-7.
    t1 = t0.copy()
    t1[2] = 1e-6
    fwd = (np.asarray(_tip_and_jacobian(robot, jnp.asarray(t1))[0]) - np.asarray(tip(t0[:2]))) / 1e-6
    np.testing.assert_allclose(J[:, 2], fwd, atol=1e-6)


@pytest.mark.slow  # a second model structure: compiles its own solve
def test_twist_term_available_and_inactive_without_torque():
    """With the torsional term on (eq. 33): planar bending twists nothing (symmetry) and
    reproduces the twist-free robot; bending in both planes twists only slightly (the
    tendons' off-axis pulls have a small torque about the bent backbone); a tip moment
    about z0 twists the straight robot's vertebrae by exactly M / (G I0 / l)."""
    plain = snake(friction=False, stops=False)
    twisted = _variant(plain, twist=True, gravity=(0.0, 0.0, 0.0))
    plain = _variant(plain, gravity=(0.0, 0.0, 0.0))
    t = loads([0.6, 0.0, 0, 0])
    a = jc.solve(twisted, t)
    b = jc.solve(plain, t)
    assert a.converged and b.converged
    np.testing.assert_allclose(a.outputs.tip_position, b.outputs.tip_position, atol=1e-14)
    np.testing.assert_allclose(a.outputs.twist, 0.0, atol=1e-14)
    both = jc.solve(twisted, loads([0.6, 0.2, 0, 0]))
    assert both.converged
    tw = np.abs(np.asarray(both.outputs.twist))
    assert 0 < tw.max() < 1e-3  # rad; the torsional stiffness is 10x the bending one
    M = 0.01
    c = jc.solve(twisted, loads(np.zeros(4), tip_moment=jnp.array([0.0, 0.0, M])))
    np.testing.assert_allclose(c.outputs.twist, M / twisted.torsional_stiffness, rtol=1e-10)
