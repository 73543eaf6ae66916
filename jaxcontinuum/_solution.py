"""What a solve returns: the result codes, the `Solution`, and the residual tolerance.

A solution is `successful` only when the model's dimensionless residual is below `tol`
at the returned point, whatever the solver said.
"""

import equinox as eqx
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, Bool, Float, Int, PyTree


class RESULTS(optx.RESULTS):  # pyright: ignore
    """Result codes of `jaxcontinuum.solve`; `RESULTS[code]` gives the message."""

    continuation_failed = (
        "The equilibrium solve did not converge, neither directly nor by load "
        "continuation. Try a closer `guess` (e.g. the solution of a nearby actuation), "
        "more `max_steps` or `max_continuation_steps`, or check that the loads are "
        "physically attainable (e.g. a tendon robot bent past a full circle)."
    )


class Solution(eqx.Module):
    """An equilibrium.

    **Attributes:**

    - `value`: the unknowns `v` at equilibrium (model specific; for the rod, the
      dimensionless base wrench).
    - `outputs`: the model's outputs at `value`, or `None` if not requested.
    - `result`: a `RESULTS` code; `RESULTS[sol.result]` is its message.
    - `residual`: the infinity norm of the dimensionless residual at `value`.
    - `num_steps`: solver iterations spent, over all attempts.
    - `num_continuation_steps`: accepted continuation steps (0 if the direct solve
      converged).
    """

    value: Float[Array, "*batch n"]
    outputs: PyTree
    result: RESULTS
    residual: Float[Array, "*batch"]
    num_steps: Int[Array, "*batch"]
    num_continuation_steps: Int[Array, "*batch"]

    @property
    def converged(self) -> Bool[Array, "*batch"]:
        return self.result == RESULTS.successful


def default_tol(dtype) -> float:
    """Residual tolerance used when none is given: 1e-9 in float64, 1e-4 in float32."""
    return 1e-9 if jnp.dtype(dtype) == jnp.float64 else 1e-4


def _inf_norm(f):
    """The infinity norm of a residual, `inf` where it is not finite."""
    return jnp.where(jnp.all(jnp.isfinite(f)), jnp.max(jnp.abs(f)), jnp.inf)


def _residual_norm(model, v, phi):
    from ._model import residual_of

    return _inf_norm(residual_of(model, v, phi))
