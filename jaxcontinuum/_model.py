"""The model interface: every model is a root-finding problem `w(v, phi; theta) = 0`.

A model is an `eqx.Module` whose array fields are its physical parameters `theta`. It
supplies a *dimensionless* residual (forces divided by a force scale, moments by a moment
scale, chosen by the model from its loads and stiffness), the initial guess for the zero
load, and its outputs. Every optional hook is declared here with its generic default, so a
model overrides it by name; a method whose name is a near miss of a hook is an error at
class definition instead of a hook that is silently never called.
"""

import abc
import difflib
import inspect

import equinox as eqx
import jax
import jax.tree_util as jtu
from jaxtyping import Array, Float, PyTree

# The optional hooks, in the order of the class docstring.
HOOKS = (
    "homotopy",
    "check_actuation",
    "residual_jacobian",
    "residual_and_outputs",
    "continuation_start",
    "for_batches",
)
# A public method whose name is this close to a hook's (difflib's ratio) is taken for a
# misspelt hook: `residual_jacobain`, `for_batch`, `continuation_starts`.
_NEAR_MISS = 0.8


def _near_miss(name: str) -> str | None:
    """The hook that `name` misspells, or `None`. Private names and names that extend
    a hook (`residual_jacobian_banded`) are not taken for one."""
    if name.startswith("_") or name in HOOKS:
        return None
    if any(name.startswith(hook + "_") for hook in HOOKS):
        return None
    match = difflib.get_close_matches(name, HOOKS, n=1, cutoff=_NEAR_MISS)
    return match[0] if match else None


def _is_method(value) -> bool:
    return inspect.isfunction(value) or isinstance(value, (staticmethod, classmethod, property))


class AbstractEquilibriumModel(eqx.Module):
    """A model of the form `w(v, phi; theta) = 0` with outputs `p(v, phi; theta)`.

    Subclasses hold their parameters `theta` as array fields and implement:

    - `residual(v, phi)`: the dimensionless equilibrium residual, same size as `v`;
    - `initial_guess(phi)`: the unknowns of the unloaded robot (the start of continuation);
    - `outputs(v, phi)`: any pytree of outputs (tip pose, node frames, ...).

    They may override the optional hooks below, each with a generic default; the shared
    layer takes a cheaper path only where a model supplies its own (`supplies(model,
    name)`). A method whose name is a near miss of a hook's (`for_batch`) raises a
    `TypeError` when the class is defined.

    - `homotopy(phi, lam)`: the load at continuation parameter `lam` in [0, 1].
    - `check_actuation(phi)`: validation of the actuation, returning `phi`.
    - `residual_jacobian(v, phi)`: the `(n, n)` matrix `dw/dv`.
    - `residual_and_outputs(v, phi)`: `(residual(v, phi), outputs(v, phi))`.
    - `continuation_start(phi)`: an actuation near `phi` at which `initial_guess` is an
      equilibrium.
    - `for_batches()`: the same model in the form that is faster under `vmap`.
    """

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        # Mixins ahead of the base in the MRO are checked too; the base's own names not.
        base = set(AbstractEquilibriumModel.__mro__)
        for klass in cls.__mro__:
            if klass in base:
                continue
            for name, value in vars(klass).items():
                hook = _near_miss(name) if _is_method(value) else None
                if hook is not None:
                    raise TypeError(
                        f"{cls.__name__} defines {name!r}, which is close to the hook "
                        f"{hook!r} of AbstractEquilibriumModel but is not it, so the "
                        f"shared layer would never call it. Rename it to {hook!r}, or "
                        "give it a name that is not a near miss of a hook (a private "
                        "'_' name, or one that extends the hook's name with '_...')."
                    )

    @abc.abstractmethod
    def residual(self, v: Float[Array, " n"], phi: PyTree) -> Float[Array, " n"]:
        raise NotImplementedError

    @abc.abstractmethod
    def initial_guess(self, phi: PyTree) -> Float[Array, " n"]:
        raise NotImplementedError

    @abc.abstractmethod
    def outputs(self, v: Float[Array, " n"], phi: PyTree) -> PyTree:
        raise NotImplementedError

    def homotopy(self, phi: PyTree, lam: Float[Array, ""]) -> PyTree:
        """The load at continuation parameter `lam` in [0, 1]; default: every array leaf
        of `phi` times `lam`."""
        return jtu.tree_map(lambda x: lam * x, phi)

    def check_actuation(self, phi: PyTree) -> PyTree:
        """Validation of the actuation (`eqx.error_if`, `ValueError`), returning `phi`;
        default: none."""
        return phi

    def residual_jacobian(self, v: Float[Array, " n"], phi: PyTree) -> Float[Array, "n n"]:
        """The `(n, n)` matrix `dw/dv` (dimensionless, the scaling of `residual`); default:
        forward mode, `jax.jacfwd(residual)`.

        Override it only where it is cheaper than forward mode and exact (hand-derived,
        or assembled from a banded or block structure): then `solve`'s Newton iteration
        (the default solver, or any `optx.Newton` with Cauchy termination) and `Broyden`
        use it, so do the implicit-function-theorem tangents of `solve` and
        `residual_jacobians` (hence `actuation_jacobian`, IK, trajectories). Result codes,
        continuation, `max_steps` and tolerances are unchanged; other solvers
        (Levenberg-Marquardt, ...) run through optimistix. Check it against
        `jax.jacfwd(residual)` in a test.
        """
        return jax.jacfwd(self.residual)(v, phi)

    def residual_and_outputs(self, v: Float[Array, " n"], phi: PyTree) -> tuple[Float[Array, " n"], PyTree]:
        """`(residual(v, phi), outputs(v, phi))`; default: the two methods.

        Override it where one evaluation gives both (a rod integrates once for both). Then
        (where `residual_jacobian` is not overridden) `solve` differentiates the solve and
        its outputs under one tangent rule, so that reverse mode makes one reverse pass
        through it instead of one through `residual` and one through `outputs`; every
        output leaf must then be floating point. It must agree with the two methods.
        """
        return self.residual(v, phi), self.outputs(v, phi)

    def continuation_start(self, phi: PyTree) -> PyTree:
        """An actuation near `phi` at which `initial_guess` is an equilibrium, or close to
        one; default: the unloaded state `homotopy(phi, 0)`, where it is one by definition.

        Override it with a closer start (the rod: the same tendon tensions without the tip
        force and moment, where the guess is exact without gravity) for
        `solve(..., continuation_start="model")`: `phi` is then solved from that guess,
        continuing along the actuation from there where the direct solve fails.
        `solve_batch` re-solves the failures of its direct pass this way before it tries
        the load continuation from the unloaded state. Without an override, that
        continuation is the load continuation `solve` makes anyway, so
        `continuation_start="model"` asks for an override.
        """
        return self.homotopy(phi, 0.0)

    def for_batches(self) -> "AbstractEquilibriumModel":
        """The same model in the form that is faster under `vmap` (same equations, results
        equal to rounding), which `solve_batch`, `sweep` and the command line's batched
        solves use; default: the model itself. The Cosserat rod writes its vector field
        with explicit components there (`TendonRobot.vector_field`)."""
        return self


def supplies(model, hook: str) -> bool:
    """Whether `model` overrides the optional `hook` (one of `HOOKS`) rather than
    inheriting `AbstractEquilibriumModel`'s default."""
    if hook not in HOOKS:
        raise ValueError(f"supplies: hook must be one of {HOOKS}, got {hook!r}.")
    own = getattr(type(model), hook, None)
    return callable(own) and own is not getattr(AbstractEquilibriumModel, hook)


class ForwardModeJacobian(AbstractEquilibriumModel):
    """`model` with its `residual_jacobian` and `residual_and_outputs` hooks hidden:
    `solve` then takes the default path (forward-mode `dw/dv` in Newton and in the
    implicit-function gradients, outputs differentiated on their own). For checking
    or timing a hook against the path that needs none. It forwards the residual, the
    guess, the outputs, `homotopy` and `check_actuation`; the optional hooks
    `continuation_start` and `for_batches` are not forwarded either.
    """

    model: AbstractEquilibriumModel

    def residual(self, v, phi):
        return self.model.residual(v, phi)

    def initial_guess(self, phi):
        return self.model.initial_guess(phi)

    def outputs(self, v, phi):
        return self.model.outputs(v, phi)

    def homotopy(self, phi, lam):
        return self.model.homotopy(phi, lam)

    def check_actuation(self, phi):
        return self.model.check_actuation(phi)


# ---- the model's functions as programs of their own ------------------------------------
# A solve evaluates the residual in several places (at the guess, in each Newton step, in
# the continuation, in the derivatives); called through these jitted functions, each is
# traced once per solve's trace (a cached jaxpr, one function in the lowered module)
# instead of once per place. XLA inlines them, so the compiled program is the same.
_residual_program = eqx.filter_jit(lambda model, v, phi: model.residual(v, phi))
_jacobian_program = eqx.filter_jit(lambda model, v, phi: model.residual_jacobian(v, phi))


def residual_of(model, v, phi):
    """`model.residual(v, phi)`, traced once per shape (see above)."""
    return _residual_program(model, v, phi)


def jacobian_of(model, v, phi):
    """`model.residual_jacobian(v, phi)`, traced once per shape (see above)."""
    return _jacobian_program(model, v, phi)
