"""TakoBot with capstan friction at the eyelets (`capstan=True`): zero friction is today's
model, each eyelet follows Euler-Eytelwein with the wrap angle of its two chords, the
solved chain is in global equilibrium, and the friction coefficient's derivative through
the solve matches central differences."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _takobot import REV, SLIDING

import jaxcontinuum as jc
from jaxcontinuum.lumped import WIRE_NAMES
from jaxcontinuum.lumped._wires import capstan_tensions, WIRE_ANGLES, wrap_angles

CAPSTAN = dataclasses.replace(SLIDING, capstan=True)
# Motor a pulls a, b pulls b, d turns backwards (pulls d^), c stands still.
PHI = jnp.array([2.5 * REV, 1.5 * REV, 0.0, -1.0 * REV])
# Slip of each wire (+1 pulled, -1 paid out, 0 at rest), in WIRE_NAMES' order.
SLIP = np.array([1.0, -1.0, 0.0, 0.0, 1.0, -1.0, -1.0, 1.0])
MU = 0.2


@eqx.filter_jit
def _residuals(plain, capstan, v, phi):
    return plain.residual(v, phi), capstan.residual(v, phi), capstan.outputs(v, phi)


@eqx.filter_jit
def _tip_and_tangent(model, mu, phi):
    """The solved state at friction `mu` and d tip / d mu (implicit differentiation)."""

    def tip(m):
        sol = jc.solve(eqx.tree_at(lambda r: r.eyelet_friction, model, m), phi)
        return sol.outputs.tip_position, (sol.outputs, sol.converged)

    out, dtip, aux = jax.jvp(tip, (mu,), (jnp.ones_like(mu),), has_aux=True)
    return out, dtip, aux


def test_zero_friction_is_the_frictionless_model():
    """`capstan=True` with mu = 0 multiplies every tension by exp(0) = 1: the residual is
    today's to the bit (the default `capstan=False` runs today's program unchanged), and
    every gap carries the base tension."""
    rng = np.random.default_rng(5)
    for _ in range(2):
        v = jnp.asarray(rng.normal(size=SLIDING.num_unknowns) * 0.15)
        phi = jnp.asarray(rng.uniform(-2 * REV, 2 * REV, 4))
        w0, w1, out = _residuals(SLIDING, CAPSTAN, v, phi)
        np.testing.assert_array_equal(w0, w1)
        present = np.asarray(SLIDING._wire_present)
        np.testing.assert_array_equal(out.gap_tensions, np.where(present, out.wire_tensions[None], 0.0))
        assert np.max(np.abs(w0)) > 1e-2


def test_single_eyelet_closed_form():
    """One eyelet with chords at a known angle beta: `wrap_angles` gives beta (also
    1e-9 rad, where arccos would lose half its digits) and `capstan_tensions` the
    Euler-Eytelwein ratio exp(-+ mu beta) for pulled and released wires, exp(0) at rest."""
    law = jax.jit(lambda units: (wrap_angles(units), capstan_tensions(10.0, wrap_angles(units), SLIP[:3], MU)))
    for beta in (1e-9, 0.3, 1.2):
        below = np.array([0.0, np.sin(0.2), np.cos(0.2)])
        above = np.array([0.0, np.sin(0.2 + beta), np.cos(0.2 + beta)])
        wraps, t = law(jnp.asarray(np.stack([below, above])[:, None, :].repeat(3, 1)))
        np.testing.assert_allclose(wraps[0], 0.2, rtol=1e-14)  # the base eyelet: e_z to t_1
        np.testing.assert_allclose(wraps[1], beta, rtol=1e-12, atol=1e-15)  # inputs rounded to 1e-16
        np.testing.assert_allclose(t[1] / t[0], [np.exp(-MU * beta), np.exp(MU * beta), 1.0], rtol=1e-14)


@pytest.mark.slow
def test_friction_solution():
    """A solved chain with mu = 0.2 (one compiled program for all three checks):

    1. per eyelet, T_above / T_below = exp(-slip mu beta) with beta recomputed here by
       arccos from the solved disc frames (an independent route to the wrap angle);
    2. global equilibrium of everything distal of joint 1 (discs, rods and the wires cut
       in gap 1): the moment about u_1 of the cut wires' tensions, the gap-1 springs and
       the weights has no component on the joint's two axes, to rounding (1e-10 N m
       against ~0.1 N m terms): the friction at the eyelets is internal;
    3. d tip / d mu from the implicit function theorem against central differences
       (h = 1e-4: truncation ~h^2 |tip'''| < 1e-9 m, solve noise ~1e-12 / h)."""
    mu = jnp.asarray(MU)
    tip, dtip, (out, conv) = _tip_and_tangent(CAPSTAN, mu, PHI)
    assert bool(conv)
    m, n = CAPSTAN, CAPSTAN.num_units
    frames = np.asarray(out.disc_frames)
    local = float(m.eyelet_radius) * np.stack([np.cos(WIRE_ANGLES), np.sin(WIRE_ANGLES), np.zeros(8)], -1)
    eyelets = frames[:, None, :3, 3] + np.einsum("dab,wb->dwa", frames[:, :3, :3], local)
    t = np.diff(eyelets, axis=0)
    t /= np.linalg.norm(t, axis=-1, keepdims=True)
    gap = np.asarray(out.gap_tensions)
    present = np.asarray(m._wire_present)

    # 1. Euler-Eytelwein at every eyelet a wire passes (base eyelet: from e_z).
    below = np.concatenate([np.broadcast_to([0.0, 0.0, 1.0], (1, 8, 3)), t[:-1]])
    beta = np.arccos(np.clip(np.sum(below * t, -1), -1, 1))
    np.testing.assert_allclose(gap[0], out.wire_tensions * np.exp(-SLIP * MU * beta[0]), rtol=1e-12)
    for j in range(1, n):
        w = present[j]
        np.testing.assert_allclose(gap[j, w], gap[j - 1, w] * np.exp(-SLIP[w] * MU * beta[j, w]), rtol=1e-10)
    assert gap[-1, 0] < 0.97 * out.wire_tensions[0] and gap[-1, 1] > 1.02 * out.wire_tensions[1]  # a falls, a^ grows

    # 2. Global balance about joint 1.
    g = np.asarray(m.gravity)
    u = np.asarray(out.joint_positions)
    arm = lambda x: x - u[0]
    force = -gap[0][:, None] * t[0]  # the cut wires pull disc 1 towards the base
    spring_cols = np.asarray(m._spring_wire)[0]  # gap 1's springs (the proximal eyelets)
    force[spring_cols] += np.asarray(out.spring_forces)[0][:, None] * t[0, spring_cols]
    moment = np.cross(arm(eyelets[1]), force).sum(0)
    centres = frames[1:, :3, 3]
    mids = u + 0.5 * float(m.segment_length) * frames[1:, :3, 2]
    moment += np.cross(arm(centres), float(m.disc_mass) * g).sum(0)
    moment += np.cross(arm(mids), float(m.rod_mass) * g).sum(0)
    axes = np.stack([frames[1, :3, 0], [0.0, 1.0, 0.0]])  # R_y(theta_y,1) e_x and e_y
    np.testing.assert_allclose(axes @ moment, 0.0, atol=1e-10)
    frictionless = np.cross(arm(eyelets[1]), (gap[0] - out.wire_tensions)[:, None] * t[0]).sum(0)
    assert np.max(np.abs(axes @ frictionless)) > 1e-3  # the base eyelet's friction is seen

    # 3. Central differences in mu.
    h = 1e-4
    tp = _tip_and_tangent(CAPSTAN, mu + h, PHI)[0]
    tm = _tip_and_tangent(CAPSTAN, mu - h, PHI)[0]
    np.testing.assert_allclose(dtip, (tp - tm) / (2 * h), rtol=1e-5, atol=1e-9)
    assert np.max(np.abs(dtip)) > 1e-3  # m per unit mu: friction moves the tip by millimetres


def test_capstan_bad_input():
    with pytest.raises(ValueError, match="capstan=True"):
        dataclasses.replace(SLIDING, eyelet_friction=0.1)
    with pytest.raises(ValueError, match="must be >= 0"):
        dataclasses.replace(CAPSTAN, eyelet_friction=-0.1)
    with pytest.raises(ValueError, match="balance='consistent'"):
        dataclasses.replace(CAPSTAN, balance="seed")
    with pytest.raises(ValueError, match=r"motor_direction must be a \(4,\)"):
        dataclasses.replace(CAPSTAN, motor_direction=jnp.ones(3))
    with pytest.raises(ValueError, match="not conservative"):
        CAPSTAN.hessian(jnp.zeros(CAPSTAN.num_unknowns), PHI)
    assert WIRE_NAMES[0] == "a" and WIRE_NAMES[1] == "a^"  # SLIP's order
