"""Table 1 of seed 000 with the 10-unit prototypes (5 + 5 units, boundary disc fixed, as
built): the largest tip payload held at a 45-degree bend with every wire taut, and the
ideal lead-screw torque that takes. Slow: each 10-unit robot compiles its own solve."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcontinuum as jc
from jaxcontinuum.presets import takobot

REV = 2 * np.pi
DRIVE = jnp.array([1.0, 1.0, 0.0, 1.0])  # motors a = b = d: both sections bend in the y-z plane
STEPS = jnp.linspace(0.0, 9.0 * REV, 37)  # 0.25 rev apart


def _robot(sliding, payload=0.0, mu=None):
    return takobot(sliding=sliding, units=(5, 5), fixed_boundary=True, payload=payload, eyelet_friction=mu)


@jax.jit
def _path(model):
    """Warm-started solves along DRIVE; per step the tip bend [deg], the largest motor
    torque [N m] and whether the state is converged and physical."""

    def step(v, phi):
        s = jc.solve(model, phi, guess=v)
        axis = s.outputs.tip_rotation[:, 2]
        bend = jnp.degrees(jnp.arctan2(jnp.linalg.norm(axis[:2]), axis[2]))
        ok = s.converged & (s.outputs.status == 0)
        return s.value, (bend, jnp.max(jnp.abs(s.outputs.motor_torques)), ok, jnp.min(s.outputs.wire_tensions))

    phis = STEPS[:, None] * DRIVE
    return jax.lax.scan(step, model.initial_guess(phis[0]), phis)[1]


def _hold_45(model):
    """(torque [N m] at a 45-degree tip bend or None if a wire goes slack first, smallest
    wire tension at rest [N], largest bend with taut wires [deg])."""
    bend, torque, ok, tension = (np.asarray(x) for x in _path(model))
    k = len(ok) - 1 if ok.all() else int(np.argmin(ok)) - 1
    held = np.interp(45.0, bend[: k + 1], torque[: k + 1]) if bend[k] >= 45.0 else None
    return held, float(tension[0]), float(bend[k])


def _payload_limit(sliding, mu=None, halvings=8):
    """Bisection (to 1.6 kg / 2^halvings) for the largest payload held at 45 degrees with
    taut wires."""
    lo, hi = 0.0, 1.6
    for _ in range(halvings):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _hold_45(_robot(sliding, mid, mu))[0] is not None else (lo, mid)
    return lo


@pytest.mark.slow
def test_table1_payload_and_torque():
    """Both robots hold Table 1's payloads (175 / 220 g) at 45 degrees with ideal torques
    60 times below its 0.69 N m. Their payload limit is the pretension's: the released wire
    of a pair goes slack when the torque `(f - f^) lambda / 2 pi` reaches `2 f_rest lambda /
    2 pi` (its partner carries `2 f_rest` plus what bending adds to the two paths), here
    22.9 mN m for 12 N. With the boundary disc fixed the two robots hold the same load
    (within 1 %), unlike Table 1's 175 against 220 g. Eyelet friction (mu = 0.3) raises
    the torque and lowers the limit."""
    lead = 6e-3
    found = {}
    for sliding in (True, False):
        held = {m: _hold_45(_robot(sliding, m)) for m in (0.0, 0.175, 0.220)}
        torques = {m: h[0] for m, h in held.items()}
        limit = _payload_limit(sliding)
        t_lim, f_rest, _ = _hold_45(_robot(sliding, limit))
        ceiling = 2 * f_rest * lead / (2 * np.pi)
        found[sliding] = limit, torques
        print(
            f"sliding={sliding}: 45 deg with 0 / 175 / 220 g: "
            + " / ".join(f"{t * 1e3:.2f}" for t in torques.values())
            + f" mN m; limit {limit * 1e3:.0f} g at {t_lim * 1e3:.1f} mN m (2 f_rest lambda / 2 pi = {ceiling * 1e3:.1f})"
        )
        assert torques[0.220] < 0.69 / 50 and torques[0.0] < torques[0.175] < torques[0.220]
        assert held[0.175][2] > 80.0 and held[0.220][2] > 80.0  # Table 1: 45-50 degrees at most
        assert abs(t_lim / ceiling - 1) < 0.1
        assert 0.6 < limit < 0.9  # 738-739 g when written (to 6 g): 3-4 times Table 1's payloads
    assert abs(found[False][0] / found[True][0] - 1) < 0.01
    t_mu = _hold_45(_robot(True, 0.220, 0.3))[0]
    limit_mu = _payload_limit(True, 0.3, halvings=6)
    print(f"sliding, mu = 0.3: 45 deg with 220 g: {t_mu * 1e3:.2f} mN m; limit {limit_mu * 1e3:.0f} g")
    assert t_mu > 1.2 * found[True][1][0.220] and limit_mu < 0.8 * found[True][0]
