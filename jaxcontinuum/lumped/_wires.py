"""The TakoBot's wires: their order, eyelet angles and motors (seed 000, Fig. 17), and the
capstan law of their friction at the eyelets."""

import jax.numpy as jnp
import numpy as np

# Wires, in this order everywhere: a, a^, c, c^ (distal section, through every disc)
# and b, b^, d, d^ (proximal section, ending at the boundary disc). Eyelet angles [rad]
# are an assumption (the seed's Fig. 17 gives no numbers): a at +y so that motor a bends
# the distal section in the y-z plane (the seed's planar tasks), c at +x, and the proximal
# pairs at 45 / 135 degrees, so that motors b and d together bend the proximal section in
# the y-z plane (sec. 4.2: "we actuated motor a, motor b and motor d").
WIRE_NAMES = ("a", "a^", "c", "c^", "b", "b^", "d", "d^")
WIRE_ANGLES = np.deg2rad([90.0, 270.0, 0.0, 180.0, 45.0, 225.0, 135.0, 315.0])
# Motors in the order (a, b, c, d); wire w is driven by motor WIRE_MOTOR[w] with sign
# WIRE_SIGN[w] (+1: pulled when the motor angle grows).
WIRE_MOTOR = np.array([0, 0, 2, 2, 1, 1, 3, 3])
WIRE_SIGN = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])


def _safe_norm(x):
    """`|x|` along the last axis with a zero (not NaN) derivative at `x = 0`: the wrap
    of a straight wire is a kink of the capstan law, and Newton starts there."""
    sq = jnp.sum(x**2, -1)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def wrap_angles(units):
    """(gaps, wires) wrap angle [rad] of each wire at the lower eyelet of each gap: the
    angle between the unit chord below the eyelet and the one above it.

    `units` (gaps, wires, 3) are the unit chords `t_j` of gaps `j = 1..n`; the wire
    reaches the base disc's eyelet along the base axis `e_z` (from the actuation unit
    behind the base disc, an assumption). `2 atan2(|t_j - t_{j-1}|, |t_j + t_{j-1}|)` is
    the angle accurate near zero, where `arccos(t_j . t_{j-1})` loses half the digits."""
    below = jnp.concatenate([jnp.zeros_like(units[:1]).at[..., 2].set(1.0), units[:-1]], 0)
    return 2.0 * jnp.arctan2(_safe_norm(units - below), _safe_norm(units + below))


def capstan_tensions(base_tension, wraps, slip, mu):
    """(gaps, wires) tension [N] of each wire in each gap by the capstan law.

    Euler-Eytelwein at every eyelet the wire passes: `T_j = T_{j-1} exp(-slip mu beta)`,
    so `T_j = T_0 exp(-slip mu sum_{k<j} beta_k)`, with `T_0 = base_tension` (8,) the
    tension the pretension mechanism holds at the base, `wraps` (gaps, 8) from
    `wrap_angles`, `slip` (8,) +1 for a wire sliding towards the base (pulled: friction
    at the eyelets holds it back, its tension falls distally), -1 for one sliding out
    (released: its tension grows distally), 0 for one at rest (uniform tension, one of
    the states its stick band allows), and `mu` the wire-eyelet friction coefficient."""
    return base_tension * jnp.exp(-(slip * mu) * jnp.cumsum(wraps, 0))
