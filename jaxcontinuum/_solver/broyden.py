"""Broyden's method (Newton with Jacobian reuse) and its forward-difference first Jacobian.

The iteration itself is `solve`'s own Newton loop (`_solver.newton._newton`), which
updates the Jacobian by Broyden's rank-one formula for this solver.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import lineax as lx
import optimistix as optx


class Broyden(eqx.Module):
    """Newton's method with Jacobian reuse, as a `solver` for `jaxcontinuum.solve`.

    The first step of each attempt uses the exact `dw/dv` (the model's
    `residual_jacobian`, by default forward mode; or forward differences, see
    `initial_jacobian`); later steps update it by Broyden's
    ("good") rank-one formula, `J += (dw - J dv) dv^T / (dv^T dv)`, which costs nothing
    next to a residual, where a new forward-mode Jacobian of an `n`-unknown model costs
    `n` JVPs. It converges superlinearly instead of quadratically, so it takes more, much
    cheaper, iterations.

    **Arguments:**

    - `atol`: stop at the first iterate whose residual meets `atol` in `norm`.
    - `refresh`: re-evaluate the exact Jacobian after a step that reduced the residual
      norm by less than this factor (default 0.5), or `None` never to. Under `vmap` a
      data-dependent refresh is evaluated for every element of the batch at every step
      (both branches of a batched `lax.cond` run), so for batched solves `None` is the
      fast choice: an element that stalls fails its attempt and goes on to load
      continuation, each of whose attempts starts from an exact Jacobian again.
    - `norm`: the norm of the stopping test (default the infinity norm).
    - `linear_solver`: the `lineax` solver of each step (default LU).
    - `initial_jacobian`: `"exact"` (default: the model's `residual_jacobian`) or
      `"forward_difference"`: one residual per unknown at steps
      `sqrt(eps) max(1, |v_j|)` (the unknowns are dimensionless), for a model without
      its own `residual_jacobian`. Broyden's updates start from an approximation anyway,
      and a difference quotient's relative error (~1e-8 in float64) is far below what
      they correct, while under `vmap` it costs `n` residuals where forward mode costs
      more, evaluated as one flat batch of `n` times the batch's size (see
      `_residuals_at`). Refreshes, where enabled, stay exact. The result codes and
      gradients do not depend on it.
    """

    atol: float
    refresh: float | None = 0.5
    norm: Callable = eqx.field(static=True, default=optx.max_norm)
    linear_solver: lx.AbstractLinearSolver = eqx.field(static=True, default=lx.LU())
    initial_jacobian: str = eqx.field(static=True, default="exact")

    def __check_init__(self):
        if self.initial_jacobian not in ("exact", "forward_difference"):
            raise ValueError(
                f"Broyden.initial_jacobian must be 'exact' or 'forward_difference', got {self.initial_jacobian!r}."
            )


def _forward_difference_jacobian(model, y, f, phi):
    """`dw/dv` at `y` (where the residual is `f`) by forward differences, one residual
    per unknown (vmapped over the columns)."""
    eps = jnp.finfo(y.dtype).eps
    h = jnp.sqrt(eps) * jnp.maximum(1.0, jnp.abs(y))
    # The step actually taken, after rounding of y + h.
    h = (y + h) - y
    cols = _residuals_at(model, phi, y[None, :] + jnp.diag(h))
    return ((cols - f[None, :]) / h[:, None]).T


def _residuals_at(model, phi, ys):
    """`model.residual(y, phi)` at each row `y` of `ys` `(k, n)`, as one batch of `k`.

    Under `vmap` over a batch of `B` problems (`solve_batch`'s vmapped solves), a `vmap`
    over the rows nested in it gives every operation of the residual two batch axes,
    `(B, k)`; XLA's CPU code for those is much slower than for one flat batch of `B k`.
    So the batching rule folds the rows into the outer batch: the inputs repeated `k`
    times, one `vmap` over all `B k`, the result unfolded; the same residuals, to the
    rounding of another vectorisation. Only Broyden's first Jacobian uses it, which is
    never differentiated (gradients come from the implicit function theorem);
    `jax.custom_batching.custom_vmap` has no reverse mode."""
    dynamic, static = eqx.partition((model, phi), eqx.is_array)

    def evaluate(dynamic, ys, axes=None):
        def one(d, y):
            m, p = eqx.combine(d, static)
            return m.residual(y, p)

        return jax.vmap(one, in_axes=(axes, 0))(dynamic, ys)

    @jax.custom_batching.custom_vmap
    def rows(dynamic, ys):
        return evaluate(dynamic, ys)

    @rows.def_vmap
    def _(axis_size, in_batched, dynamic, ys):
        dynamic_batched, ys_batched = in_batched
        k, n = ys.shape[-2:]
        if not ys_batched:
            ys = jnp.broadcast_to(ys, (axis_size, k, n))
        folded = jtu.tree_map(lambda x, b: jnp.repeat(x, k, axis=0) if b else x, dynamic, dynamic_batched)
        axes = jtu.tree_map(lambda b: 0 if b else None, dynamic_batched)
        out = evaluate(folded, ys.reshape(axis_size * k, n), axes)
        return out.reshape(axis_size, k, *out.shape[1:]), True

    return rows(dynamic, ys)
