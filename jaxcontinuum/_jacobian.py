"""Jacobians of any equilibrium model's outputs, by the implicit function theorem.

At an equilibrium `w(v, x) = 0` the outputs `p(v, x)` vary with any argument `x` of the
residual and the outputs (actuation, loads, physical parameters, a mounting) as

    dp/dx = dp/dx|_v - dp/dv (dw/dv)^-1 dw/dx        (seed 000, eqs. 15-20)

which needs only derivatives of the residual and the outputs at the solution, never of
the solver. `equilibrium_jacobian` is that route for any `x`; `actuation_jacobian` is
its case `x = phi`.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, PyTree

from ._model import AbstractEquilibriumModel, supplies
from ._solution import Solution


def equilibrium_jacobian(
    build: Callable[[Float[Array, " k"]], tuple],
    v: Float[Array, " n"],
    x: Float[Array, " k"],
    output: Callable[[PyTree, Float[Array, " k"]], Float[Array, " m"]],
    *,
    valid: Bool[Array, ""] | None = None,
) -> Float[Array, "m k"]:
    """`d output / dx` at the solved equilibrium `v`, by the implicit function theorem.

    **Arguments:**

    - `build`: `x -> (model, phi)`, the model and actuation as functions of `x` (e.g.
      `lambda x: (model, unravel(x))` for the actuation, or `eqx.tree_at` for a
      parameter).
    - `v`: the equilibrium unknowns, solved at `build(x)` (not differentiated).
    - `x`: the flat argument.
    - `output`: `(outputs, x) -> (m,)`, the differentiated output.
    - `valid`: optional flag; where `False` (e.g. a failed solve under `vmap`), `dw/dv`
      is replaced by the identity so that the solve stays finite, and the result is 0.

    **Returns:** the `(m, k)` matrix `dp/dx|_v - dp/dv (dw/dv)^-1 dw/dx`. Where the model
    has `residual_and_outputs` (and no `residual_jacobian`), one forward-mode pass
    through it gives all four blocks; else `dw/dv` comes from `residual_jacobian` where
    the model has one, and the rest by forward mode through `residual` and `outputs`.
    """
    v = jax.lax.stop_gradient(v)
    model0, phi0 = build(x)
    if supplies(model0, "residual_and_outputs") and not supplies(model0, "residual_jacobian"):

        def both(v, x):
            model, phi = build(x)
            w, out = model.residual_and_outputs(v, phi)
            return w, output(out, x)

        (dw_dv, dw_dx), (dp_dv, dp_dx) = jax.jacfwd(both, argnums=(0, 1))(v, x)
    else:

        def p(v, x):
            model, phi = build(x)
            return output(model.outputs(v, phi), x)

        def w(x):
            model, phi = build(x)
            return model.residual(v, phi)

        dp_dv, dp_dx = jax.jacfwd(p, argnums=(0, 1))(v, x)
        if supplies(model0, "residual_jacobian"):
            dw_dv = model0.residual_jacobian(v, phi0)
        else:
            dw_dv = jax.jacfwd(model0.residual, argnums=0)(v, phi0)
        dw_dx = jax.jacfwd(w)(x)
    if valid is not None:
        dw_dv = jnp.where(valid, dw_dv, jnp.eye(dw_dv.shape[0], dtype=dw_dv.dtype))
    jac = dp_dx - dp_dv @ jnp.linalg.solve(dw_dv, dw_dx)
    return jac if valid is None else jnp.where(valid, jac, 0.0)


@eqx.filter_jit
def actuation_jacobian(
    model: AbstractEquilibriumModel,
    solution: Solution | Float[Array, " n"],
    phi: PyTree,
    output: Callable[[PyTree], Float[Array, " m"]],
    *,
    actuation: Callable[[PyTree], PyTree] | None = None,
) -> Float[Array, "m k"]:
    """The Jacobian of `output(model.outputs(v, phi))` with respect to the actuation.

    **Arguments:**

    - `model`, `phi`: the model and actuation that `solution` solves.
    - `solution`: a converged `Solution` of `solve(model, phi)`, or its unknowns `v`.
    - `output`: maps the model's outputs to a vector, e.g. `lambda o: o.tip_position`.
    - `actuation`: optional map from `phi` to the model's actuation (e.g. one key of a
      load case to the model's loads); the Jacobian is then with respect to the
      argument of that map, and `solution` solves `actuation(phi)`. Works under `vmap`.

    **Returns:**

    The `(m, k)` matrix `J = dp/dphi - dp/dv (dw/dv)^-1 dw/dphi`, with `phi` flattened in
    the order of `jax.flatten_util.ravel_pytree` (for a pytree with a single array leaf,
    its own order).
    """
    v = solution.value if isinstance(solution, Solution) else solution
    flat, unravel = jax.flatten_util.ravel_pytree(phi)
    to_phi = unravel if actuation is None else (lambda f: actuation(unravel(f)))
    return equilibrium_jacobian(lambda f: (model, to_phi(f)), v, flat, lambda out, _: output(out))


__all__ = ["actuation_jacobian", "equilibrium_jacobian"]
