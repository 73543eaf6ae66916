"""A model placed in the measurement frame of a motion-capture system, with a marker on
its tip: the prediction `p = R(b) (tip + R_tip m) + t` of calibration (`_calibrate`, eq. 1).
Robot data (a preset's calibration description) builds on it without the fitting code.
"""

from collections.abc import Callable

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._lie import cosc_sq, hat, sinc_sq
from ._model import AbstractEquilibriumModel


def rotation_vector_to_matrix(b: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Rodrigues' formula `exp(hat(b)) = I + sinc(t) K + cosc(t) K^2`, `t = |b|^2`
    (smooth at `b = 0`)."""
    th2 = jnp.sum(b * b)
    k = hat(b)
    return jnp.eye(3, dtype=b.dtype) + sinc_sq(th2) * k + cosc_sq(th2) * (k @ k)


class MountedModel(eqx.Module):
    """A model placed in the measurement frame, with a marker on its tip (eq. 1).

    **Arguments:**

    - `model`: the `AbstractEquilibriumModel` (its outputs need `tip_position` and
      `tip_rotation`, or give `point`).
    - `base_rotation`: (3,) rotation vector of the robot's base in the measurement frame
      [rad].
    - `base_translation`: (3,) position of the base in the measurement frame [m].
    - `marker_offset`: (3,) marker position in the tip frame [m].
    - `point`: static `point(outputs) -> (position (3,), rotation (3, 3))` of the body
      carrying the marker (default: the tip frame).
    """

    model: AbstractEquilibriumModel
    base_rotation: Float[Array, "3"] = eqx.field(default_factory=lambda: np.zeros(3), converter=jnp.asarray)
    base_translation: Float[Array, "3"] = eqx.field(default_factory=lambda: np.zeros(3), converter=jnp.asarray)
    marker_offset: Float[Array, "3"] = eqx.field(default_factory=lambda: np.zeros(3), converter=jnp.asarray)
    point: Callable | None = eqx.field(default=None, static=True)

    def predict(self, outputs) -> Float[Array, "3"]:
        if self.point is None:
            p, R = outputs.tip_position, outputs.tip_rotation
        else:
            p, R = self.point(outputs)
        Rb = rotation_vector_to_matrix(self.base_rotation)
        return Rb @ (p + R @ self.marker_offset) + self.base_translation
