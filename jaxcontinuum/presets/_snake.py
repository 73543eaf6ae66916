"""The snake head-neck robot of seed 003 (8 compliant PA12 vertebrae, 4 steel tendons).

The seed gives the structure (8 vertebrae, four tendons 90 deg apart at a constant
offset, braided coated steel tendons of 0.5 mm, SLS nylon PA12, the friction law, the
0-1.2 N workspace scan and the 0-2.5 N optimisation bounds) but no dimension, mass or
stiffness. Every such number below is our assumption, with its reasoning next to it;
all are chosen so that the robot behaves as the seed describes it (large bending at about
1 N, a wider lateral than dorsal/ventral workspace, stops that bind in the 1.2 N scan).

Tendons are numbered as in the seed's eqs. 49-50: 1 and 4 are one antagonistic pair,
2 and 3 the other. Tendon 1 is at +x, 4 at -x (the lateral pair, bending in x0-z0),
2 at +y, 3 at -y (the dorsal/ventral pair, bending in y0-z0).

Tension bounds: the seed prints two upper bounds for the same design variables, `F in [0,
2.5] N` with eq. 45 and `u_k,max = 25 N` in eq. 54. We use 2.5 N (`MAX_TENSION`; the CLI's
and the notebook's trajectory optimisation use it as `upper`): eq. 45 states it in words
next to the design vector, 25 N is most likely the same number with its decimal point lost
(the OCR'd eq. 54 repeats eq. 45's design vector verbatim), and 2.5 N agrees with the rest
of the seed, where 0-1.2 N already scans the whole workspace into the stops (section 2.3);
25 N would be ten times the force that bends the neck to its limits.

Pulley radius: the seed turns tendon lengths into "the two pulley angles" (one pulley per
antagonistic pair, section 3.2) but gives no pulley radius; `PULLEY_RADIUS` is ours.
"""

import numpy as np

# Materials.
PA12_YOUNGS_MODULUS = 1.7e9  # Pa: SLS PA12 datasheets give 1.65-1.8 GPa (assumption)
PA12_POISSON = 0.4  # typical of polyamides (assumption)
PA12_SHEAR_MODULUS = PA12_YOUNGS_MODULUS / (2 * (1 + PA12_POISSON))  # isotropic
PA12_DENSITY = 930.0  # kg/m^3: laser-sintered PA12 part density (~0.93 g/cm^3, datasheets)
WATER_DENSITY = 1000.0  # kg/m^3 (fresh water, the seed's tank)
ALUMINIUM_DENSITY = 2700.0  # kg/m^3: the force sensors' test pieces (seed section 2.1)

NUM_VERTEBRAE = 8  # "assimilated as an assembly of v = 8 vertebrae" (seed 2.1)
# Vertebra lengths l_i = L11 + L12 [m]: not given. A 20 mm average makes a 164 mm
# head-neck (about the first sixth of the 1 m racer snake the trajectories come from);
# they shorten towards the head like a snake's vertebrae (seed 2.1: all different).
LENGTHS = np.linspace(24e-3, 17e-3, NUM_VERTEBRAE)
# Disk radii [m]: not given; 20 mm at the neck to 16.5 mm at the head (the body tapers).
DISK_RADII = np.linspace(20e-3, 16.5e-3, NUM_VERTEBRAE)
DISK_THICKNESS = 3e-3  # m, assumption
TENDON_OFFSET = 12e-3  # m: r_c constant (seed 2.2.2); inside the smallest disk, assumption
# Torsion beams (seed 2.2.4, eqs. 31-32): each axis of a compliant universal joint twists
# two collinear beams of diameter d and length L_b, so K = 2 G (pi d^4 / 32) / L_b.
BEAM_LENGTH = 5e-3  # m, assumption
# Lateral beam diameters [m], stiffer at the neck than at the head (snake stiffness grows
# from the head to mid-body, Gautreau et al., seed ref. 32); dorsal/ventral beams 10 %
# thicker (K 46 % higher), so the lateral workspace is the wider one (seed Fig. 6).
LATERAL_BEAM_DIAMETERS = np.linspace(1.70e-3, 1.46e-3, NUM_VERTEBRAE)
DORSAL_BEAM_DIAMETERS = 1.10 * LATERAL_BEAM_DIAMETERS
# Stops [rad] (seed 2.3, measured on Python regius x-rays, values not published): a robot
# vertebra spans about two snake vertebrae; we take +-8 deg laterally at the neck to
# +-11 deg at the head and half that dorsal/ventrally (snakes bend much more laterally).
LATERAL_LIMITS = np.radians(np.linspace(8.0, 11.0, NUM_VERTEBRAE))
DORSAL_LIMITS = np.radians(np.linspace(4.0, 5.5, NUM_VERTEBRAE))
# The compliant joint's material: equivalent to a solid 6 mm rod over the joint's length.
JOINT_CORE_DIAMETER = 6e-3  # m, assumption
SENSOR_MASS = 4 * 2e-3  # kg: four aluminium force-sensor test pieces on the last disk
FRICTION_COEFFICIENT = 0.689  # eq. 22
FRICTION_DECAY = 0.027  # 1/deg, eq. 22
GRAVITY = 9.81  # m/s^2
WORKSPACE_TENSION = 1.2  # N: "tendon forces from 0 to 1.2 N" (seed 2.3)
MAX_TENSION = 2.5  # N: optimisation bounds F in [0, 2.5] N (seed eq. 45; eq. 54's 25 N is read as an OCR slip)
# Pulley radius [m]: not given (seed 3.2 only says the pulley angles follow from the tendon
# lengths); a 10 mm pulley turns the 16 mm pull of the full lateral bend (every joint on
# its stop) into 1.6 rad, a quarter turn or so per side (assumption).
PULLEY_RADIUS = 10e-3
# Tendon hole angles for tendons 1, 2, 3, 4 (eq. 5 lists 0, pi/2, pi, 3pi/2; eqs. 49-50
# pair 1 with 4 and 2 with 3, so 4 is opposite 1 and 3 opposite 2).
TENDON_ANGLES = np.array([0.0, np.pi / 2, 3 * np.pi / 2, np.pi])
PAIRS = ((0, 3), (1, 2))  # zero-based: tendons (1, 4) and (2, 3)

ENVIRONMENTS = {
    # Gravity along -z0: the robot stands vertically, tested in air (Table I, N 1-2)
    "air": ((0.0, 0.0, -GRAVITY), 0.0),
    # ... and vertically in water (seed 4.1.2)
    "water": ((0.0, 0.0, -GRAVITY), WATER_DENSITY),
    # Horizontal in water (seed 4.1.3, eq. 34, Table I N 3): gravity along y0. Eq. 34
    # puts the Archimedes force along -y0 (y0 pointing down); we take y0 up (dorsal), so
    # gravity is along -y0; only the sign convention of y0 differs.
    "water_horizontal": ((0.0, -GRAVITY, 0.0), WATER_DENSITY),
    "air_horizontal": ((0.0, -GRAVITY, 0.0), 0.0),
}


def _torsion_stiffness(d):
    return 2 * PA12_SHEAR_MODULUS * (np.pi * d**4 / 32) / BEAM_LENGTH


def snake(
    environment: str = "air",
    *,
    friction: bool = True,
    stops: bool = True,
    antagonistic: str = "project",
    twist: bool = False,
    balance: str = "virtual_work",
):
    """The seed-003 snake head-neck robot as a `jaxcontinuum.vertebra.VertebraRobot`.

    **Arguments:**

    - `environment`: `"air"` or `"water"` (vertical, gravity along -z0), or
      `"water_horizontal"` / `"air_horizontal"` (gravity along -y0).
    - `friction`: the seed's measured tendon-disk friction (eq. 22) or none.
    - `stops`: the mechanical stops (section 2.3) or none.
    - `antagonistic`: `"project"` (default: one pulley per pair, a request to pull both
      tendons of a pair is read as its net pull, flagged in the outputs) or `"allow"`.
    - `twist`, `balance`: see `VertebraRobot`.

    Stiffness about x (dorsal/ventral bending) 0.073-0.135 N m/rad, about y (lateral)
    0.050-0.092 N m/rad, head to neck; total mass 44 g.
    """
    from ..vertebra import VertebraRobot

    if environment not in ENVIRONMENTS:
        raise ValueError(f"snake: environment must be one of {sorted(ENVIRONMENTS)}, got {environment!r}.")
    gravity, rho = ENVIRONMENTS[environment]
    stiffness = np.stack(
        [_torsion_stiffness(DORSAL_BEAM_DIAMETERS), _torsion_stiffness(LATERAL_BEAM_DIAMETERS)],
        axis=1,
    )
    # Twist: one torsion-free axis of the same beams in bending is much stiffer; we take
    # 10x the dorsal stiffness (only used with twist=True).
    torsional = 10 * stiffness[:, 0]
    limits = np.stack([DORSAL_LIMITS, LATERAL_LIMITS], axis=1) if stops else np.inf
    disk_volumes = np.pi * DISK_RADII**2 * DISK_THICKNESS
    disk_masses = PA12_DENSITY * disk_volumes
    disk_masses[-1] += SENSOR_MASS
    disk_volumes = disk_volumes.copy()
    disk_volumes[-1] += SENSOR_MASS / ALUMINIUM_DENSITY
    joint_volumes = np.pi * (JOINT_CORE_DIAMETER / 2) ** 2 * (LENGTHS - DISK_THICKNESS)
    joint_masses = PA12_DENSITY * joint_volumes
    return VertebraRobot(
        lengths=LENGTHS,
        stiffness=stiffness,
        torsional_stiffness=torsional,
        limits=limits,
        tendon_offset=TENDON_OFFSET,
        tendon_angles=TENDON_ANGLES,
        disk_masses=disk_masses,
        joint_masses=joint_masses,
        disk_volumes=disk_volumes,
        joint_volumes=joint_volumes,
        gravity=gravity,
        fluid_density=rho,
        friction_coefficient=FRICTION_COEFFICIENT if friction else 0.0,
        friction_decay=FRICTION_DECAY,
        max_tension=MAX_TENSION,
        twist=twist,
        balance=balance,
        antagonistic_pairs=PAIRS,
        antagonistic=antagonistic,
    )
