"""The actuation Jacobian of any equilibrium model, by the implicit function theorem.

At an equilibrium `w(v, phi) = 0` the outputs `p(v, phi)` vary with the actuation as

    J = dp/dphi - dp/dv (dw/dv)^-1 dw/dphi        (seed 000, eqs. 15-20)

which needs only derivatives of the residual and the outputs at the solution, never of
the solver.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
from jaxtyping import Array, Float, PyTree

from ._equilibrium import (
    AbstractEquilibriumModel,
    has_residual_and_outputs,
    has_residual_jacobian,
    residual_jacobians,
    Solution,
)


@eqx.filter_jit
def actuation_jacobian(
    model: AbstractEquilibriumModel,
    solution: Solution,
    phi: PyTree,
    output: Callable[[PyTree], Float[Array, " m"]],
) -> Float[Array, "m k"]:
    """The Jacobian of `output(model.outputs(v, phi))` with respect to the actuation.

    **Arguments:**

    - `model`, `phi`: the model and actuation that `solution` solves.
    - `solution`: a converged `Solution` of `solve(model, phi)`.
    - `output`: maps the model's outputs to a vector, e.g. `lambda o: o.tip_position`.

    **Returns:**

    The `(m, k)` matrix `J = dp/dphi - dp/dv (dw/dv)^-1 dw/dphi`, with `phi` flattened in
    the order of `jax.flatten_util.ravel_pytree` (for a pytree with a single array leaf,
    its own order).
    """
    v = jax.lax.stop_gradient(solution.value)
    flat, unravel = jax.flatten_util.ravel_pytree(phi)

    if has_residual_and_outputs(model) and not has_residual_jacobian(model):
        # One forward-mode pass through the joint evaluation gives all four blocks.
        def both(v, f):
            w, out = model.residual_and_outputs(v, unravel(f))
            return w, output(out)

        (dw_dv, dw_dphi), (dp_dv, dp_dphi) = jax.jacfwd(both, argnums=(0, 1))(v, flat)
    else:

        def p(v, f):
            return output(model.outputs(v, unravel(f)))

        dp_dv, dp_dphi = jax.jacfwd(p, argnums=(0, 1))(v, flat)
        dw_dv, dw_dphi = residual_jacobians(model, v, phi)
    return dp_dphi - dp_dv @ jnp.linalg.solve(dw_dv, dw_dphi)
