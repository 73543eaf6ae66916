"""Shared TakoBot test robots and compiled functions (each robot *structure* compiles
the solve once per session, ~10 s on two loaded cores)."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import jaxcontinuum as jc
from jaxcontinuum.presets import takobot

REV = 2 * np.pi
# Small robots (2 + 2 units) keep compilation short; every code path is the one of n = 7.
SLIDING = takobot(units=(2, 2))
FIXED = takobot(sliding=False, units=(2, 2))
TWIST = takobot(units=(2, 2), twisting=True, twist_stiffness=0.5)
BOUNDARY = takobot(units=(2, 2), fixed_boundary=True)


@eqx.filter_jit
def _solve_from(model, phi, guess):
    return jc.solve(model, phi, guess=guess)


def solve(model, phi, guess=None):
    """One compiled solve per robot structure, whether or not a guess is given."""
    phi = jnp.asarray(phi, dtype=float)
    return _solve_from(model, phi, model.initial_guess(phi) if guess is None else guess)


def tip_position(outputs):
    return outputs.tip_position


def tip_pose(outputs):
    """Tip position [m] and tip axis k_n (the tip disc's z axis)."""
    return jnp.concatenate([outputs.tip_position, outputs.tip_rotation[:, 2]])


def k_nz_squared(outputs):
    """The seed's null-space potential (sec. 3.5): the squared z component of the tip
    axis."""
    return outputs.tip_rotation[2, 2] ** 2


def wire_tension_spread(outputs):
    """A user potential: the squared spread of the wire tensions [N^2]."""
    t = outputs.wire_tensions
    return jnp.sum((t - jnp.mean(t)) ** 2)
