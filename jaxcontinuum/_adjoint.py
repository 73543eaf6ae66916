"""Gradients of a solve by the implicit function theorem: at a root of `w(v, x) = 0`,

    dv = -(dw/dv)^-1 (dw/dx) dx,

for tangents `dx` of the model's parameters and of the actuation; the solver's iterations
are never differentiated, and the guess and the continuation start carry no tangent (the
root does not depend on them). Three routes, chosen by `solve` from the model's hooks: the
supplied `residual_jacobian`, the joint `residual_and_outputs`, else optimistix's
implicit adjoint.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import lineax as lx
import optimistix as optx

from ._continuation import _primal


def _rewrite(value, _, inputs):
    model, phi, _, _, _ = inputs
    return model.residual(value, phi)


def _solve_implicit(inputs):
    """`_primal` with optimistix's implicit adjoint (`dw/dv` by forward mode of the
    residual), for models that supply neither of the two hooks below."""
    return optx.ImplicitAdjoint(linear_solver=lx.LU()).apply(_primal, _rewrite, inputs, frozenset())


def _jvp_in_model_and_actuation(fn, inputs, t_inputs):
    """`jax.jvp` of `fn(model, phi)` along the tangents of the model's parameters and of
    the actuation in `t_inputs` (leaves without a tangent held fixed); the guess and the
    start carry no tangent (the root does not depend on them)."""
    model, phi, _, _ = inputs
    t_model, t_phi, _, _ = t_inputs
    none = jtu.tree_map(lambda t: t is None, (t_model, t_phi), is_leaf=lambda t: t is None)
    nondiff, diff = eqx.partition((model, phi), none, is_leaf=lambda t: t is None)
    return jax.jvp(lambda d: fn(*eqx.combine(d, nondiff)), (diff,), ((t_model, t_phi),))[1]


# For models with `residual_jacobian`: the implicit function theorem with the supplied
# `dw/dv`. `optx.ImplicitAdjoint` would materialise `dw/dv` by `jacfwd` of the rewrite
# (one JVP per unknown, or, through a supplied JVP, an n^3 product with the identity),
# so this one rule is written out: the same tangent, `-(dw/dv)^-1 (dw/dx) dx`, with
# `dw/dx dx` by one JVP of the residual in the model's parameters and the actuation
# (the guess has no tangent: the root does not depend on it).
@eqx.filter_custom_jvp
def _solve_supplied(inputs):
    model, phi, start, static = inputs
    return _primal((model, phi, start, static, None))


@_solve_supplied.def_jvp
def _solve_supplied_jvp(primals, tangents):
    (inputs,) = primals
    (t_inputs,) = tangents
    value, aux = _solve_supplied(inputs)
    model, phi, _, _ = inputs
    dw = _jvp_in_model_and_actuation(lambda m, p: m.residual(value, p), inputs, t_inputs)
    jac = lx.MatrixLinearOperator(model.residual_jacobian(value, phi))
    t_value = -lx.linear_solve(jac, dw, lx.LU()).value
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
    t_value = -lx.linear_solve(lx.MatrixLinearOperator(jac_t.T), dw, lx.LU()).value
    t_out = jtu.tree_map(lambda d, pc: d + jnp.tensordot(t_value, pc, axes=(0, 0)), dp, p_t)
    return (value, aux, out), (t_value, jtu.tree_map(lambda _: None, aux), t_out)
