"""A flexible-shaft-driven rod robot with guide-tube friction and a rigid wrist (seed 001).

The shafts pull (their tension bends the flexible segments, as tendons of a
`TendonRobot`) and twist (their rotation drives the wrist through gears). This model
wraps a `TendonRobot` without changing it:

- the motor-side shaft forces go through the guide tubes' capstan law (`GuideTubes`) to
  the tensions the rod sees, inside the residual, so gradients with respect to the
  friction parameters come through the implicit function theorem like any other;
- the wrist's weight (at its centre of mass, which moves with the pitch and roll) and a
  payload held at the gripper frame form the rod's tip body: `tip_mass` and
  `tip_center_of_mass` of the rod are replaced per load case;
- the outputs add the delivered tensions, which shafts move, the wrist joints, the
  gripper frame and opening.

`HeldShaftRobot` is the same robot after its motors halt (section 4.1): the shafts keep
their displacement, elastic cables between where they are held and the robot.
"""

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from .._checks import runtime_check
from .._model import AbstractEquilibriumModel
from ._capstan import GuideTubes
from ._displacement import DisplacementControlledRobot, DisplacementLoads
from ._loads import RodLoads, RodOutputs
from ._robot import TendonRobot
from ._wrist import RigidWrist


class ShaftLoads(eqx.Module):
    """Actuation and loads of a `ShaftDrivenRobot`.

    - `shaft_forces`: `(shafts,)` shaft forces measured at the motors [N], >= 0.
    - `shaft_angles`: `(3,)` motor twists of the roll, gripper and pitch shafts [rad].
    - `tip_mass`: payload held at the gripper frame [kg], >= 0.
    - `releasing`: `(shafts,)` True where the motor is paying the shaft out (the
      releasing branch of the capstan law); default all pulling.
    """

    shaft_forces: Float[Array, " shafts"] = eqx.field(converter=jnp.asarray)
    shaft_angles: Float[Array, "3"] = eqx.field(default_factory=lambda: jnp.zeros(3), converter=jnp.asarray)
    tip_mass: Float[Array, ""] = eqx.field(default=0.0, converter=jnp.asarray)
    releasing: Bool[Array, " shafts"] | None = None


class ShaftRobotOutputs(eqx.Module):
    """Outputs of a `ShaftDrivenRobot` (SI units, base frame).

    - `rod`: the `RodOutputs` of the spine (its `tip_*` is the end of the flexible joint,
      DH frame 11).
    - `tensions` (shafts,): tensions delivered at the robot [N].
    - `moving` (shafts,): whether each shaft's motor force overcomes the static friction of
      its tube (False: no motion, zero tension) or the shaft is released.
    - `pitch`, `roll` [rad], `nut_travel` [m], `gripper_opening` [rad]: the wrist.
    - `gripper_frame` (4, 4): DH frame 15 in the base frame [m].
    """

    rod: RodOutputs
    tensions: Float[Array, " shafts"]
    moving: Bool[Array, " shafts"]
    pitch: Float[Array, ""]
    roll: Float[Array, ""]
    nut_travel: Float[Array, ""]
    gripper_opening: Float[Array, ""]
    gripper_frame: Float[Array, "4 4"]


class ShaftDrivenRobot(AbstractEquilibriumModel):
    """A `TendonRobot` driven through guide tubes, carrying a `RigidWrist` at its tip.

    **Arguments:**

    - `rod`: the spine and shafts as a `TendonRobot` (its own `tip_mass` is ignored: the
      tip body is the wrist plus the payload).
    - `tubes`: `GuideTubes` with one entry per shaft.
    - `wrist`: the `RigidWrist`.
    """

    rod: TendonRobot
    tubes: GuideTubes
    wrist: RigidWrist

    def for_batches(self) -> "ShaftDrivenRobot":
        """This model with its rod's form for batches (`TendonRobot.for_batches`)."""
        return dataclasses.replace(self, rod=self.rod.for_batches())

    def __check_init__(self):
        if self.tubes.num_shafts != self.rod.num_tendons:
            raise ValueError(
                f"ShaftDrivenRobot: {self.tubes.num_shafts} guide tubes for {self.rod.num_tendons} shafts."
            )

    @property
    def num_shafts(self) -> int:
        return self.rod.num_tendons

    # ---- the pieces -----------------------------------------------------------------------

    def _releasing(self, phi):
        if phi.releasing is None:
            return jnp.zeros(self.num_shafts, bool)
        return phi.releasing

    def tensions(self, phi: ShaftLoads):
        """Tensions delivered at the robot [N] (the capstan law per tube)."""
        return self.tubes.delivered_tension(phi.shaft_forces, self._releasing(phi))

    def tip_body(self, phi: ShaftLoads):
        """`(mass, centre of mass in frame 11)` of the wrist plus the payload."""
        pitch, roll, _ = self.wrist.joints(phi.shaft_angles)
        _, t15 = self.wrist.frames(pitch, roll)
        c_wrist = self.wrist.center_of_mass_in_tip(pitch, roll)
        c_load = t15[:3, 3]
        mass = self.wrist.mass + phi.tip_mass
        safe = jnp.where(mass > 0, mass, 1.0)
        com = (self.wrist.mass * c_wrist + phi.tip_mass * c_load) / safe
        return mass, jnp.where(mass > 0, com, c_wrist)

    def spine(self, phi: ShaftLoads) -> TendonRobot:
        """The rod with this load case's tip body."""
        mass, com = self.tip_body(phi)
        return eqx.tree_at(lambda r: (r.tip_mass, r.tip_center_of_mass), self.rod, (mass, com))

    def rod_loads(self, phi: ShaftLoads) -> RodLoads:
        dtype = jnp.result_type(phi.shaft_forces.dtype, float)
        return RodLoads(self.tensions(phi), jnp.zeros(3, dtype), jnp.zeros(3, dtype))

    # ---- the equilibrium-model interface ----------------------------------------------------

    def residual(self, v, phi):
        return self.spine(phi).residual(v, self.rod_loads(phi))

    def initial_guess(self, phi):
        return self.spine(phi).initial_guess(self.rod_loads(phi))

    def homotopy(self, phi, lam):
        # Continuation scales the motor forces and the payload; the wrist pose and the
        # pull/release branch stay (they change no load of the unloaded robot).
        return eqx.tree_at(lambda p: (p.shaft_forces, p.tip_mass), phi, (lam * phi.shaft_forces, lam * phi.tip_mass))

    def check_actuation(self, phi: ShaftLoads) -> ShaftLoads:
        n = self.num_shafts
        if phi.shaft_forces.shape != (n,):
            raise ValueError(f"ShaftLoads.shaft_forces must have shape ({n},), got {phi.shaft_forces.shape}.")
        if phi.shaft_angles.shape != (3,):
            raise ValueError(
                f"ShaftLoads.shaft_angles must have shape (3,) (roll, gripper, pitch shafts), "
                f"got {phi.shaft_angles.shape}."
            )
        if phi.tip_mass.shape != ():
            raise ValueError(f"ShaftLoads.tip_mass must be a scalar, got shape {phi.tip_mass.shape}.")
        if phi.releasing is not None and phi.releasing.shape != (n,):
            raise ValueError(f"ShaftLoads.releasing must have shape ({n},).")
        forces = runtime_check(
            phi.shaft_forces,
            ~jnp.all(jnp.isfinite(phi.shaft_forces)) | jnp.any(phi.shaft_forces < 0),
            "ShaftLoads.shaft_forces must be finite and >= 0: a shaft can pull, not push.",
        )
        tip_mass = runtime_check(
            phi.tip_mass,
            ~jnp.isfinite(phi.tip_mass) | (phi.tip_mass < 0),
            "ShaftLoads.tip_mass must be finite and >= 0.",
        )
        pitch, _, travel = self.wrist.joints(phi.shaft_angles)
        angles = runtime_check(
            phi.shaft_angles,
            (pitch < self.wrist.pitch_min) | (pitch > self.wrist.pitch_max),
            "ShaftLoads.shaft_angles: wrist pitch outside its range [-40, 45] deg.",
        )
        angles = runtime_check(
            angles,
            (travel < 0) | (travel > self.wrist.stroke),
            "ShaftLoads.shaft_angles: gripper command past closure (nut travel < 0) or past "
            "full opening (travel > z_max - z_min).",
        )
        return ShaftLoads(forces, angles, tip_mass, phi.releasing)

    def hold(self, phi: ShaftLoads, drive: ShaftRobotOutputs, v, stiffness, held=None):
        """The robot after its motors halt at the drive `phi`: `(HeldShaftRobot, guess)`.

        **Arguments:**

        - `phi`: the drive's `ShaftLoads` (the forces the controller stopped at).
        - `drive`: its outputs, `v`: its solution (`jc.solve(self, phi)`).
        - `stiffness`: `(shafts,)` or scalar cable stiffness `EA / l` [N/m] of a held shaft.
        - `held`: `(shafts,)` static booleans; default all shafts (every motor stands).

        **Returns:** the `HeldShaftRobot` (offsets `d_0 = delta_0 + tau_0 / k`, arrays
        computed from `drive`, so gradients pass through the drive solve) and the guess
        `v` for its solve, the drive state, which is its equilibrium at `phi`.
        """
        n = self.num_shafts
        held = (True,) * n if held is None else tuple(bool(h) for h in held)
        k = jnp.broadcast_to(jnp.asarray(stiffness, float), (n,))
        offset = drive.rod.tendon_displacements + drive.tensions / k
        model = HeldShaftRobot(self, k, offset, held)
        scale = model.cables(phi)[0]._force_scale
        guess = jnp.concatenate([v, drive.tensions[np.nonzero(np.asarray(held))[0]] / scale])
        return model, guess

    def outputs(self, v, phi):
        rod_out = self.spine(phi).outputs(v, self.rod_loads(phi))
        pitch, roll, travel = self.wrist.joints(phi.shaft_angles)
        t11 = jnp.eye(4, dtype=rod_out.tip_position.dtype)
        t11 = t11.at[:3, :3].set(rod_out.tip_rotation).at[:3, 3].set(rod_out.tip_position)
        grip = t11 @ self.wrist.gripper_transform(pitch, roll)
        releasing = self._releasing(phi)
        return ShaftRobotOutputs(
            rod=rod_out,
            tensions=self.tensions(phi),
            moving=self.tubes.moving(phi.shaft_forces) | releasing,
            pitch=pitch,
            roll=roll,
            nut_travel=travel,
            gripper_opening=self.wrist.opening_angle(travel),
            gripper_frame=grip,
        )


class HeldShaftOutputs(eqx.Module):
    """Outputs of a `HeldShaftRobot` (SI units, base frame).

    - `rod`: the `RodOutputs` of the spine.
    - `tensions` (shafts,): tensions delivered at the robot [N].
    - `stretch` (shafts,): elastic stretch of each held shaft from its hold point [m]
      (zero for the shafts left at their drive force).
    - `gripper_frame` (4, 4): DH frame 15 in the base frame [m].
    """

    rod: RodOutputs
    tensions: Float[Array, " shafts"]
    stretch: Float[Array, " shafts"]
    gripper_frame: Float[Array, "4 4"]


class HeldShaftRobot(AbstractEquilibriumModel):
    """A `ShaftDrivenRobot` whose motors have halted: the held shafts keep their
    displacement, not their force (seed 001, section 4.1: the controller stops each motor
    once its force sensor reads the threshold).

    Each held shaft is an elastic cable of stiffness `k = EA / l` [N/m] between the point
    where it is held and its termination, `l` its free length. Driven to the tension
    `tau_0` with the path shortening `delta_0` (`RodOutputs.tendon_displacements`), its
    zero offset is `d_0 = delta_0 + tau_0 / k`, so a later shape with shortening `delta`
    gives the tension `tau = k max(0, d_0 - delta)` (`DisplacementControlledRobot` with
    zero command and no friction; a shaft released to slack stays slack). At the drive
    state the two models coincide; under a payload the held shaft's tension changes by
    `-k r dtheta` for a bend `dtheta` of its segment, a rotational spring `k r^2` beside
    the segment's own `EI / L`.

    Build it with `ShaftDrivenRobot.hold`; its loads are the drive's `ShaftLoads` with the
    new payload (`tip_mass`); `shaft_forces` still set the tensions of the shafts that are
    not held. Solve from the drive solution (`hold` returns the guess) with
    `continuation_start=` the drive's loads, so that a failed direct solve ramps the
    payload from the drive state.

    **Arguments:**

    - `robot`: the `ShaftDrivenRobot`.
    - `stiffness`: `(shafts,)` cable stiffness k [N/m].
    - `offset`: `(shafts,)` zero offset d_0 [m].
    - `held`: `(shafts,)` static booleans, True for the shafts held at their displacement.
    """

    robot: ShaftDrivenRobot
    stiffness: Float[Array, " shafts"] = eqx.field(converter=jnp.asarray)
    offset: Float[Array, " shafts"] = eqx.field(converter=jnp.asarray)
    held: tuple[bool, ...] = eqx.field(static=True)

    def __check_init__(self):
        n = self.robot.num_shafts
        if len(self.held) != n or not any(self.held):
            raise ValueError(f"HeldShaftRobot.held must have {n} entries, at least one True; got {self.held}.")
        for name in ("stiffness", "offset"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"HeldShaftRobot.{name} must have shape ({n},), got {getattr(self, name).shape}.")

    def for_batches(self) -> "HeldShaftRobot":
        """This model with its rod's form for batches (`TendonRobot.for_batches`)."""
        return dataclasses.replace(self, robot=self.robot.for_batches())

    def cables(self, phi: ShaftLoads):
        """`(DisplacementControlledRobot, DisplacementLoads)` of this load case: the spine
        with its tip body, the held shafts at zero command, the others at their tensions."""
        n = self.robot.num_shafts
        model = DisplacementControlledRobot(
            self.robot.spine(phi), self.stiffness, self.offset, jnp.zeros(n), controlled=self.held
        )
        tau = self.robot.tensions(phi)
        return model, DisplacementLoads(jnp.zeros_like(tau), tensions=tau)

    def residual(self, v, phi):
        model, loads = self.cables(phi)
        return model.residual(v, loads)

    def initial_guess(self, phi):
        model, loads = self.cables(phi)
        return model.initial_guess(loads)

    def check_actuation(self, phi: ShaftLoads) -> ShaftLoads:
        return self.robot.check_actuation(phi)

    def homotopy(self, phi, lam):
        return self.robot.homotopy(phi, lam)

    def outputs(self, v, phi):
        model, loads = self.cables(phi)
        out = model.outputs(v, loads)
        pitch, roll, _ = self.robot.wrist.joints(phi.shaft_angles)
        t11 = jnp.eye(4, dtype=out.rod.tip_position.dtype)
        t11 = t11.at[:3, :3].set(out.rod.tip_rotation).at[:3, 3].set(out.rod.tip_position)
        return HeldShaftOutputs(
            out.rod, out.tensions, out.stretch, t11 @ self.robot.wrist.gripper_transform(pitch, roll)
        )
