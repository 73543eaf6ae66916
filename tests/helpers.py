"""Shared test robots and checks. Robots are built once per session: each new robot
*structure* (segment count, disks, steps) compiles the solve anew (~10-30 s)."""

import functools
import sys
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxcontinuum as jc
from jaxcontinuum.rod import FlexibleSegment, RigidSegment, straight, TendonRobot

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


class Springs(jc.AbstractEquilibriumModel):
    """A toy model that compiles in a second: `k v + v^3 = f` per coordinate (one real
    root; v = 0 at f = 0), for tests of the solve and sweep machinery."""

    k: jax.Array

    def residual(self, v, phi):
        return (self.k * v + v**3 - phi) / (1.0 + jnp.abs(phi))

    def initial_guess(self, phi):
        return jnp.zeros_like(phi)

    def outputs(self, v, phi):
        return {"v": v, "energy": jnp.sum(0.5 * self.k * v**2 + 0.25 * v**4)}


def springs_root(f, k=2.0):
    """The real root of `v^3 + k v - f = 0` (Cardano; one real root since k > 0)."""
    d = np.sqrt((f / 2) ** 2 + (k / 3) ** 3)
    return np.cbrt(f / 2 + d) + np.cbrt(f / 2 - d)


# A steel wire: L = 0.2 m, r = 0.5 mm, E = 200 GPa (EI = 9.8175e-3 N m^2), G = E / 2.6.
STEEL = dict(length=0.2, youngs_modulus=200e9, shear_modulus=200e9 / 2.6, outer_radius=0.5e-3)


@functools.cache
def single_rod() -> TendonRobot:
    """One segment, one tendon at +y, 10 mm; 10 massless disks, averaged gravity."""
    seg = FlexibleSegment(**STEEL, routing=straight(10e-3, [np.pi / 2]), num_disks=10, steps_per_disk=4)
    return TendonRobot(segments=(seg,), termination=(0,), disk_gravity="averaged")


@functools.cache
def disk_rod() -> TendonRobot:
    """One segment with 10 discrete disks, for point-load gravity."""
    seg = FlexibleSegment(**STEEL, routing=straight(10e-3, [np.pi / 2]), num_disks=10, steps_per_disk=4)
    return TendonRobot(segments=(seg,), termination=(0,), disk_gravity="discrete")


@functools.cache
def hybrid_robot() -> TendonRobot:
    """Flexible - rigid - flexible, two tendons ending at each flexible segment,
    discrete disk masses, a tip body and gravity oblique to the backbone."""
    routing = straight(8e-3, [0.0, np.pi / 2, np.pi, 1.5 * np.pi])
    common = dict(youngs_modulus=60e9, shear_modulus=60e9 / 2.6, outer_radius=0.6e-3)
    seg1 = FlexibleSegment(length=0.1, routing=routing, num_disks=5, steps_per_disk=8, disk_mass=2e-3, **common)
    seg2 = FlexibleSegment(length=0.08, routing=routing, num_disks=4, steps_per_disk=8, disk_mass=1e-3, **common)
    rigid = RigidSegment(length=0.02, mass=5e-3, center_of_mass=[1e-3, 0.0, 0.012])
    return TendonRobot(
        segments=(seg1, rigid, seg2),
        termination=(0, 0, 2, 2),
        gravity=jnp.array([-9.81, 0.0, -2.0]),
        tip_mass=0.01,
        tip_center_of_mass=jnp.array([0.0, 2e-3, 5e-3]),
    )


@functools.cache
def rao() -> TendonRobot:
    return jc.presets.rao2021()


@functools.cache
def rao_rw_convention() -> TendonRobot:
    return jc.presets.rao2021(pass_through_loads=False)


def loads(tensions, tip_force=(0.0, 0.0, 0.0), tip_moment=(0.0, 0.0, 0.0)):
    return jc.RodLoads(
        jnp.asarray(tensions, dtype=float), jnp.asarray(tip_force, dtype=float), jnp.asarray(tip_moment, dtype=float)
    )


def scipy_baseline():
    sys.path.insert(0, str(BENCHMARKS))
    import scipy_baseline as sb

    return sb


def central_difference(f, x, h):
    """Central finite-difference Jacobian of `f` at the vector `x`."""
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


def tree_allclose(a, b, rtol=1e-8, atol=1e-10):
    la, lb = (
        jax.tree_util.tree_leaves(eqx.filter(a, eqx.is_array)),
        jax.tree_util.tree_leaves(eqx.filter(b, eqx.is_array)),
    )
    return len(la) == len(lb) and all(np.allclose(x, y, rtol=rtol, atol=atol) for x, y in zip(la, lb))


def global_imbalance(robot, sol, ld, extra_point_loads=()):
    """Sum of all external forces and moments (about the base) on rod + tendons + disks:
    base reaction of the backbone, actuator pulls on the tendons at the base, tip loads
    and point weights `(position, force)`. Both vanish at equilibrium."""
    o = sol.outputs
    t = np.asarray(ld.tensions)
    pull = t[:, None] * np.asarray(o.base_tendon_tangents)
    x0 = np.asarray(robot.segments[0].routing.offsets(0.0))
    # The base holds the backbone with -n(0) and the actuators pull each tendon with
    # -tau t(0) at its base hole; the tip load and the weights act on the robot.
    force = -np.asarray(o.base_force) - pull.sum(0) + np.asarray(ld.tip_force)
    moment = (
        -np.asarray(o.base_moment)
        - np.cross(x0, pull).sum(0)
        + np.asarray(ld.tip_moment)
        + np.cross(np.asarray(o.tip_position), np.asarray(ld.tip_force))
    )
    for x, f in extra_point_loads:
        force = force + f
        moment = moment + np.cross(x, f)
    return force, moment
