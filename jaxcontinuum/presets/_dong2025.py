"""The rigid-flexible shaft-driven robot of Dong, Liu, Li, Wang, Zhao & Hu (2025),
"Design, Modeling, and Experimental Validation of a Bio-Inspired Rigid-Flexible
Continuum Robot Driven by Flexible Shaft Tension-Torsion Synergy", Biomimetics 10(5):301
(seed 001). Section numbers below are the seed's.

What the seed gives, and where:

- spine rod: 1 mm diameter (4.2), E = 24,172.35 MPa, Poisson 0.3 (4.2); its weight
  "about 0.054 N" per length (5) -> density 0.054 / (g pi 0.5^2 mm^2) = 7008 kg/m^3;
- shafts: 1 mm diameter, E = 8,945.91 MPa, Poisson 0.32 (4.2); six, three ending at the
  proximal segment (4, 5, 6) and three at the distal one (1, 2, 3) (3.3, Fig. 4);
- guide tubes: static friction [0.146, 0.664, 1.088, 0.105, 0.625, 0.247] N and
  coefficients [0.243, 0.635, 0.266, 0.125, 0.197, 0.247] (4.2), bend angles (4.2);
- disks: the weight of a disk smeared over its own thickness, "about 12.807 N" per length
  (5); five disks bolted into the rigid connection segment (3.1.2);
- wrist: a0 = 13.63, a1 = 14.7, a2 = 7.36 mm (3.1.3), lead 0.25 mm (eq. 8), gripper links
  a3 = 13.2, a4 = 5.1, a5 = 3, a6 = 3.4 mm, initial angles 154.4 and 54.4 deg, J1 at
  x = 0.5 mm, nut distance in [2.1, 3.3] mm (eqs. 9-11); pitch -40 to +45 deg (4.5);
- gravity `(0, -9.81, 0)` m/s^2: the robot lies horizontal (eq. 23, the minus sign lost in
  the OCR); total length L from the errors quoted both in mm and in % of L (4.3-4.4):
  30.6 mm = 20.56 %, 5.7 = 3.84 %, 4.7 = 3.18 %, 6.0 = 4.03 %, 5.9 = 3.96 %, 3.9 = 2.61 %,
  6.1 = 4.1 %, 4.5 = 3.03 % give 148.8, 148.4, 147.8, 148.9, 149.0, 149.4, 148.8, 148.5 mm:
  L = 149 mm.

Assumptions for what the seed omits (each a keyword of `dong2025`):

- segment lengths: the rigid connection segment is five 1 mm disks with spacers, 10 mm;
  the two flexible segments share the rest equally, (149 - 10) / 2 = 69.5 mm each;
- disks: 5 per flexible segment, evenly spaced, the last at the segment end (with the base
  disk's marker that is the seed's 11 markers, 4.1); 1 mm thick, so a disk weighs
  12.807 N/m x 1 mm = 12.8 mN (1.31 g; a 316 stainless disk of 7.2 mm radius);
- hole pattern: all six shafts at one pitch radius, 5 mm, 60 deg apart, each proximal
  shaft opposite a distal one, as the seed's antagonistic pairs 5/2, 6/1 and 4/3 require:
  shafts 1, 2, 3 at -30, 90, 210 deg and 4, 5, 6 at 30, 270, 150 deg from the base x axis
  (shaft 2 on +y, up, against gravity);
- tube bend angles: the seed lists seven values for six tubes, [46, 46, 46, 46, 46, 33,
  38] deg; we take one 46 as a repeat: [46, 46, 46, 46, 33, 38] deg. Eq. 30 uses this one
  angle per tube (and its coefficients were fitted with it), so it is the wrap angle;
- shaft numbering of the wrist: only shafts 1-3 reach the wrist, so the drives are those
  of section 4.5 (roll: shaft 1, gripper: shaft 2, pitch: shaft 3); section 3.1.3 numbers
  the same drives 4, 5, 6;
- gear ratios 1 (teeth not given); spring twists 0 (spring rates not given);
- wrist mass 5 g (not given) with its centre of mass at DH frame 14 (the roll joint,
  midway along the pitching body); a payload (`tip_mass`) hangs at the gripper frame 15;
- the shafts' weight (steel, 7850 kg/m^3, our assumption) rides on the spine (with
  `shaft_gravity=True`; the seed's model weighs only the spine and the disks);
- held shafts (`dong2025_shaft_stiffness`): 0.4 m of shaft between the motor and the
  robot's base (the seed gives the tubes' bends, not their length);
- the shafts bend with the spine: the seed measured their modulus and Poisson ratio (4.2),
  which a static model can only use as stiffness, and calls the system "coupled spinal
  rod + flexible shafts". Each shaft present in a segment slides freely along its hole and
  bends about its own axis, so its EI and GJ add to the spine's as parallel beams:
  (E_rod + n E_shaft) I with equal 1 mm sections, n = 6 proximally and 3 distally (EI x
  3.2 and x 2.1). `shaft_bending_stiffness=False` is the bare spine of the seed's eq. 21,
  with which the section-4.4 drives bend each segment by several radians.
"""

import jax.numpy as jnp
import numpy as np

from ..rod import FlexibleSegment, GuideTubes, RigidSegment, RigidWrist, ShaftDrivenRobot, straight, TendonRobot

GRAVITY = 9.81  # [m/s^2], eq. 23
MM = 1e-3

ROD_RADIUS = 0.5 * MM  # 1 mm spine rod (4.2)
ROD_E = 24172.35e6  # [Pa] (4.2)
ROD_NU = 0.3  # (4.2)
ROD_LINE_WEIGHT = 0.054  # [N/m], "about 0.054 N" of spine weight between disks (5)
SHAFT_RADIUS = 0.5 * MM  # 1 mm shafts (4.2)
SHAFT_E = 8945.91e6  # [Pa] (4.2)
SHAFT_NU = 0.32  # (4.2)
SHAFT_DENSITY = 7850.0  # [kg/m^3] steel: our assumption
DISK_LINE_WEIGHT = 12.807  # [N/m], "about 12.807 N" over each disk's thickness (5)

TOTAL_LENGTH = 149 * MM  # from the errors quoted in mm and % (module docstring)
STATIC_FRICTION = np.array([0.146, 0.664, 1.088, 0.105, 0.625, 0.247])  # [N] (4.2)
FRICTION_COEFFICIENT = np.array([0.243, 0.635, 0.266, 0.125, 0.197, 0.247])  # (4.2)
BEND_ANGLES_DEG = np.array([46.0, 46.0, 46.0, 46.0, 33.0, 38.0])  # (4.2), one 46 dropped

TUBE_LENGTH = 0.4  # [m] shaft from the motor to the robot's base: not given, assumed

# Shafts 1-3 (distal) and 4-6 (proximal); see the hole-pattern assumption.
SHAFT_ANGLES_DEG = np.array([-30.0, 90.0, 210.0, 30.0, 270.0, 150.0])


def dong2025_wrist(mass: float = 5e-3, twist_sign: int = 1) -> RigidWrist:
    """The rigid wrist of seed 001 in SI units (section 3.1.3, eqs. 5-11); `twist_sign=-1`
    flips both DH twists, which mirrors the pitch (`RigidWrist`: the seed's text does not
    decide between the two)."""
    return RigidWrist(
        a0=13.63 * MM,
        a1=14.7 * MM,
        a2=7.36 * MM,  # 3.1.3
        pitch_ratio=1.0,
        roll_ratio=1.0,
        grip_ratio=1.0,  # teeth not given: assumption
        lead=0.25 * MM,  # eq. 8
        a3=13.2 * MM,
        a4=5.1 * MM,
        a5=3.0 * MM,
        a6=3.4 * MM,  # 3.1.3
        theta3_closed=np.deg2rad(154.4),
        theta5_closed=np.deg2rad(54.4),  # 3.1.3
        pivot_offset=0.5 * MM,  # J_g1 at x = 0.5 mm (3.1.3)
        z_max=3.3 * MM,
        z_min=2.1 * MM,  # z_max - d_screw in [2.1, 3.3] mm (3.1.3)
        pitch_min=np.deg2rad(-40.0),
        pitch_max=np.deg2rad(45.0),  # 4.5
        mass=mass,  # assumption
        center_of_mass=np.zeros(3),  # at DH frame 14: assumption
        twist_sign=twist_sign,
    )


def dong2025_shaft_stiffness(tube_length: float = TUBE_LENGTH, connection_length: float = 10 * MM) -> np.ndarray:
    """Axial stiffness `EA / l` [N/m] of each shaft held still (section 4.1: the motors
    halt at the force threshold), `(6,)` in shaft order.

    `EA` = 8,945.91 MPa x pi (0.5 mm)^2 = 7.03 kN (4.2); `l` is the free length between
    where the shaft is held and its termination: `tube_length` (the guide tube and the run
    to the motor, not given by the seed: 0.4 m assumed) plus its path in the robot (69.5 mm
    to the proximal, 149 mm to the distal end). `tube_length=0` is a shaft held at the
    tube's exit, as static friction holds it while its tension stays inside the tube's
    stick band (`GuideTubes.stick_band`).
    """
    if tube_length < 0:
        raise ValueError(f"dong2025_shaft_stiffness: tube_length must be >= 0, got {tube_length}.")
    segment_length = 0.5 * (TOTAL_LENGTH - connection_length)
    in_robot = np.where(np.arange(6) < 3, TOTAL_LENGTH, segment_length)  # shafts 1-3 distal
    return SHAFT_E * np.pi * SHAFT_RADIUS**2 / (tube_length + in_robot)


def dong2025_tubes() -> GuideTubes:
    """The six guide tubes (eq. 30, calibration of section 4.2)."""
    return GuideTubes(STATIC_FRICTION, FRICTION_COEFFICIENT, np.deg2rad(BEND_ANGLES_DEG))


def dong2025(
    disk_gravity: str = "discrete",
    steps_per_disk: int = 4,
    *,
    shaft_gravity: bool = True,
    shaft_bending_stiffness: bool = True,
    disk_mass: float | None = None,
    wrist_mass: float = 5e-3,
    pitch_radius: float = 5 * MM,
    connection_length: float = 10 * MM,
    disks_per_segment: int = 5,
    gravity: bool = True,
) -> ShaftDrivenRobot:
    """The robot of seed 001 as a `ShaftDrivenRobot`: proximal flexible segment, rigid
    connection segment, distal flexible segment, six shafts through guide tubes, and the
    rigid wrist. Every number and assumption is listed in this module's docstring.

    **Arguments:**

    - `disk_gravity`: `"discrete"` (each disk's weight where it sits) or `"averaged"`
      (the seed's eq. 24: smeared over its segment).
    - `steps_per_disk`: RK4 steps per disk interval (13.9 mm).
    - `shaft_gravity`, `shaft_bending_stiffness`: see the module docstring.
    - `disk_mass`: [kg] per disk; default 12.807 N/m x 1 mm / g = 1.31 g. 0 neglects the
      disks' weight (the seed's "without disk gravity", Fig. 8).
    - `wrist_mass`: [kg]; `pitch_radius`, `connection_length`: [m].
    - `disks_per_segment`: disks per flexible segment.
    - `gravity`: False for a weightless robot (tests).

    **Returns:** a `ShaftDrivenRobot`; drive it with `ShaftLoads(shaft_forces (6,) [N at
    the motors], shaft_angles (3,) [rad: roll, gripper, pitch shafts], tip_mass [kg])`.
    """
    if disk_mass is None:
        disk_mass = DISK_LINE_WEIGHT * 1 * MM / GRAVITY
    if disk_mass < 0 or wrist_mass < 0:
        raise ValueError(f"dong2025: masses must be >= 0, got disk_mass={disk_mass}, wrist_mass={wrist_mass}.")
    area = np.pi * ROD_RADIUS**2
    rod_density = ROD_LINE_WEIGHT / (GRAVITY * area)
    segment_length = 0.5 * (TOTAL_LENGTH - connection_length)
    if segment_length <= 0:
        raise ValueError("dong2025: connection_length must be below the total length 149 mm.")
    routing = straight(pitch_radius, np.deg2rad(SHAFT_ANGLES_DEG))

    def segment(num_shafts):
        density = rod_density
        if shaft_gravity:
            # The shafts present ride on the spine through the disks.
            density = density + num_shafts * SHAFT_DENSITY * np.pi * SHAFT_RADIUS**2 / area
        youngs, shear = ROD_E, ROD_E / (2 * (1 + ROD_NU))
        if shaft_bending_stiffness:
            # Equal 1 mm sections: EI and GJ add as (E_rod + n E_shaft) I. (This also
            # scales EA, whose effect, extension, stays negligible.)
            ratio = (SHAFT_RADIUS / ROD_RADIUS) ** 4
            youngs = youngs + num_shafts * SHAFT_E * ratio
            shear = shear + num_shafts * SHAFT_E / (2 * (1 + SHAFT_NU)) * ratio
        return FlexibleSegment(
            length=segment_length,
            youngs_modulus=youngs,
            shear_modulus=shear,
            outer_radius=ROD_RADIUS,
            routing=routing,
            density=density,
            disk_mass=disk_mass,
            num_disks=disks_per_segment,
            steps_per_disk=steps_per_disk,
        )

    connection = RigidSegment(length=connection_length, mass=5 * disk_mass)  # five disks (3.1.2)
    rod = TendonRobot(
        segments=(segment(6), connection, segment(3)),
        termination=(2, 2, 2, 0, 0, 0),  # shafts 1-3 to the distal end, 4-6 proximal
        gravity=jnp.asarray([0.0, -GRAVITY if gravity else 0.0, 0.0]),
        disk_gravity=disk_gravity,
        max_tension=jnp.full(6, 10.0),
    )
    return ShaftDrivenRobot(rod=rod, tubes=dong2025_tubes(), wrist=dong2025_wrist(wrist_mass))
