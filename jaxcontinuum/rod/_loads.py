"""What a tendon-driven rod robot takes (`RodLoads`) and gives (`RodOutputs`)."""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float


class RodLoads(eqx.Module):
    """Actuation and external loads of a rod robot.

    **Arguments:**

    - `tensions`: `(tendons,)` tendon tensions [N], positive pulling, >= 0.
    - `tip_force`: `(3,)` force at the tip [N], base frame, fixed direction.
    - `tip_moment`: `(3,)` moment at the tip [N m], base frame.
    """

    tensions: Float[Array, " tendons"] = eqx.field(converter=jnp.asarray)
    tip_force: Float[Array, "3"] = eqx.field(default_factory=lambda: jnp.zeros(3), converter=jnp.asarray)
    tip_moment: Float[Array, "3"] = eqx.field(default_factory=lambda: jnp.zeros(3), converter=jnp.asarray)


class RodOutputs(eqx.Module):
    """The shape of a rod robot at equilibrium (SI units, base frame).

    - `tip_position` (3,), `tip_rotation` (3, 3): the tip frame (after rigid segments).
    - `node_arclength` (nodes,): reference arc length of each backbone node [m].
    - `node_positions` (nodes, 3), `node_rotations` (nodes, 3, 3): the backbone at the
      integration grid (base first; every fixed step of every segment, and the ends of
      rigid segments).
    - `disk_frames` (disks, 4, 4): homogeneous frames of the base disk and of every disk.
    - `tendon_lengths` (tendons,): deformed path length of each tendon from the base to
      its termination [m]; `tendon_displacements`: reference minus deformed length
      (positive = pulled in).
    - `base_force`, `base_moment` (3,): internal force and moment of the backbone at the
      base [N, N m].
    - `base_tendon_tangents` (tendons, 3): unit tangents of the tendons leaving the base.
    """

    tip_position: Float[Array, "3"]
    tip_rotation: Float[Array, "3 3"]
    node_arclength: Float[Array, " nodes"]
    node_positions: Float[Array, "nodes 3"]
    node_rotations: Float[Array, "nodes 3 3"]
    disk_frames: Float[Array, "disks 4 4"]
    tendon_lengths: Float[Array, " tendons"]
    tendon_displacements: Float[Array, " tendons"]
    base_force: Float[Array, "3"]
    base_moment: Float[Array, "3"]
    base_tendon_tangents: Float[Array, "tendons 3"]
