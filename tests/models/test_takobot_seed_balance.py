"""TakoBot `balance="seed"`: the seed's eqs. 8, 9, 11, 12 as printed, against the
consistent balance (itself tested against the energy gradient in test_takobot_model.py).

The central check builds the terms the seed omits independently, by explicit loops over
joints, discs and wires from the model's *outputs* (disc frames, tensions, spring forces),
and asserts `consistent - seed == omitted` on random states."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _takobot import REV, solve, tip_position

import jaxcontinuum as jc
from jaxcontinuum.lumped import stability, TakoBot
from jaxcontinuum.lumped._takobot import WIRE_ANGLES
from jaxcontinuum.presets import takobot

G = 9.80665


@eqx.filter_jit
def _both(consistent, seed, v, phi):
    """Both residuals and the consistent model's outputs at one state (one compilation
    per robot structure)."""
    return consistent.residual(v, phi), seed.residual(v, phi), consistent.outputs(v, phi)


@eqx.filter_jit
def _jacobians(consistent, seed, v, phi):
    """Forward mode of the consistent residual (cheaper to compile than its assembled
    Jacobian, which test_takobot_jacobian.py checks) and the seed model's hook."""
    return jax.jacfwd(consistent.residual)(v, phi), seed.residual_jacobian(v, phi)


def _pair(**kw):
    """A (consistent, seed) pair of 2 + 2-unit robots with every gravity term switched
    on: a payload and gravity off the backbone axis, so that no moment vanishes by
    symmetry."""
    kw.setdefault("payload", 0.03)
    c = takobot(units=(2, 2), **kw)
    c = eqx.tree_at(lambda m: m.gravity, c, jnp.array([2.0, -3.0, G]))
    return c, dataclasses.replace(c, balance="seed")


PAIRS = {
    "sliding": _pair(),
    "fixed": _pair(sliding=False),
    "twist": _pair(twisting=True, twist_stiffness=0.5),
}


def _rot(axis, t):
    c, s = np.cos(t), np.sin(t)
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _omitted(model, v, out):
    """`consistent - seed`, in residual units, from the outputs alone by loops: at joint
    i, the wire loads on the eyelets of disc i that a wire passes, every load on the
    discs beyond i, and the difference of the two gravity terms; at disc i's slide, the
    passing wires' axial pull and disc weight minus the seed's (n - i) m_p g; at disc
    i's twist, the passing wires' torque minus the seed's distal gravity moment about
    the rod."""
    n, m = model.num_units, model.num_proximal
    L, k = float(model.segment_length), float(model.spring_stiffness)
    g = np.asarray(model.gravity)
    md, mr, mw = float(model.disc_mass), float(model.rod_mass), float(model.payload)
    frames = np.asarray(out.disc_frames)
    P, D = frames[:, :3, 3], frames[:, :3, :3]  # discs 0..n
    U = np.vstack([np.full(3, np.nan), np.asarray(out.joint_positions)])  # U[1..n]
    r = float(model.eyelet_radius)
    local = np.stack([r * np.cos(WIRE_ANGLES), r * np.sin(WIRE_ANGLES), 0 * WIRE_ANGLES], -1)
    E = P[:, None] + np.einsum("kab,wb->kwa", D, local)  # eyelets (n + 1, 8, 3)
    f = np.asarray(out.wire_tensions)
    present = lambda j, w: 1 <= j <= n and (w < 4 or j <= m)  # wire w crosses gap j
    springs = np.zeros((n + 2, 8))  # S[j, w], gap j = 1..n, 0 where no spring
    for j in range(1, n + 1):
        cols = range(4, 8) if j <= m else range(4)
        for s, w in enumerate(cols):
            springs[j, w] = out.spring_forces[j - 1, s]
    t = np.zeros((n + 2, 8, 3))
    for j in range(1, n + 1):
        for w in range(8):
            c = E[j, w] - E[j - 1, w]
            t[j, w] = c / np.linalg.norm(c)

    def passing(i, w):
        return f[w] * (t[i + 1, w] - t[i, w]) if present(i, w) and present(i + 1, w) else np.zeros(3)

    def load(i, w):  # the consistent load on eyelet (i, w): springs and wire
        x = springs[i, w] * t[i, w] - springs[i + 1, w] * t[i + 1, w]
        if present(i, w):
            x = x - f[w] * t[i, w]
        if present(i + 1, w):
            x = x + f[w] * t[i + 1, w]
        return x

    ty = np.asarray(v[n : 2 * n])
    psi = np.asarray(out.twists)
    rods = [np.eye(3)] + [D[i] @ _rot("z", -psi[i - 1]) for i in range(1, n + 1)]
    qx, qy, qt, qs = (np.zeros(n) for _ in range(4))
    for i in range(1, n + 1):
        z = rods[i][:, 2]
        moment = sum(np.cross(E[i, w] - U[i], passing(i, w)) for w in range(8))
        for kk in range(i + 1, n + 1):
            moment = moment + sum(np.cross(E[kk, w] - U[i], load(kk, w)) for w in range(8))
        grav_c = mw * np.cross(P[n] - U[i], g)
        for kk in range(i, n + 1):
            mid = U[kk] + 0.5 * L * rods[kk][:, 2]
            grav_c = grav_c + md * np.cross(P[kk] - U[i], g) + mr * np.cross(mid - U[i], g)
        grav_s = mw * np.cross(P[n] - U[i], g)
        for kk in range(i + 1, n):
            grav_s = grav_s + (md + mr) * np.cross(P[kk] - U[i], g)
        moment = moment + grav_c - grav_s
        axis_x = (rods[i - 1] @ _rot("y", ty[i - 1]))[:, 0]
        axis_y = rods[i - 1][:, 1]
        qx[i - 1], qy[i - 1] = moment @ axis_x, moment @ axis_y
        qt[i - 1] = sum(np.cross(E[i, w] - P[i], passing(i, w)) for w in range(8)) @ z - grav_s @ z
        qs[i - 1] = (sum(passing(i, w) for w in range(8)) + md * g - (n - i) * (md + mr) * g) @ z
    ms = k * L * L
    return np.concatenate([qx / ms, qy / ms, qt[model._twist_free] / ms, qs[model._slide_free] / (k * L)])


@pytest.mark.parametrize("name", list(PAIRS))
def test_consistent_minus_seed_is_the_omitted_terms(name):
    """On random states the two residuals differ by exactly what the seed's printed
    equations leave out (built independently, above). Both sides are sums of O(1)
    terms in float64; 1e-12 relative to the residual's size allows the rounding of a
    few dozen cross products. The omitted terms are themselves O(1): the check
    cannot pass by both sides being negligible."""
    consistent, seed = PAIRS[name]
    rng = np.random.default_rng(7)
    for _ in range(3):
        v = jnp.asarray(rng.normal(size=consistent.num_unknowns) * 0.2)
        phi = jnp.asarray(rng.uniform(-3 * REV, 3 * REV, 4))
        wc, ws, out = _both(consistent, seed, v, phi)
        omitted = _omitted(consistent, v, out)
        scale = float(jnp.max(jnp.abs(wc)))
        np.testing.assert_allclose(np.asarray(wc - ws), omitted, rtol=0, atol=1e-12 * scale)
        assert np.max(np.abs(omitted)) > 1e-2 * scale


@pytest.mark.parametrize("name", ["sliding", "fixed"])
def test_tip_joint_is_the_same_balance(name):
    """The only unit on which the two balances must coincide. A one-unit TakoBot does
    not exist (each section needs a unit: `num_units >= 2`), but the tip unit is one on
    its own: no wire passes beyond its disc and no disc lies beyond it, so the seed's
    eq. 8 (springs and ending wires on the tip disc, the payload) is the free-body
    balance of everything distal of joint n. The seed gives the tip unit no mass of its
    own (its eq. 9 sums m_p over k = i + 1..n - 1), so with massless discs and rods the
    two residual rows of joint n agree on any state, while joint n - 1's do not."""
    consistent, seed = (eqx.tree_at(lambda m: (m.disc_mass, m.rod_mass), x, (0.0, 0.0)) for x in PAIRS[name])
    n = consistent.num_units
    rng = np.random.default_rng(11)
    for _ in range(3):
        v = jnp.asarray(rng.normal(size=consistent.num_unknowns) * 0.2)
        phi = jnp.asarray(rng.uniform(-3 * REV, 3 * REV, 4))
        wc, ws, _ = _both(consistent, seed, v, phi)
        scale = float(jnp.max(jnp.abs(wc)))
        tip_rows = np.array([n - 1, 2 * n - 1])
        np.testing.assert_allclose(ws[tip_rows], wc[tip_rows], rtol=0, atol=1e-13 * scale)
        assert float(jnp.max(jnp.abs((wc - ws)[np.array([n - 2, 2 * n - 2])]))) > 1e-3 * scale


def _straight_slides(model, axial):
    """Slides [m] of the straight robot at motors 0 with gravity along the backbone,
    solving the axial balance of discs 1..n-1 (positions z_i, z_0 = 0, z_n = T):
    `4 k (z_{i+1} - 2 z_i + z_{i-1}) + F_i - [i = m] 4 f_b = 0`, the four proximal wires
    ending on disc m with `f_b = k_p (u_p0 + (z_m - P_b0) / 2) / 2` (eqs. 13-14), and
    the axial load `F_i` of the balance under test. Linear in z."""
    n, m = model.num_units, model.num_proximal
    L, k, kp, u0 = 0.035, 800.0, 1600.0, 0.015
    T = 0.010 + (n - 1) * L + 0.025
    Pb0 = 0.010 + (m - 1) * L + 0.025
    a = np.zeros((n - 1, n - 1))
    b = -np.asarray(axial, float)
    for i in range(1, n):
        a[i - 1, i - 1] = -8 * k
        if i > 1:
            a[i - 1, i - 2] = 4 * k
        if i < n - 1:
            a[i - 1, i] = 4 * k
        else:
            b[i - 1] -= 4 * k * T
    a[m - 1, m - 1] -= kp
    b[m - 1] += 2 * kp * (u0 - Pb0 / 2)
    z = np.linalg.solve(a, b)
    return z - (0.010 + L * np.arange(n - 1))


def test_straight_robot_closed_form_both_balances():
    """Motors at 0, the robot hanging straight (gravity along z): both balances keep it
    straight, but they load the sliding discs differently. The consistent balance puts
    each disc's own weight m_d g on it; the seed's eq. 11 puts (n - i) m_p g on disc i.
    The seed model's Newton solve (forward-mode Jacobian) must land on its closed form
    (1e-12 m: the solve's tolerance on a linear problem), and the consistent residual
    must vanish at its own (the consistent solve is checked in test_takobot_model.py);
    the two differ by ~0.1 mm, so neither passes for the other."""
    consistent = takobot(units=(2, 2))
    seed = takobot(units=(2, 2), balance="seed")
    n, mp, md = consistent.num_units, 0.020, 0.010
    seed_slides = _straight_slides(seed, [(n - i) * mp * G for i in range(1, n)])
    cons_slides = _straight_slides(consistent, [md * G] * (n - 1))
    assert np.max(np.abs(seed_slides - cons_slides)) > 5e-5
    sol = solve(seed, jnp.zeros(4))
    assert sol.converged
    o = sol.outputs
    np.testing.assert_allclose(o.slides[:-1], seed_slides, atol=1e-12)
    np.testing.assert_allclose(o.coordinates[: 2 * n], 0.0, atol=1e-12)
    np.testing.assert_allclose(o.tip_position[:2], 0.0, atol=1e-12)
    v = jnp.concatenate([jnp.zeros(2 * n), jnp.asarray((cons_slides - 0.025) / 0.035)])
    wc, _, _ = _both(consistent, seed, v, jnp.zeros(4))
    np.testing.assert_allclose(wc, 0.0, atol=1e-12)


def test_seed_balance_is_not_conservative():
    """The consistent residual is `-grad V`, so its Jacobian is symmetric; the seed's
    is not (its joint moments are not the derivative of any energy), which is why
    `residual_jacobian` falls back to forward mode for it. The asymmetry is O(1) at a
    bent state, against rounding (1e-12) for the consistent one."""
    consistent, seed = PAIRS["sliding"]
    v = jnp.asarray(np.random.default_rng(5).normal(size=consistent.num_unknowns) * 0.2)
    phi = jnp.array([2 * REV, -REV, 0.5 * REV, REV])
    jc_, js = _jacobians(consistent, seed, v, phi)
    assert float(jnp.max(jnp.abs(jc_ - jc_.T))) < 1e-12 * float(jnp.max(jnp.abs(jc_)))
    assert float(jnp.max(jnp.abs(js - js.T))) > 0.1 * float(jnp.max(jnp.abs(js)))


@eqx.filter_jit
def _tip_jacobian(model, sol, phi):
    return jc.actuation_jacobian(model, sol, phi, tip_position)


def test_seed_actuation_jacobian_matches_central_differences():
    """The implicit function theorem through the seed model's forward-mode hook (what
    the notebook's inverse kinematics uses) against central differences of its own
    solve (the compiled solve of the straight-robot test). h = 1e-3 rad of motor angle
    moves the tip ~1e-6 m; the O(h^2) truncation is ~1e-10 of the entries (~1 mm/rad)
    and the solves' rounding ~1e-12 m / h, so 1e-6 relative is a wide margin that a
    wrong sign or a missing term of dw/dphi (O(1)) cannot pass."""
    seed = takobot(units=(2, 2), balance="seed")
    phi = jnp.array([0.8 * REV, 0.5 * REV, -0.3 * REV, 0.4 * REV])
    sol = solve(seed, phi)
    assert sol.converged and int(sol.outputs.status) == 0
    jac = np.asarray(_tip_jacobian(seed, sol, phi))
    h = 1e-3
    fd = np.stack(
        [
            (
                np.asarray(solve(seed, phi + h * e, sol.value).outputs.tip_position)
                - np.asarray(solve(seed, phi - h * e, sol.value).outputs.tip_position)
            )
            / (2 * h)
            for e in np.eye(4)
        ],
        -1,
    )
    scale = np.abs(fd).max()
    assert scale > 1e-4  # m/rad: the motors move the tip
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-6 * scale)


def test_bad_balance_value():
    with pytest.raises(ValueError, match="balance must be one of"):
        takobot(balance="paper")
    with pytest.raises(ValueError, match="balance must be one of"):
        dataclasses.replace(takobot(units=(2, 2)), balance="Seed")


def test_hessian_and_stability_refuse_the_seed_balance():
    """The seed residual is not an energy gradient: its equilibria are not stationary
    points of the energy, whose Hessian therefore says nothing about them."""
    seed = PAIRS["sliding"][1]
    v, phi = jnp.zeros(seed.num_unknowns), jnp.zeros(4)
    with pytest.raises(ValueError, match="not the gradient of the potential energy"):
        seed.hessian(v, phi)
    with pytest.raises(ValueError, match="not the gradient of the potential energy"):
        stability(seed, v, phi)
    assert isinstance(seed, TakoBot) and seed.balance == "seed"
