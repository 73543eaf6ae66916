"""Tendon routing: the body-frame offset `r(s)` of every tendon from the backbone.

A routing is a differentiable function of the local arc length `s` of a segment; the
Rucker-Webster loads need `r`, `r'` and `r''`, which we take by forward-mode autodiff of
`offsets`, so any smooth user function works (`CustomRouting`).
"""

import abc
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, PyTree


class AbstractRouting(eqx.Module):
    """Tendon offsets in the body frame as a function of local arc length."""

    @abc.abstractmethod
    def offsets(self, s: Float[Array, ""]) -> Float[Array, "tendons 3"]:
        raise NotImplementedError

    @property
    @abc.abstractmethod
    def num_tendons(self) -> int:
        raise NotImplementedError

    def derivatives(self, s):
        """`(r, r', r'')` at `s`, each of shape `(tendons, 3)`."""

        def first(s):
            return jax.jvp(self.offsets, (s,), (jnp.ones_like(s),))

        (r, dr), (_, ddr) = jax.jvp(first, (s,), (jnp.ones_like(s),))
        return r, dr, ddr


class StraightRouting(AbstractRouting):
    """Tendons parallel to the backbone at fixed offsets.

    **Arguments:**

    - `offsets_`: `(tendons, 3)` body-frame offsets [m]; the z component must be zero.
    """

    offsets_: Float[Array, "tendons 3"] = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        if self.offsets_.ndim != 2 or self.offsets_.shape[-1] != 3:
            raise ValueError(f"StraightRouting offsets must have shape (tendons, 3), got {self.offsets_.shape}.")

    @property
    def num_tendons(self):
        return self.offsets_.shape[0]

    def offsets(self, s):
        return self.offsets_

    def derivatives(self, s):
        # Constant offsets: skip autodiff, the derivatives are exactly zero.
        zero = jnp.zeros_like(self.offsets_)
        return self.offsets_, zero, zero


def straight(radius, angles) -> StraightRouting:
    """Straight routing at one pitch radius [m] and the given angles [rad] about z
    (angle 0 on the body x axis, pi/2 on y)."""
    angles = jnp.asarray(angles, dtype=float)
    radius = jnp.broadcast_to(jnp.asarray(radius, dtype=float), angles.shape)
    offsets = jnp.stack([radius * jnp.cos(angles), radius * jnp.sin(angles), jnp.zeros_like(angles)], -1)
    return StraightRouting(offsets)


class HelicalRouting(AbstractRouting):
    """Tendons wound helically about the backbone: angle `phase + twist_rate * s`.

    **Arguments:**

    - `radius`: `(tendons,)` pitch radii [m].
    - `phase`: `(tendons,)` angles at `s = 0` [rad].
    - `twist_rate`: `(tendons,)` angular rate of the helix [rad/m].
    """

    radius: Float[Array, " tendons"] = eqx.field(converter=jnp.asarray)
    phase: Float[Array, " tendons"] = eqx.field(converter=jnp.asarray)
    twist_rate: Float[Array, " tendons"] = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        if not (self.radius.shape == self.phase.shape == self.twist_rate.shape):
            raise ValueError("HelicalRouting radius, phase and twist_rate must have equal shapes.")

    @property
    def num_tendons(self):
        return self.radius.shape[0]

    def offsets(self, s):
        a = self.phase + self.twist_rate * s
        return jnp.stack([self.radius * jnp.cos(a), self.radius * jnp.sin(a), jnp.zeros_like(a)], -1)


class CustomRouting(AbstractRouting):
    """Any differentiable routing `fn(s, params) -> (tendons, 3)`.

    **Arguments:**

    - `fn`: a function of local arc length [m] and `params`, returning offsets [m].
    - `params`: a pytree of arrays (differentiable parameters of the routing).
    - `tendons`: the number of tendons `fn` returns.
    """

    fn: Callable = eqx.field(static=True)
    params: PyTree
    tendons: int = eqx.field(static=True)

    @property
    def num_tendons(self):
        return self.tendons

    def offsets(self, s):
        return self.fn(s, self.params)
