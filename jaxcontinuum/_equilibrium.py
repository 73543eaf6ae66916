"""Transitional: the names of the former equilibrium module, re-exported from where they
now live (`_model`, `_solution`, `_solver`, `_continuation`, `_adjoint`, `_solve`), for
the modules that still import them from here. It goes at the merge of issue 25, once
those imports point at the new modules (`has_*` become `supplies(model, name)`,
`batch_form(model)` becomes `model.for_batches()`).
"""

from ._adjoint import (  # noqa: F401
    _jvp_in_model_and_actuation,
    _rewrite,
    _solve_implicit,
    _solve_joint,
    _solve_joint_jvp,
    _solve_supplied,
    _solve_supplied_jvp,
)
from ._continuation import _interpolate, _primal, _Static  # noqa: F401
from ._model import AbstractEquilibriumModel, ForwardModeJacobian, supplies  # noqa: F401
from ._solution import _inf_norm, _residual_norm, default_tol, RESULTS, Solution  # noqa: F401
from ._solve import batch_solver, residual_jacobians, solve  # noqa: F401
from ._solver.broyden import _forward_difference_jacobian, _residuals_at, Broyden  # noqa: F401
from ._solver.newton import (  # noqa: F401
    _attempt,
    _dw_dv,
    _newton,
    _own_loop,
    _residual_fn,
    _runs_own_newton,
    default_solver,
)


def has_residual_jacobian(model) -> bool:
    return supplies(model, "residual_jacobian")


def has_residual_and_outputs(model) -> bool:
    return supplies(model, "residual_and_outputs")


def has_continuation_start(model) -> bool:
    return supplies(model, "continuation_start")


def batch_form(model):
    return model.for_batches()


def joint_residual_outputs(model, v, phi):
    return model.residual_and_outputs(v, phi)
