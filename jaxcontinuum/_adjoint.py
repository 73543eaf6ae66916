"""Gradients of a solve by the implicit function theorem: at a root of `w(v, x) = 0`,

    dv = -(dw/dv)^-1 (dw/dx) dx,

for tangents `dx` of the model's parameters and of the actuation; the solver's iterations
are never differentiated, and the guess and the continuation start carry no tangent (the
root does not depend on them). Three routes, chosen by `solve` from the model's hooks: the
supplied `residual_jacobian`, the joint `residual_and_outputs`, else forward mode of the
residual (what optimistix's implicit adjoint does).

A solve that did not converge returned no root, so the theorem says nothing there: its
tangents (forward mode) and cotangents (reverse mode) are NaN, never a finite number that
looks like a derivative. See `_unless_failed`.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import lineax as lx

from ._continuation import _primal
from ._model import supplies


def _unless_failed(converged, jac, rhs):
    """`-(dw/dv)^-1 rhs` where the solve converged, NaN where it did not.

    At a failed solve `dw/dv` may be singular or non-finite (a diverged iterate). So the
    system is replaced by the identity and its right-hand side by zeros there, and the
    NaN is put on both sides of the solve (`nan * keep(...)`), where the forward tangent
    leaves it and where the reverse cotangent does. On a converged solve each mask is the
    identity (a select and a product with 1), so tangents and cotangents are unchanged to
    the bit; at a converged solve with a singular `dw/dv` (a fold, where no derivative
    exists) they are not finite. The solve is LAPACK's LU (`jnp.linalg.solve`), which,
    unlike lineax's, adds no runtime check (a host callback) to the program in reverse
    mode, so that a gradient's program can be stored by a compilation cache.
    """
    nan = jnp.where(converged, 1.0, jnp.nan).astype(rhs.dtype)

    def keep(x):
        return jnp.where(converged, x, jnp.zeros((), x.dtype))

    jac = jnp.where(converged, jac, jnp.eye(jac.shape[0], dtype=jac.dtype))
    solved = jnp.linalg.solve(jac, keep(nan * rhs))
    return -(nan * keep(solved))


def _jvp_in_model_and_actuation(fn, inputs, t_inputs):
    """`jax.jvp` of `fn(model, phi)` along the tangents of the model's parameters and of
    the actuation in `t_inputs` (leaves without a tangent held fixed); the guess and the
    start carry no tangent (the root does not depend on them)."""
    model, phi, _, _ = inputs
    t_model, t_phi, _, _ = t_inputs
    none = jtu.tree_map(lambda t: t is None, (t_model, t_phi), is_leaf=lambda t: t is None)
    nondiff, diff = eqx.partition((model, phi), none, is_leaf=lambda t: t is None)
    return jax.jvp(lambda d: fn(*eqx.combine(d, nondiff)), (diff,), ((t_model, t_phi),))[1]


def _residual_at(v, args):
    model, phi = args
    return model.residual(v, phi)


# For models without `residual_and_outputs` (or with `residual_jacobian` as well): the
# implicit function theorem, `-(dw/dv)^-1 (dw/dx) dx`, with `dw/dx dx` by one JVP of the
# residual in the model's parameters and the actuation. `dw/dv` is the model's own
# `residual_jacobian` where it has one (forward mode would materialise it by one JVP per
# unknown, or through a supplied JVP an n^3 product with the identity); otherwise forward
# mode of the residual, materialised as optimistix's `ImplicitAdjoint(linear_solver=lx.LU())`
# materialises it (the same operations, so the same tangents to the bit). Written out so
# that a failed solve's tangent is NaN (`_unless_failed`) and not a lineax error in the
# backward pass.
@eqx.filter_custom_jvp
def _solve_implicit(inputs):
    model, phi, start, static = inputs
    return _primal((model, phi, start, static, None))


@_solve_implicit.def_jvp
def _solve_implicit_jvp(primals, tangents):
    (inputs,) = primals
    (t_inputs,) = tangents
    value, aux = _solve_implicit(inputs)
    model, phi, _, _ = inputs
    dw = _jvp_in_model_and_actuation(lambda m, p: m.residual(value, p), inputs, t_inputs)
    if supplies(model, "residual_jacobian"):
        jac = model.residual_jacobian(value, phi)
    else:
        jac = lx.JacobianLinearOperator(_residual_at, value, (model, phi)).as_matrix()
    t_value = _unless_failed(aux[0], jac, dw)
    return (value, aux), (t_value, jtu.tree_map(lambda _: None, aux))


# For models with `residual_and_outputs` (one evaluation giving `w` and `p`, e.g. one
# integration of a rod) and no `residual_jacobian`: the solve and its outputs under one
# tangent rule. With `(dw, dp) = d(w, p)/dx dx` by one JVP of the joint function in the
# parameters and the actuation, and `J = dw/dv`, `P = dp/dv` by forward mode at the root,
#
#     dv = -J^-1 dw,      dp_total = dp + P dv.
#
# Reverse mode transposes that rule: one reverse pass through the joint function, with
# the cotangent `(-J^-T (v_bar + P^T p_bar), p_bar)`, plus small matrix products. The
# plain path (`ImplicitAdjoint`, then `model.outputs` differentiated on its own) makes
# two reverse passes, one through the residual and one through the outputs; for a rod,
# each is a reverse integration that costs several forward ones.
@eqx.filter_custom_jvp
def _solve_joint(inputs):
    model, phi, start, static = inputs
    value, aux = _primal((model, phi, start, static, None))
    _, out = model.residual_and_outputs(value, phi)
    return value, aux, out


@_solve_joint.def_jvp
def _solve_joint_jvp(primals, tangents):
    (inputs,) = primals
    (t_inputs,) = tangents
    model, phi, start, static = inputs
    value, aux = _primal((model, phi, start, static, None))

    def joint_v(v):
        return model.residual_and_outputs(v, phi)

    # `J` and `P` by one batched JVP per unknown; the primal outputs come with them.
    eye = jnp.eye(value.shape[0], dtype=value.dtype)
    (_, out), (jac_t, p_t) = jax.vmap(lambda t: jax.jvp(joint_v, (value,), (t,)), out_axes=(None, 0))(eye)
    dw, dp = _jvp_in_model_and_actuation(lambda m, p: m.residual_and_outputs(value, p), inputs, t_inputs)
    # `jac_t[i]` is column i of `J` (the JVP along unknown i).
    t_value = _unless_failed(aux[0], jac_t.T, dw)
    t_out = jtu.tree_map(lambda d, pc: d + jnp.tensordot(t_value, pc, axes=(0, 0)), dp, p_t)
    return (value, aux, out), (t_value, jtu.tree_map(lambda _: None, aux), t_out)
