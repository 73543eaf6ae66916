"""Segments of a rod robot: flexible Cosserat segments and rigid segments between them."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._checks import check_int, check_nonnegative, check_positive, check_values, concrete
from ._routing import AbstractRouting

# Moduli below this are refused: no material is that soft (silicone rubbers are about
# 1e4 Pa), and a modulus near the smallest floats makes the stiffnesses underflow to 0.
MIN_MODULUS = 1.0  # Pa
# Fixed integration steps of one segment, at most: the recorded backbone holds every step.
MAX_STEPS = 1_000_000


def _scalar(x):
    return jnp.asarray(x, dtype=float)


class FlexibleSegment(eqx.Module):
    """A Cosserat rod segment: a shearable, extensible backbone with disks (eyelets).

    **Arguments:**

    - `length`: reference arc length [m].
    - `youngs_modulus`: E [Pa], at least `MIN_MODULUS` (1 Pa).
    - `shear_modulus`: G [Pa] (for an isotropic material E / (2 (1 + nu))), at least 1 Pa.
    - `outer_radius`, `inner_radius`: backbone cross-section radii [m]; `inner_radius = 0`
      for a solid rod. Stiffnesses: K_se = diag(GA, GA, EA), K_bt = diag(EI, EI, 2GI).
    - `routing`: offsets of *all* tendons of the robot in this segment's body frame
      (tendons that ended before this segment are ignored).
    - `density`: backbone density [kg/m^3] (distributed weight rho A g).
    - `disk_mass`: mass of each disk [kg]; disks sit at the ends of `num_disks` equal
      intervals, the last one at the segment end.
    - `precurvature`: body-frame curvature u* of the unloaded segment [1/m].
    - `num_disks`: number of disks (static). Also the number of pieces between which
      discrete disk weights are applied.
    - `steps_per_disk`: fixed integration steps per disk interval (static); the backbone
      nodes of the outputs are these steps. Both are integers >= 1, with at most
      `MAX_STEPS` (10^6) steps per segment.
    - `disk_radius`: outer radius of the disks [m], or None; tendon offsets must lie
      inside it.
    """

    length: Float[Array, ""] = eqx.field(converter=_scalar)
    youngs_modulus: Float[Array, ""] = eqx.field(converter=_scalar)
    shear_modulus: Float[Array, ""] = eqx.field(converter=_scalar)
    outer_radius: Float[Array, ""] = eqx.field(converter=_scalar)
    routing: AbstractRouting
    inner_radius: Float[Array, ""] = eqx.field(default=0.0, converter=_scalar)
    density: Float[Array, ""] = eqx.field(default=0.0, converter=_scalar)
    disk_mass: Float[Array, ""] = eqx.field(default=0.0, converter=_scalar)
    precurvature: Float[Array, "3"] = eqx.field(default_factory=lambda: jnp.zeros(3), converter=jnp.asarray)
    num_disks: int = eqx.field(default=1, static=True)
    steps_per_disk: int = eqx.field(default=5, static=True)
    disk_radius: Float[Array, ""] | None = eqx.field(default=None)

    def __check_init__(self):
        check_positive("FlexibleSegment", length=self.length, outer_radius=self.outer_radius)
        check_values(
            "FlexibleSegment",
            f"positive (at least {MIN_MODULUS:g} Pa) and finite",
            lambda v: np.isfinite(v) & (v >= MIN_MODULUS),
            youngs_modulus=self.youngs_modulus,
            shear_modulus=self.shear_modulus,
        )
        check_nonnegative(
            "FlexibleSegment",
            inner_radius=self.inner_radius,
            density=self.density,
            disk_mass=self.disk_mass,
        )
        inner, outer = concrete(self.inner_radius), concrete(self.outer_radius)
        if inner is not None and outer is not None and inner >= outer:
            raise ValueError(f"FlexibleSegment.inner_radius ({inner}) must be below outer_radius ({outer}).")
        offsets = getattr(self.routing, "offsets_", None)
        if self.disk_radius is not None and offsets is not None:
            radius, off = concrete(self.disk_radius), concrete(offsets)
            if radius is not None and off is not None:
                reach = np.linalg.norm(off[:, :2], axis=-1)
                if np.any(reach > radius):
                    raise ValueError(
                        f"FlexibleSegment routing offsets reach {reach.max():.6g} m, beyond "
                        f"disk_radius = {radius:.6g} m (tendons {np.nonzero(reach > radius)[0].tolist()})."
                    )
        if self.disk_radius is not None:
            check_positive("FlexibleSegment", disk_radius=self.disk_radius)
        check_values("FlexibleSegment", "finite", np.isfinite, precurvature=self.precurvature)
        self._check_stiffness()
        check_int("FlexibleSegment", "num_disks", self.num_disks, 1, MAX_STEPS)
        check_int("FlexibleSegment", "steps_per_disk", self.steps_per_disk, 1, MAX_STEPS)
        if self.num_disks * self.steps_per_disk > MAX_STEPS:
            raise ValueError(
                f"FlexibleSegment: num_disks * steps_per_disk = {self.num_disks * self.steps_per_disk} "
                f"integration steps; at most {MAX_STEPS} per segment."
            )
        if self.precurvature.shape != (3,):
            raise ValueError(f"FlexibleSegment.precurvature must have shape (3,), got {self.precurvature.shape}.")

    def _check_stiffness(self):
        """The stiffnesses and the solver's force scale EI / L^2 must be normal floats:
        tiny radii (or a tiny length) make them underflow, and the unknowns divide by them."""
        values = [concrete(x) for x in (self.length, self.youngs_modulus, self.shear_modulus)]
        values += [concrete(self.outer_radius), concrete(self.inner_radius)]
        if any(v is None for v in values):
            return
        length, e, g, outer, inner = values
        dtype = np.result_type(*values)
        with np.errstate(all="ignore"):
            area = np.pi * (outer**2 - inner**2)
            second = 0.25 * np.pi * (outer**4 - inner**4)
            stiff = {"E A": e * area, "G A": g * area, "E I": e * second, "E I / length^2": e * second / length**2}
        tiny = np.finfo(dtype).tiny if np.issubdtype(dtype, np.floating) else np.finfo(float).tiny
        for name, v in stiff.items():
            if not (np.isfinite(v) and v >= tiny):
                raise ValueError(
                    f"FlexibleSegment: {name} = {float(v):.6g} is not a normal positive number "
                    f"(length {float(length):.6g} m, outer_radius {float(outer):.6g} m, "
                    f"youngs_modulus {float(e):.6g} Pa): the segment is too thin or too soft."
                )

    @property
    def area(self):
        return jnp.pi * (self.outer_radius**2 - self.inner_radius**2)

    @property
    def second_moment(self):
        return 0.25 * jnp.pi * (self.outer_radius**4 - self.inner_radius**4)

    @property
    def k_se(self) -> Float[Array, "3"]:
        """Diagonal of the shear/extension stiffness [N]."""
        ga = self.shear_modulus * self.area
        return jnp.stack([ga, ga, self.youngs_modulus * self.area])

    @property
    def k_bt(self) -> Float[Array, "3"]:
        """Diagonal of the bending/torsion stiffness [N m^2]."""
        ei = self.youngs_modulus * self.second_moment
        return jnp.stack([ei, ei, 2.0 * self.shear_modulus * self.second_moment])

    @property
    def num_steps(self) -> int:
        return self.num_disks * self.steps_per_disk


class RigidSegment(eqx.Module):
    """A rigid, straight piece along the local z axis (seed 001 eq. 4); tendons run
    straight through it from the exit holes of the previous segment to the entry holes of
    the next one.

    **Arguments:**

    - `length`: [m].
    - `mass`: [kg].
    - `center_of_mass`: in the frame at the segment's start [m]; default its midpoint.
    """

    length: Float[Array, ""]
    mass: Float[Array, ""]
    center_of_mass: Float[Array, "3"]

    def __init__(self, length, mass=0.0, center_of_mass=None):
        self.length = _scalar(length)
        self.mass = _scalar(mass)
        check_positive("RigidSegment", length=self.length)
        check_nonnegative("RigidSegment", mass=self.mass)
        if center_of_mass is None:
            center_of_mass = jnp.stack([jnp.zeros(()), jnp.zeros(()), 0.5 * self.length])
        self.center_of_mass = jnp.asarray(center_of_mass, dtype=float)
        if self.center_of_mass.shape != (3,):
            raise ValueError(f"RigidSegment.center_of_mass must have shape (3,), got {self.center_of_mass.shape}.")
        check_values("RigidSegment", "finite", np.isfinite, center_of_mass=self.center_of_mass)
