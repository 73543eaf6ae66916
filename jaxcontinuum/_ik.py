"""Resolved-rate inverse kinematics for any equilibrium model (seed 000, sec. 3.5).

With the actuation Jacobian `J = dp/dphi` of an output `p` at an equilibrium (implicit
function theorem, `actuation_jacobian`), a desired output change `dp` is met to first
order by

    dphi = J^+ dp + (I - J^+ J) dphi_N,      J^+ = J^T (J J^T)^-1       (eq. 21)

The null-space term uses the actuation redundancy to decrease a scalar potential
`Phi(outputs)` without moving `p` (to first order). The seed drives `Phi` to zero with one
Euler-Newton step, `Phi + (dPhi/dphi) dphi_N = 0` (eq. 22), whose minimum-norm solution is

    dphi_N = -Phi (dPhi/dphi)^T / |dPhi/dphi|^2                             (eq. 23)

(the OCR of eqs. 22-23 writes `phi` for both the potential and the motor angles). The
gradient `dPhi/dphi` is again an actuation Jacobian through the equilibrium, so any
differentiable potential of the model's outputs works.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.flatten_util
import jax.lax as lax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, PyTree

from ._jacobian import actuation_jacobian
from ._model import AbstractEquilibriumModel
from ._solution import Solution
from ._solve import solve


def _pinv(J, damping):
    """`J^T (J J^T + damping^2 I)^-1`; damping 0 is the seed's right inverse."""
    m = J.shape[0]
    return J.T @ jnp.linalg.solve(J @ J.T + damping**2 * jnp.eye(m, dtype=J.dtype), jnp.eye(m, dtype=J.dtype))


@eqx.filter_jit
def resolved_rate_step(
    model: AbstractEquilibriumModel,
    solution: Solution,
    phi: PyTree,
    dp: Float[Array, " m"],
    output: Callable[[PyTree], Float[Array, " m"]],
    potential: Callable[[PyTree], Float[Array, ""]] | None = None,
    *,
    null_gain: float = 1.0,
    max_null_step: float | None = None,
    damping: float = 0.0,
) -> PyTree:
    """One resolved-rate step (eq. 21): the actuation change that moves `output` by `dp`.

    **Arguments:**

    - `model`, `solution`, `phi`: an equilibrium `solution = solve(model, phi)`.
    - `dp`: the desired change of `output(solution.outputs)`, in its units.
    - `output`: maps the model's outputs to the controlled vector (e.g. the tip
      position, or position and tip axis), `m <= ` number of actuation entries.
    - `potential`: optional scalar `Phi(outputs)` to decrease in the null space of `J`
      (eqs. 22-23), e.g. `lambda o: o.tip_rotation[2, 2] ** 2` (the seed's `k_nz^2`).
    - `null_gain`: multiplies `dphi_N` (1: the seed's full Euler-Newton step).
    - `max_null_step`: clips the norm of `dphi_N` (the Newton step grows without bound
      where `dPhi/dphi` vanishes); `None` for no clipping.
    - `damping`: Levenberg-Marquardt damping of the pseudo-inverse (0: `J^T (J J^T)^-1`).

    **Returns:**

    `dphi`, in the form of `phi`.
    """
    flat, unravel = jax.flatten_util.ravel_pytree(phi)
    J = actuation_jacobian(model, solution, phi, output)
    Jp = _pinv(J, damping)
    dphi = Jp @ dp
    if potential is not None:
        value = potential(solution.outputs)
        grad = actuation_jacobian(model, solution, phi, lambda o: jnp.reshape(potential(o), (1,)))[0]
        step = -value * grad / jnp.maximum(grad @ grad, jnp.finfo(grad.dtype).tiny)  # eq. 23
        step = null_gain * step
        if max_null_step is not None:
            norm = jnp.linalg.norm(step)
            step = step * jnp.minimum(1.0, max_null_step / jnp.maximum(norm, jnp.finfo(grad.dtype).tiny))
        dphi = dphi + step - Jp @ (J @ step)  # (I - J^+ J) dphi_N
    return unravel(dphi.astype(flat.dtype))


class PathResult(eqx.Module):
    """The result of `track_path`; index 0 is the start, `k` the `k`th target.

    - `phi`: the actuation at every step (leading axis `steps + 1`).
    - `outputs`: the model's outputs at every step.
    - `position`: `output(outputs)` at every step.
    - `target`: the targets, `target[0]` the start.
    - `error`: `|position - target|` (Euclidean) at every step.
    - `converged`: whether each equilibrium solve converged.
    """

    phi: PyTree
    outputs: PyTree
    position: Float[Array, "steps m"]
    target: Float[Array, "steps m"]
    error: Float[Array, " steps"]
    converged: Bool[Array, " steps"]


@eqx.filter_jit
def track_path(
    model: AbstractEquilibriumModel,
    phi0: PyTree,
    targets: Float[Array, "steps m"],
    output: Callable[[PyTree], Float[Array, " m"]],
    potential: Callable[[PyTree], Float[Array, ""]] | None = None,
    *,
    guess: Float[Array, " n"] | None = None,
    null_gain: float = 1.0,
    max_null_step: float | None = None,
    damping: float = 0.0,
    max_steps: int = 32,
) -> PathResult:
    """Follow a sequence of output targets by resolved-rate steps (seed 000, sec. 4.2).

    Each step solves the equilibrium at the current actuation, warm-started from the
    previous solution (with continuation of the actuation from the previous point if the
    direct solve fails), and steps the actuation by `resolved_rate_step` towards the next
    target from the *reached* output (so errors do not accumulate). One solve and two
    Jacobians per step, in one compiled `lax.scan`.

    **Arguments:**

    - `model`, `phi0`: the model and the starting actuation.
    - `targets`: `(steps, m)` the outputs to reach, in order.
    - `output`, `potential`, `null_gain`, `max_null_step`, `damping`: as for
      `resolved_rate_step`.
    - `guess`: warm start of the first solve.
    - `max_steps`: Newton iterations per solve.

    **Returns:**

    A `PathResult` of `steps + 1` entries (the start, then one per target).
    """
    start = solve(model, phi0, guess=guess, max_steps=max_steps)
    p0 = output(start.outputs)

    def body(carry, target):
        phi, sol, p = carry
        dphi = resolved_rate_step(
            model,
            sol,
            phi,
            target - p,
            output,
            potential,
            null_gain=null_gain,
            max_null_step=max_null_step,
            damping=damping,
        )
        phi_prev, phi = phi, jax.tree_util.tree_map(lambda a, b: a + b, phi, dphi)
        # Should the direct solve from the previous equilibrium fail, continue the
        # actuation from there (the branch the path is on), not the load from zero.
        sol = solve(model, phi, guess=sol.value, continuation_start=phi_prev, max_steps=max_steps)
        p = output(sol.outputs)
        record = (phi, sol.outputs, p, sol.converged)
        return (phi, sol, p), record

    _, (phis, outs, ps, conv) = lax.scan(body, (phi0, start, p0), targets)

    def prepend(a, b):
        return jnp.concatenate([jnp.asarray(a)[None], b], 0)

    phis = jax.tree_util.tree_map(prepend, phi0, phis)
    outs = jax.tree_util.tree_map(prepend, start.outputs, outs)
    ps = prepend(p0, ps)
    tg = prepend(p0, targets)
    conv = prepend(start.converged, conv)
    return PathResult(
        phi=phis, outputs=outs, position=ps, target=tg, error=jnp.linalg.norm(ps - tg, axis=-1), converged=conv
    )


def line_targets(
    start: Float[Array, " m"], direction: Float[Array, " m"], distance: float, steps: int
) -> Float[Array, "steps m"]:
    """`steps` equally spaced targets from `start` (excluded) to `start + distance *
    direction / |direction|` (included): e.g. 50 steps of 1 mm over 50 mm."""
    d = jnp.asarray(direction, dtype=float)
    d = d / jnp.linalg.norm(d)
    s = distance * jnp.arange(1, steps + 1) / steps
    return jnp.asarray(start)[None] + s[:, None] * d[None]


__all__ = ["line_targets", "PathResult", "resolved_rate_step", "track_path"]
