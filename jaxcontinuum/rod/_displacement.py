"""Displacement-controlled (elastic, slack-able) tendons on a Cosserat rod robot.

A displacement-controlled tendon is an elastic cable of axial stiffness `k` [N/m] between
its actuator and its termination on the robot. The actuator pulls it in by `d` [m]
(positive = pulled); the robot's deformation shortens its path through the robot by
`delta` (the rod's `tendon_displacements`, reference minus deformed path length). Its
stretch is

    e = d + d0 - delta                                                            (1)

with `d0` the zero offset (the stretch at zero command on the straight robot, i.e. the
pretension `k d0` where `d0 > 0`). A cable cannot push, so its tension at the actuator is
`tau_a = k max(0, e)`: a released tendon goes *slack*. With the unknown tension `tau` that
the robot feels, this is the complementarity problem

    tau >= 0,   tau - g k e >= 0,   tau (tau - g k e) = 0                          (2)

(`g` the friction factor below), which we solve as the Fischer-Burmeister equation
`phi_FB(a, b) = a + b - sqrt(a^2 + b^2) = 0` with `a = tau`, `b = tau - g k e`. `phi_FB`
is zero exactly when `a, b >= 0` and `a b = 0`, i.e. `tau = max(0, g k e)`, and it is
smooth everywhere except at `a = b = 0` (a tendon exactly at the switch), so Newton
converges and the implicit function theorem gives gradients away from the switch. At the
solution `d phi_FB / d tau` is 1 (slack, `b > 0 = a`: then and taut alike: with `r = sqrt(a^2 + b^2)`, `d phi_FB / d tau =
2 - (a + b) / r = 1` whenever exactly one of `a, b` is zero), never 0, so the Jacobian
stays regular; `d phi_FB / d(g k e)` is -1 when taut and 0 when slack.

Friction hysteresis (direction-dependent transmission): between the actuator and the robot
the cable runs over guides. By the capstan law over a fixed wrap, the tension that reaches
the robot is the actuator's tension times `exp(-mu s)`, with `mu` the lumped friction
exponent (friction coefficient times wrap angle) and `s` the direction of the last motion:
`s = +1` while pulling (friction opposes the pull, less reaches the robot), `s = -1` while
releasing (friction holds the cable back, more tension stays in the robot), and `s` in
between for a smoothed or unknown direction (`s = 0`: no friction). So `g = exp(-mu s)`
in (2). `s` is a per-case input (`DisplacementLoads.direction`), computed from the
previous command (e.g. `jaxcontinuum.motion_direction`), so a pull and a release to the
same displacement give different shapes, as recordings of real robots do.

Friction inside the robot (optional `internal_friction`): the tendon also rubs at the
holes of the disks it passes, with a normal force proportional to its tension times the
angle it turns there, so by the same capstan law its tension falls by `exp(-mu_in s theta)`
over a bend of `theta` radians. Lumped at the segment ends, a tendon carries
`tau exp(-mu_in s Theta_j)` through flexible segment `j`, `Theta_j` the summed bend of the
segments before `j`; each drop loads the backbone at the segment's end as a partial
termination does. The outer friction `g` alone scales a tendon's tension equally along the
whole robot; this one makes a distal segment's tendons carry less (pulling) or more
(releasing) of it than the proximal ones, the more so the more the robot is bent.

Tension-controlled tendons (mask `controlled[i] = False`) take their tension from
`DisplacementLoads.tensions` directly, so one robot can mix both kinds.

Unknowns: the rod's 6 dimensionless base-wrench unknowns, then one unknown per
displacement-controlled tendon, `tau / f0` with `f0 = EI / L^2` of the rod (the rod's own
force scale of its unknowns).
"""

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._checks import check_values, runtime_check
from .._model import AbstractEquilibriumModel
from ._loads import RodLoads, RodOutputs
from ._robot import TendonRobot
from ._segment import FlexibleSegment


class DisplacementLoads(eqx.Module):
    """Actuation of a `DisplacementControlledRobot`.

    **Arguments:**

    - `displacements`: `(tendons,)` actuator displacement [m], positive = pulled in;
      entries of tension-controlled tendons are ignored.
    - `tensions`: `(tendons,)` [N] tensions of tension-controlled tendons (>= 0);
      entries of displacement-controlled tendons are ignored. Default zeros.
    - `direction`: `(tendons,)` in [-1, 1], direction of the last motion of each
      actuator (+1 pulling, -1 releasing, 0 none) for the friction law. Default zeros.
    - `tip_force` (3,) [N], `tip_moment` (3,) [N m]: external tip load, base frame.
    """

    displacements: Float[Array, " tendons"] = eqx.field(converter=jnp.asarray)
    tensions: Float[Array, " tendons"] | None = None
    direction: Float[Array, " tendons"] | None = None
    tip_force: Float[Array, "3"] = eqx.field(default_factory=lambda: jnp.zeros(3), converter=jnp.asarray)
    tip_moment: Float[Array, "3"] = eqx.field(default_factory=lambda: jnp.zeros(3), converter=jnp.asarray)

    def __post_init__(self):
        zeros = jnp.zeros_like(self.displacements)
        if self.tensions is None:
            self.tensions = zeros
        else:
            self.tensions = jnp.asarray(self.tensions)
        if self.direction is None:
            self.direction = zeros
        else:
            self.direction = jnp.asarray(self.direction)


class DisplacementOutputs(eqx.Module):
    """Outputs of a `DisplacementControlledRobot`: the rod's shape plus the tendons.

    - `rod`: the `RodOutputs` (tip frame, backbone, disks, tendon path lengths).
    - `tensions` (tendons,): tension of every tendon in the robot [N] (where it enters
      the robot at the base, with `internal_friction`).
    - `stretch` (tendons,): stretch `e` of eq. (1) [m] (zero for tension-controlled ones).
    """

    rod: RodOutputs
    tensions: Float[Array, " tendons"]
    stretch: Float[Array, " tendons"]

    @property
    def tip_position(self):
        return self.rod.tip_position

    @property
    def tip_rotation(self):
        return self.rod.tip_rotation

    @property
    def disk_frames(self):
        return self.rod.disk_frames

    @property
    def node_positions(self):
        return self.rod.node_positions


def _fischer_burmeister(a, b):
    """`a + b - sqrt(a^2 + b^2)`, with a finite derivative at `a = b = 0` (double where)."""
    sq = a * a + b * b
    positive = sq > 0
    root = jnp.where(positive, jnp.sqrt(jnp.where(positive, sq, 1.0)), 0.0)
    return a + b - root


class DisplacementControlledRobot(AbstractEquilibriumModel):
    """A `TendonRobot` whose tendons are driven by displacement through elastic cables
    that go slack when released (module docstring: eqs. 1-2), with direction-dependent
    capstan friction, optionally mixed with tension-controlled tendons.

    **Arguments:**

    - `robot`: the `TendonRobot` (geometry, stiffness, loads).
    - `stiffness`: `(tendons,)` axial stiffness k of each cable [N/m] (EA / free length).
    - `offset`: `(tendons,)` zero offset d0 [m]: stretch at zero command on the straight
      robot; `k d0` is the pretension if `d0 > 0`, a slack margin if `d0 < 0`.
    - `friction`: `(tendons,)` lumped capstan exponent mu [-] (friction coefficient x wrap
      angle); the robot sees `exp(-mu s)` times the actuator's tension.
    - `controlled`: `(tendons,)` static booleans, True for displacement-controlled tendons
      (default all).
    - `guess_iterations`: active-set passes of the small-deflection initial guess (static).
    - `internal_friction`: `(tendons,)` capstan coefficient mu_in [-] of friction inside the
      robot, or None (default: none). The tension a tendon carries through a flexible
      segment is then its tension at the robot's base times `exp(-mu_in s theta)`, `theta`
      [rad] the bend angle of the flexible segments before it, `s` its direction (see
      `TendonRobot.shoot`): pulling, less tension reaches the distal segments; releasing,
      more stays in them. Applies to tension-controlled tendons too.
    """

    robot: TendonRobot
    stiffness: Float[Array, " tendons"] = eqx.field(converter=jnp.asarray)
    offset: Float[Array, " tendons"] = eqx.field(converter=jnp.asarray)
    friction: Float[Array, " tendons"] = eqx.field(converter=jnp.asarray)
    controlled: tuple[bool, ...] | None = eqx.field(default=None, static=True)
    guess_iterations: int = eqx.field(default=3, static=True)
    internal_friction: Float[Array, " tendons"] | None = None

    def __post_init__(self):
        if self.internal_friction is not None:
            self.internal_friction = jnp.asarray(self.internal_friction)
        if self.controlled is None:
            self.controlled = (True,) * self.robot.num_tendons
        else:
            self.controlled = tuple(bool(c) for c in self.controlled)

    def for_batches(self) -> "DisplacementControlledRobot":
        """This model with its rod's form for batches (`TendonRobot.for_batches`)."""
        return dataclasses.replace(self, robot=self.robot.for_batches())

    def __check_init__(self):
        num = self.robot.num_tendons
        if len(self.controlled) != num:
            raise ValueError(
                f"DisplacementControlledRobot.controlled has {len(self.controlled)} entries for {num} tendons."
            )
        if not any(self.controlled):
            raise ValueError(
                "DisplacementControlledRobot.controlled has no displacement-controlled "
                "tendon; use the TendonRobot itself for tension control."
            )
        names = ("stiffness", "offset", "friction")
        if self.internal_friction is not None:
            names = names + ("internal_friction",)
        for name in names:
            if getattr(self, name).shape != (num,):
                raise ValueError(
                    f"DisplacementControlledRobot.{name} must have shape ({num},), got {getattr(self, name).shape}."
                )
        # Where traced (under vmap/grad), checked in check_actuation.
        check_values("DisplacementControlledRobot", "positive", lambda k: k > 0, stiffness=self.stiffness)

    # ---- structure ---------------------------------------------------------------------

    @property
    def num_tendons(self) -> int:
        return self.robot.num_tendons

    @property
    def _index(self) -> np.ndarray:
        return np.nonzero(np.asarray(self.controlled))[0]

    @property
    def _force_scale(self):
        seg = self.robot.segments[0]
        return seg.k_bt[0] / self.robot.length**2

    def _rod_loads(self, v, phi):
        tau = phi.tensions.at[self._index].set(v[6:] * self._force_scale)
        return RodLoads(tau, phi.tip_force, phi.tip_moment)

    def _gain(self, phi):
        return self.stiffness * jnp.exp(-self.friction * phi.direction)

    # ---- the equilibrium-model interface -----------------------------------------------

    def check_actuation(self, phi: DisplacementLoads) -> DisplacementLoads:
        num = self.num_tendons
        for name in ("displacements", "tensions", "direction"):
            if getattr(phi, name).shape != (num,):
                raise ValueError(
                    f"DisplacementLoads.{name} must have shape ({num},) for this robot, got {getattr(phi, name).shape}."
                )
        d = runtime_check(
            phi.displacements,
            ~jnp.all(jnp.isfinite(phi.displacements)),
            "DisplacementLoads.displacements must be finite.",
        )
        d = runtime_check(d, ~jnp.all(self.stiffness > 0), "DisplacementControlledRobot.stiffness must be > 0.")
        free = jnp.asarray(~np.asarray(self.controlled))
        tensions = runtime_check(
            phi.tensions,
            jnp.any(free & ~(phi.tensions >= 0)),
            "DisplacementLoads.tensions of tension-controlled tendons must be >= 0 and finite.",
        )
        direction = runtime_check(
            phi.direction,
            ~jnp.all(jnp.abs(phi.direction) <= 1),
            "DisplacementLoads.direction must lie in [-1, 1] (+1 pulling, -1 releasing).",
        )
        rod = self.robot.check_actuation(RodLoads(tensions, phi.tip_force, phi.tip_moment))
        return DisplacementLoads(d, rod.tensions, direction, rod.tip_force, rod.tip_moment)

    def initial_guess(self, phi):
        """Small-deflection estimate: on a straight rod in pure bending a tendon's path
        shortens by `delta_i = sum_j C_ij tau_j` with `C_ij = sum over the segments both
        cross of L_seg (r_i . r_j / EI + 1 / EA)` (each tension bends the rod where it
        runs with curvature `tau r / EI`, and compresses it by `tau / EA`). The linear
        complementarity problem `tau = max(0, g k (d + d0 - C tau))` is solved by a few
        active-set passes; the rod's own guess then balances those tensions."""
        robot = self.robot
        num = self.num_tendons
        dtype = jnp.result_type(float)
        c = jnp.zeros((num, num), dtype)
        for j, seg in enumerate(robot.segments):
            if not isinstance(seg, FlexibleSegment):
                continue
            act = robot.tendon_mask(j).astype(dtype)
            r = seg.routing.offsets(jnp.zeros((), dtype))[:, :2]
            both = act[:, None] * act[None, :]
            c = c + both * seg.length * (r @ r.T / seg.k_bt[0] + 1.0 / seg.k_se[2])
        c_all = c  # tension-controlled tendons shorten the others' paths too
        idx = self._index
        gk = self._gain(phi)[idx]
        c = c[np.ix_(idx, idx)]
        free = np.nonzero(~np.asarray(self.controlled))[0]
        e0 = phi.displacements[idx] + self.offset[idx]
        if free.size:
            e0 = e0 - c_all[np.ix_(idx, free)] @ phi.tensions[free]
        taut = e0 > 0
        tau = jnp.zeros_like(e0)
        eye = jnp.eye(idx.size, dtype=dtype)
        for _ in range(self.guess_iterations):
            m = taut.astype(dtype)
            # Rows of taut tendons: tau + g k C tau = g k e0; slack rows: tau = 0.
            a = eye + m[:, None] * gk[:, None] * c * m[None, :]
            tau = jnp.linalg.solve(a, m * gk * e0)
            stretch = e0 - c @ tau
            taut = (tau > 0) | (stretch > 0)
            tau = jnp.maximum(tau, 0.0)
        full = phi.tensions * jnp.asarray(~np.asarray(self.controlled), dtype)
        full = full.at[idx].set(tau)
        v_rod = robot.initial_guess(RodLoads(full, phi.tip_force, phi.tip_moment))
        return jnp.concatenate([v_rod, tau / self._force_scale])

    def _evaluate(self, v, phi):
        loads = self._rod_loads(v, phi)
        wrap = None
        if self.internal_friction is not None:
            wrap = self.internal_friction * phi.direction
        res_rod, out = self.robot.shoot(v[:6], loads, wrap_friction=wrap)
        idx = self._index
        stretch = phi.displacements + self.offset - out.tendon_displacements
        target = self._gain(phi)[idx] * stretch[idx]
        tau = loads.tensions[idx]
        res_t = _fischer_burmeister(tau, tau - target) / (self._force_scale + jnp.abs(target))
        return jnp.concatenate([res_rod, res_t]), out, loads.tensions, stretch

    def residual(self, v, phi):
        return self._evaluate(v, phi)[0]

    def outputs(self, v, phi):
        return self.residual_and_outputs(v, phi)[1]

    def residual_and_outputs(self, v, phi):
        # One integration gives both (the shared layer's one-reverse-pass gradients).
        w, out, tensions, stretch = self._evaluate(v, phi)
        mask = jnp.asarray(np.asarray(self.controlled), stretch.dtype)
        return w, DisplacementOutputs(out, tensions, stretch * mask)
