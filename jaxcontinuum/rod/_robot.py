"""A tendon-driven Cosserat rod robot as an equilibrium model, solved by shooting.

Unknowns `v`: the internal force and moment at the base, made dimensionless,
`(n(0) L^2 / EI, m(0) L / EI)` (EI and L of the first segment and the whole robot), so that
the unloaded robot is `v = 0` and every unknown is of order one. The residual is the
scaled tip balance after integrating from the base (`TendonRobot.shoot`; the integration
and the interface balances are in `_integrate.py`).
"""

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._checks import check_int, check_nonnegative, check_values, namespace, runtime_check
from .._model import AbstractEquilibriumModel
from ._chords import shoot_chords
from ._integrate import check_solver, RK4, scales, shoot_rod
from ._loads import RodLoads, RodOutputs
from ._segment import FlexibleSegment, RigidSegment

_E3 = (0.0, 0.0, 1.0)
# Newton steps per interface, at most: two reach rounding, and every one is unrolled in
# the traced program (a huge count would make tracing run for ever).
MAX_INTERFACE_ITERATIONS = 100


class TendonRobot(AbstractEquilibriumModel):
    """A tendon-driven continuum robot modelled as a Cosserat rod (Rucker & Webster 2011).

    **Arguments:**

    - `segments`: a tuple of `FlexibleSegment` and `RigidSegment`, base first; the first
      is flexible.
    - `termination`: for each tendon, the index in `segments` of the flexible segment at
      whose end it is fixed (static).
    - `gravity`: `(3,)` gravitational acceleration in the base frame [m/s^2].
    - `tip_mass` [kg], `tip_center_of_mass` (3,) [m, in the tip frame]: a rigid body at
      the tip (seed 001 eq. 24).
    - `disk_gravity`: `"discrete"` (disk weights as point loads, integrated piecewise) or
      `"averaged"` (smeared into the backbone's weight per length, seed 001 eq. 23).
    - `interface_iterations`: Newton steps on the balance at each interface (static; an
      integer in [0, `MAX_INTERFACE_ITERATIONS`] = [0, 100], each one unrolled).
    - `interface_derivative`: how the interfaces are differentiated (static):
      `"implicit"` (default), by the implicit function theorem at each interface's
      balance (one evaluation of the balance differentiated per interface, the cheaper
      program), or `"iterations"`, through every Newton step and the Jacobian inside it.
      The values are the same; the derivatives agree to the balance's rounding.
    - `pass_through_loads`: whether tendons passing an interface load it where their
      tangent turns (static; default True, which makes every solution satisfy global
      equilibrium). False is the convention of Rucker & Webster (2011) and of
      tdcr-modeling (only terminating tendons load an interface), whose solutions miss
      global equilibrium by `tau |t+ - t-|` per pass.
    - `solver`: any explicit Runge-Kutta method with a diffrax `tableau` (e.g.
      `diffrax.Tsit5()`) taking the fixed steps (static; default classical `RK4()`,
      which needs fewer stages per step than Tsit5). Implicit methods (e.g.
      `diffrax.Kvaerno5()`, a tableau with a nonzero diagonal) are refused.
    - `vector_field`: how the Rucker-Webster field is written (static): `"matrix"`
      (3 x 3 products, the fastest for one solve), `"components"` (explicit components,
      the fastest under `vmap`; see `rod_derivatives_components`), or `None` (default):
      the matrix form, except in batched solves (`solve_batch`, `sweep`, the command
      line), which take `for_batches()`, the component form. The forms agree to rounding.
    - `tendon_path`: how the tendons run (static): `"continuous"` (default), along the
      offset curve `p + R r(s)` of the backbone with distributed loads (Rucker & Webster
      2011), or `"chords"`, straight from each disk's hole to the next with point loads
      at the disks and none between them (the subsegment Cosserat rod of Rao et al. 2021;
      see `_chords.py`). With chords, `pass_through_loads=False` takes tdcr-modeling's
      convention (passing tendons push each disk in its plane only), `vector_field` has
      no effect (no tendon terms between disks), and `interface_iterations` (at least 1)
      are the Newton steps of each disk's balance.
    - `max_tension`: `(tendons,)` upper end of each tendon's tension range [N], used by
      workspace sampling; not a constraint of the equilibrium.
    """

    segments: tuple
    termination: tuple[int, ...] = eqx.field(static=True)
    gravity: Float[Array, "3"] = eqx.field(default_factory=lambda: jnp.zeros(3), converter=jnp.asarray)
    tip_mass: Float[Array, ""] = eqx.field(default=0.0, converter=jnp.asarray)
    tip_center_of_mass: Float[Array, "3"] = eqx.field(default_factory=lambda: jnp.zeros(3), converter=jnp.asarray)
    max_tension: Float[Array, " tendons"] | None = eqx.field(default=None)
    disk_gravity: str = eqx.field(default="discrete", static=True)
    solver: eqx.Module = eqx.field(default_factory=RK4, static=True)
    interface_iterations: int = eqx.field(default=2, static=True)
    interface_derivative: str = eqx.field(default="implicit", static=True)
    pass_through_loads: bool = eqx.field(default=True, static=True)
    vector_field: str | None = eqx.field(default=None, static=True)
    tendon_path: str = eqx.field(default="continuous", static=True)

    def __check_init__(self):
        segs = self.segments
        if not isinstance(segs, tuple) or len(segs) == 0:
            raise ValueError("TendonRobot.segments must be a non-empty tuple of segments.")
        if not isinstance(segs[0], FlexibleSegment):
            raise ValueError("TendonRobot.segments[0] must be a FlexibleSegment.")
        for j, seg in enumerate(segs):
            if not isinstance(seg, (FlexibleSegment, RigidSegment)):
                raise ValueError(
                    f"TendonRobot.segments[{j}] is a {type(seg).__name__}; expected FlexibleSegment or RigidSegment."
                )
        flex = [s for s in segs if isinstance(s, FlexibleSegment)]
        counts = {s.routing.num_tendons for s in flex}
        if len(counts) != 1:
            raise ValueError(
                "Every FlexibleSegment.routing must give offsets for all tendons of the "
                f"robot; got tendon counts {sorted(counts)}."
            )
        (num,) = counts
        if len(self.termination) != num:
            raise ValueError(f"TendonRobot.termination has {len(self.termination)} entries for {num} tendons.")
        for i, j in enumerate(self.termination):
            check_int("TendonRobot", f"termination[{i}]", j, 0, len(segs) - 1)
            if not (0 <= j < len(segs)) or not isinstance(segs[j], FlexibleSegment):
                raise ValueError(f"TendonRobot.termination[{i}] = {j} is not the index of a FlexibleSegment.")
        if self.vector_field not in (None, "matrix", "components"):
            raise ValueError(
                f"TendonRobot.vector_field must be None, 'matrix' or 'components', got {self.vector_field!r}."
            )
        if self.interface_derivative not in ("implicit", "iterations"):
            raise ValueError(
                "TendonRobot.interface_derivative must be 'implicit' or 'iterations', got "
                f"{self.interface_derivative!r}."
            )
        check_int("TendonRobot", "interface_iterations", self.interface_iterations, 0, MAX_INTERFACE_ITERATIONS)
        if not isinstance(self.pass_through_loads, bool):
            raise ValueError(f"TendonRobot.pass_through_loads must be True or False, got {self.pass_through_loads!r}.")
        check_solver("TendonRobot.solver", self.solver)
        if self.tendon_path not in ("continuous", "chords"):
            raise ValueError(f"TendonRobot.tendon_path must be 'continuous' or 'chords', got {self.tendon_path!r}.")
        if self.tendon_path == "chords" and self.interface_iterations < 1:
            raise ValueError(
                "TendonRobot.interface_iterations = 0 with tendon_path='chords': each disk's "
                "balance needs at least 1 Newton step (default 2)."
            )
        if self.disk_gravity not in ("discrete", "averaged"):
            raise ValueError(f"TendonRobot.disk_gravity must be 'discrete' or 'averaged', got {self.disk_gravity!r}.")
        if self.gravity.shape != (3,):
            raise ValueError(f"TendonRobot.gravity must have shape (3,), got {self.gravity.shape}.")
        if self.tip_center_of_mass.shape != (3,):
            raise ValueError("TendonRobot.tip_center_of_mass must have shape (3,).")
        check_nonnegative("TendonRobot", tip_mass=self.tip_mass)
        check_values(
            "TendonRobot", "finite", np.isfinite, gravity=self.gravity, tip_center_of_mass=self.tip_center_of_mass
        )
        if self.max_tension is not None:
            check_nonnegative("TendonRobot", max_tension=self.max_tension)

    def for_batches(self) -> "TendonRobot":
        """This robot with the vector field that is faster under `vmap` (the shared
        layer's hook for batched solves; same equations, results equal to rounding):
        the component form, unless `vector_field` was chosen explicitly."""
        if self.vector_field is not None:
            return self
        return dataclasses.replace(self, vector_field="components")

    # ---- structure -------------------------------------------------------------------

    @property
    def num_tendons(self) -> int:
        return self.segments[0].routing.num_tendons

    @property
    def num_disks(self) -> int:
        """Disks including the base disk."""
        return 1 + sum(s.num_disks for s in self.segments if isinstance(s, FlexibleSegment))

    @property
    def length(self):
        return sum(s.length for s in self.segments)

    def tendon_mask(self, j: int) -> Float[Array, " tendons"]:
        """`(tendons,)` 1.0 for each tendon present in `segments[j]` (one that ends there or
        further out), 0.0 for the others; `j` is a static index."""
        return jnp.array([float(j <= t) for t in self.termination])

    # ---- the equilibrium-model interface -----------------------------------------------

    def initial_guess(self, phi):
        """The base wrench that balances the loads on the *undeformed* robot: tendons
        along the backbone (n = F_tip - sum tau e3, m = M_tip + L e3 x F_tip -
        sum tau r_i x e3). Exact for one straight tendon without shear; the unloaded
        robot gives 0."""
        dtype = jnp.result_type(float)
        f_unknown, length, _ = scales(self, phi)
        e3 = jnp.asarray(_E3, dtype)
        r0 = self.segments[0].routing.offsets(jnp.zeros((), dtype))
        tau = phi.tensions
        n0 = phi.tip_force - jnp.sum(tau) * e3
        m0 = phi.tip_moment + jnp.cross(length * e3, phi.tip_force) - jnp.sum(tau[:, None] * jnp.cross(r0, e3), axis=0)
        return jnp.concatenate([n0 / f_unknown, m0 / (f_unknown * length)])

    def continuation_start(self, phi: RodLoads) -> RodLoads:
        """The same tendon tensions without the tip force and moment (the shared
        layer's hook for `solve(..., continuation_start="model")` and for
        `solve_batch`'s re-solves). Without gravity, distributed or tip-body loads and
        with straight routing, `initial_guess` solves it exactly; from that shape the tip
        load is added. On a robot with weight, where that guess is only approximate, it
        can cost more than it saves (see the docs' performance page)."""
        return RodLoads(phi.tensions, jnp.zeros_like(phi.tip_force), jnp.zeros_like(phi.tip_moment))

    def check_actuation(self, phi: RodLoads) -> RodLoads:
        num = self.num_tendons
        if phi.tensions.shape != (num,):
            raise ValueError(f"RodLoads.tensions must have shape ({num},) for this robot, got {phi.tensions.shape}.")
        for name in ("tip_force", "tip_moment"):
            if getattr(phi, name).shape != (3,):
                raise ValueError(f"RodLoads.{name} must have shape (3,), got {getattr(phi, name).shape}.")
        xp = namespace(phi.tensions, phi.tip_force, phi.tip_moment)
        tensions = runtime_check(
            phi.tensions, ~xp.all(xp.isfinite(phi.tensions)), "RodLoads.tensions must be finite.", phi.tensions
        )
        tensions = runtime_check(
            tensions,
            xp.any(xp.asarray(phi.tensions) < 0),
            "RodLoads.tensions must be >= 0: a tendon can pull, not push.",
            phi.tensions,
        )
        # Parameters may be traced (under grad or vmap over robots), or set without the
        # checks of construction (`eqx.tree_at`): check them here too, attached to the
        # tensions so that the check is part of the computation.
        for j, seg in enumerate(self.segments):
            if isinstance(seg, FlexibleSegment):
                fields = (seg.length, seg.youngs_modulus, seg.shear_modulus, seg.outer_radius, seg.inner_radius)
                L, E, G, ro, ri = (namespace(*fields).asarray(f) for f in fields)
                bad = ~((L > 0) & (E > 0) & (G > 0) & (ro > ri) & (ri >= 0))
            else:
                bad = ~(namespace(seg.length).asarray(seg.length) > 0)
            tensions = runtime_check(
                tensions,
                bad,
                f"TendonRobot.segments[{j}]: length, moduli and radii must be positive "
                "(and inner_radius < outer_radius).",
            )
        tip_force = runtime_check(
            phi.tip_force, ~xp.all(xp.isfinite(phi.tip_force)), "RodLoads.tip_force must be finite.", phi.tip_force
        )
        tip_moment = runtime_check(
            phi.tip_moment,
            ~xp.all(xp.isfinite(phi.tip_moment)),
            "RodLoads.tip_moment must be finite.",
            phi.tip_moment,
        )
        return RodLoads(tensions, tip_force, tip_moment)

    def residual(self, v, phi):
        tip, _ = self.shoot(v, phi, record=False)
        return tip

    def outputs(self, v, phi):
        _, out = self.shoot(v, phi)
        return out

    def residual_and_outputs(self, v, phi):
        # One integration gives both (the shared layer's one-reverse-pass gradients).
        return self.shoot(v, phi)

    def shoot(
        self,
        v: Float[Array, "6"],
        phi: RodLoads,
        *,
        record: bool = True,
        wrap_friction: Float[Array, " tendons"] | None = None,
    ) -> tuple[Float[Array, "6"], RodOutputs | None]:
        """Integrate the robot from a base wrench to its tip (one shooting pass).

        Integrates the Rucker-Webster system (Rucker & Webster 2011, eqs. 5-17; see
        `rod_derivatives`) through every flexible segment in fixed Runge-Kutta steps of
        `solver`, applying the point loads of tendons, disks, rigid segments and the tip
        body at every interface (module docstring of `_integrate.py`); with
        `tendon_path="chords"`, the rod without tendon terms from disk to disk, the
        tendons' chord loads at each disk (`_chords.py`).

        **Arguments:**

        - `v`: `(6,)` the dimensionless base wrench `(n(0) L^2 / EI, m(0) L / EI)` (the
          model's unknowns; EI of the first segment, L of the whole robot).
        - `phi`: the `RodLoads` (tendon tensions at the base [N], tip force [N] and
          moment [N m]).
        - `record`: whether to return the shape (`RodOutputs`) too; the residual alone
          skips the tendon path lengths (static).
        - `wrap_friction`: `(tendons,)` signed capstan exponents `c` per radian of bending
          inside the robot, or None. A tendon's tension in a flexible segment is then its
          tension at the base times `exp(-c theta)`, `theta` [rad] the bend angle of the
          flexible segments before it (the angle between the tangents at each one's ends,
          summed, smoothed at zero): the friction at the disks, lumped at each segment's
          end, where the tension drop loads the backbone as a partial termination does.
          `c > 0` while pulling (less tension reaches the distal segments), `c < 0` while
          releasing.

        **Returns:**

        `(residual (6,), outputs)`: the tip balance `(n(L+) - F_tip, m(L+) - M_tip)`
        divided by the force scale and by that times `L` (dimensionless; zero at an
        equilibrium), and the `RodOutputs` (or None when `record` is False).
        """
        if self.tendon_path == "chords":
            return shoot_chords(self, v, phi, record, wrap_friction)
        return shoot_rod(self, v, phi, record, wrap_friction)
