"""Tendon-disk friction (seed 003, eqs. 19-27).

At the hole of disk `i` the tendon arrives along the chord `e_in` (from disk `i-1`) and
leaves along `e_out` (to disk `i+1`); it pulls the disk with

    f = T_out e_out - T_in e_in.

**Wrap angle.** Eq. 25 is garbled in the OCR. With the seed's unit vectors
`U_{i-1} = -e_in` (from the hole back to the previous hole, eq. 23) and
`U_{i+1} = e_out` (eq. 24), the angle between the two tendon chords is

    sigma = angle(U_{i-1}, U_{i+1}) = atan2(|e_in x e_out|, -e_in . e_out)     [deg]

which is 180 deg for a straight tendon and decreases as the tendon wraps round the hole.
(We evaluate it by `atan2` rather than `acos`, whose derivative is infinite at 180 deg.)
This reading agrees with the seed's bench (sigma varied over 30-85 deg between two
strands) and with its finding that friction barely changes the bending (Fig. 4): with
`mu = 0.689 exp(-0.027 sigma)` (eq. 22) the coefficient near 180 deg is about 0.005. The
other reading (sigma = deflection, 0 when straight) would give mu ~ 0.69, contradicting
both.

**Tension drop.** Coulomb friction with the normal force `N`, the component of `f` in the
disk plane (eq. 27, `n` the disk normal; `P = I - n n^T`):

    T_out = T_in - s mu |P f|,      s = +1 pulled, -1 released                   (eq. 26)

`N` depends on `T_out` itself. With `c = T_in P (e_out - e_in)`, `b = P e_out`,
`f_perp = c - s mu N b`, so `N^2 = |c - s mu N b|^2`, a quadratic in `N` whose
non-negative root is

    N = (-s mu c.b + sqrt(mu^2 (c.b)^2 + (1 - mu^2 |b|^2) |c|^2)) / (1 - mu^2 |b|^2).

The seed's eq. 27 uses the net force before the update; solving the implicit relation
exactly costs nothing more. `|.|` is not differentiable where `c = 0` (a straight tendon
exerts no normal force): we replace `|c|^2` by `|c|^2 + delta^2` and subtract the value
at `c = 0`, which keeps `N(c = 0) = 0` exactly and changes `N` by at most `delta`
(1e-12 N).
"""

import jax.numpy as jnp

_DELTA = 1e-12  # N


def _safe_norm(x):
    return jnp.sqrt(jnp.sum(x * x, axis=-1) + 1e-30)


def friction_coefficient(e_in, e_out, mu0, decay):
    """`(mu, sigma [deg])` at one hole for each tendon (`e_in`, `e_out`: `(tendons, 3)`
    unit chords), eqs. 22-25."""
    cross = _safe_norm(jnp.cross(e_in, e_out))
    sigma = jnp.degrees(jnp.arctan2(cross, -jnp.sum(e_in * e_out, axis=-1)))
    return mu0 * jnp.exp(-decay * sigma), sigma


def normal_force(t_in, e_in, e_out, n, mu, sign):
    """`|N|` [N] at a hole, solving the implicit Coulomb relation exactly (see module)."""
    P = jnp.eye(3, dtype=e_in.dtype) - jnp.outer(n, n)
    c = t_in[:, None] * ((e_out - e_in) @ P)
    b = e_out @ P
    cb = jnp.sum(c * b, axis=-1)
    q = 1.0 - (mu * mu) * jnp.sum(b * b, axis=-1)
    root = jnp.sqrt((mu * cb) ** 2 + q * (jnp.sum(c * c, axis=-1) + _DELTA**2))
    return (-sign * mu * cb + root) / q - _DELTA / jnp.sqrt(q)


def next_tension(t_in, e_in, e_out, n, mu, sign):
    """Tension in the next chord, eq. 26 (`sign` +1 pulled, -1 released)."""
    return t_in - sign * mu * normal_force(t_in, e_in, e_out, n, mu, sign)
