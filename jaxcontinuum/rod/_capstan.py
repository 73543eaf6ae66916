"""Guide-tube friction between a motor-side force sensor and the robot (seed 001, eq. 30).

A flexible shaft runs from the motor, through a curved guide tube, to the robot. The
force sensor measures the shaft force `F` at the motor; the robot receives the tension
`tau` at the tube exit. They differ by friction in the tube.

**Derivation (the capstan law with a static-friction offset).** On an element of shaft
wrapped over an angle `d theta` of the tube wall, the wall pushes with the normal force
`T d theta` and Coulomb friction `mu T d theta` opposes sliding, so along the direction
of motion the tension *drops*: `dT / d theta = -mu T`, hence over the wrap angle `phi`
the tension at the trailing (driven) end is `e^{-mu phi}` times that at the leading end
(Euler-Eytelwein). A tension-independent resistance `f_s` (the shaft's own bending
stiffness pressing it on the wall, seals, the gap of a 1 mm shaft in a 3 mm tube) adds a
constant offset, lumped at the motor end. Then:

- *pulling* (the motor draws the shaft in; friction opposes motion towards the motor):
  `F = f_s + tau e^{mu phi}`, i.e. `tau = (F - f_s) e^{-mu phi}` for `F > f_s`;
  for `F <= f_s` the shaft does not move and (starting slack) delivers nothing.
- *releasing* (the motor pays out and the robot's restoring force drags the shaft
  towards the robot; friction now opposes that motion, helping the motor):
  `tau = (F + f_s) e^{mu phi}`, i.e. `F = tau e^{-mu phi} - f_s` (0 if negative: the
  tube alone holds the robot and the shaft cannot push).

Between the two the shaft sticks: for a motor force `F` any delivered tension in
`[(F - f_s) e^{-mu phi}, (F + f_s) e^{mu phi}]` is in static equilibrium (hysteresis).

The OCR of the seed's eq. 30 reads `tau = tau_in + f_s e^{mu phi}`; this OCR drops minus
signs throughout (e.g. `K_SE 1` for `K_SE^-1`, "pitching angle of 40 deg" for -40 deg),
and the only reading of its tokens that is a friction law (delivered <= commanded) is the
pulling branch above, `tau = (tau_in - f_s) e^{-mu phi}`. It is also the form the seed's
calibration fits (a weight `tau` hung on the shaft, the motor force `tau_in` measured
while lifting it: a straight line of slope `e^{mu phi}` and intercept `f_s`).
"""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from .._checks import check_nonnegative


def _vector(x):
    return jnp.asarray(x, dtype=float)


class GuideTubes(eqx.Module):
    """The guide tubes of a set of flexible shafts, one capstan-with-offset law each.

    **Arguments:**

    - `static_friction`: `(shafts,)` force `f_s` needed to start the shaft moving [N].
    - `friction_coefficient`: `(shafts,)` Coulomb coefficient `mu` [-].
    - `wrap_angle`: `(shafts,)` angle `phi` over which the shaft is wrapped [rad]; only
      the product `mu phi` enters, so `mu` must be the coefficient fitted with this `phi`.
    """

    static_friction: Float[Array, " shafts"] = eqx.field(converter=_vector)
    friction_coefficient: Float[Array, " shafts"] = eqx.field(converter=_vector)
    wrap_angle: Float[Array, " shafts"] = eqx.field(converter=_vector)

    def __check_init__(self):
        shapes = {self.static_friction.shape, self.friction_coefficient.shape, self.wrap_angle.shape}
        if len(shapes) != 1 or self.static_friction.ndim != 1:
            raise ValueError(
                "GuideTubes.static_friction, friction_coefficient and wrap_angle must be "
                f"vectors of one length; got shapes {sorted(shapes)}."
            )
        check_nonnegative(
            "GuideTubes",
            static_friction=self.static_friction,
            friction_coefficient=self.friction_coefficient,
            wrap_angle=self.wrap_angle,
        )

    @property
    def num_shafts(self) -> int:
        return self.static_friction.shape[0]

    @property
    def gain(self) -> Float[Array, " shafts"]:
        """`e^{mu phi}`: the capstan amplification of each tube [-]."""
        return jnp.exp(self.friction_coefficient * self.wrap_angle)

    def moving(self, input_force: Float[Array, "... shafts"]) -> Bool[Array, "... shafts"]:
        """Whether a pulling motor force [N] overcomes the static friction (the shaft
        slides and delivers tension); False means no motion."""
        return input_force > self.static_friction

    def delivered_tension(
        self, input_force: Float[Array, "... shafts"], releasing: bool | Bool[Array, "... shafts"] = False
    ) -> Float[Array, "... shafts"]:
        """The tension at the robot [N] for the motor-side force `input_force` [N].

        Pulling: `max(0, (F - f_s) e^{-mu phi})` (0: the shaft does not move).
        Releasing: `(F + f_s) e^{mu phi}`.
        """
        pull = (input_force - self.static_friction) / self.gain
        # Smooth except at the threshold; max keeps a stuck shaft at exactly zero.
        pull = jnp.maximum(pull, 0.0)
        release = (input_force + self.static_friction) * self.gain
        return jnp.where(releasing, release, pull)

    def input_force(
        self, tension: Float[Array, "... shafts"], releasing: bool | Bool[Array, "... shafts"] = False
    ) -> Float[Array, "... shafts"]:
        """The motor-side force [N] that delivers `tension` [N] at the robot: the inverse
        of `delivered_tension` (for positive tensions when pulling).

        Pulling: `f_s + tau e^{mu phi}`. Releasing: `max(0, tau e^{-mu phi} - f_s)`.
        """
        pull = self.static_friction + tension * self.gain
        release = jnp.maximum(tension / self.gain - self.static_friction, 0.0)
        return jnp.where(releasing, release, pull)

    def stick_band(self, input_force):
        """`(low, high)`: the delivered tensions [N] that a motor force `F` [N] holds in
        static equilibrium (the shaft sticks in between): the pulling and releasing
        values."""
        return self.delivered_tension(input_force, False), self.delivered_tension(input_force, True)
