"""TakoBot (seed 000): the simulation robot of its Table 2 with the geometry of Table 1.

Every number below cites the seed; dimensions the seed does not give are assumptions,
each with its reason.
"""

import jax.numpy as jnp
import numpy as np

G = 9.80665  # Table 2, "gz"; the OCR's unit "mm/s^2" is m/s^2 (standard gravity).


def takobot(
    sliding: bool = True,
    units: tuple[int, int] = (4, 3),
    *,
    fixed_boundary: bool = False,
    twisting: bool = False,
    twist_stiffness: float = 0.0,
    payload: float = 0.0,
    balance: str = "consistent",
    eyelet_friction: float | None = None,
):
    """The TakoBot of seed 000.

    **Arguments:**

    - `sliding`: discs slide on their rods (TakoBot); `False`: the prototype with discs
      fixed on the rods (Table 1, Fig. 2b).
    - `units`: `(distal, proximal)` units: `(4, 3)` is the simulated robot of sec. 4
      (n = 7), `(5, 5)` the real robot (sec. 2.1, Table 1: 10 segments).
    - `fixed_boundary`: the disc between the sections is fixed on its rod, as on the
      real robot (sec. 2.1: "the discs, except for one that separates the first and
      second section, slide"). The default `False` is the seed's simulation: every disc
      but the tip slides, 3n - 1 = 20 equations for n = 7 (sec. 4).
    - `twisting`, `twist_stiffness` [N m/rad]: disc turns about the rods (see `TakoBot`).
    - `payload` [kg] at the tip disc (Table 2: 0).
    - `balance`: `"consistent"` (the free-body balance, the energy gradient) or
      `"seed"` (the seed's eqs. 8, 9, 11, 12 as printed; see `TakoBot`).
    - `eyelet_friction`: `None` (default) for the seed's frictionless eyelets
      (assumption 3.1 (1)); a coefficient `mu` >= 0 adds capstan friction at the eyelets
      (`TakoBot(capstan=True)`; the seed gives no value).

    **Returns:**

    A `jaxcontinuum.lumped.TakoBot`; its actuation is the motor angles `(4,)` [rad] of
    motors a, b, c, d.
    """
    from ..lumped import TakoBot

    distal, proximal = (int(u) for u in units)
    return TakoBot(
        segment_length=35e-3,  # Table 1: segment length 35 mm (joint to joint)
        # Assumption: the base disc sits 10 mm below the first joint and the tip disc
        # 25 mm above the last, so that with every disc at 25 mm from its joint (Fig. 21b:
        # "the initial positions of all discs are 25 mm") all gaps of the straight robot
        # are one segment, 35 mm.
        base_offset=10e-3,
        tip_offset=25e-3,
        reference_slide=25e-3,  # Fig. 21b
        # Assumption: eyelets and springs on a 20 mm radius of the 50 mm discs (Table 1),
        # leaving a 5 mm rim for the springs' coils.
        eyelet_radius=20e-3,
        spring_stiffness=0.8e3,  # Table 2: k_s = 0.8 N/mm
        spring_free_length=60e-3,  # Table 2: L_s = 60 mm
        # Assumption: solid length a quarter of the free length (a close-wound spring of
        # ~10 coils of 1.5 mm wire); the seed gives none.
        spring_solid_length=15e-3,
        pretension_stiffness=1.6e3,  # Table 2: k_p = 1.6 N/mm
        # Table 2: pulling length to yield pretension l_p = 30 mm. Pulling the wire by
        # l_p moves the roller (a movable pulley, eq. 14) by l_p / 2: u_p0 = 15 mm, so
        # f_0 = k_p u_p0 / 2 = 12 N per wire. (Reading l_p as u_p0 gives 24 N, and the
        # straight robot then buckles: the Hessian of the energy has a negative
        # eigenvalue, tested in tests/models/test_takobot_model.py.)
        pretension_compression=15e-3,
        lead=6e-3,  # sec. 2.3: lead screw, lead 6 mm
        # Assumption: the seed gives no masses (m_p of eqs. 9, 11 is not in Table 2);
        # 10 g for a 50 mm plastic disc with its bearing, 10 g for a rod with its joint.
        disc_mass=0.010,
        rod_mass=0.010,
        payload=payload,  # Table 2: m_w = 0 kg
        # Table 2 gives gravity along z ("gz"). Assumption: the robot hangs from its
        # base (z, along the backbone, points down), so that bending "lifts" the tip
        # (sec. 4.1, Fig. 22) and the tip can move "upward along the z-axis 130 mm"
        # (Fig. 24) towards the base plane; "up" is -z. Gravity is not negligible: the
        # 0.14 N m weight moment of a robot bent by 100 mm compares with 12 N x 20 mm
        # per wire (motor a at 6 rev: tip 107 mm off the axis hanging, 129 mm standing).
        gravity=jnp.array([0.0, 0.0, G]),
        # Assumption: a disc's bearing can travel 5 mm to 30 mm from its joint on the
        # 35 mm rod (half a universal-joint housing at either end).
        slide_min=5e-3,
        slide_max=30e-3,
        num_units=distal + proximal,
        num_proximal=proximal,
        sliding=sliding,
        fixed_boundary=fixed_boundary,
        twisting=twisting,
        twist_stiffness=twist_stiffness,
        balance=balance,
        capstan=eyelet_friction is not None,
        eyelet_friction=0.0 if eyelet_friction is None else eyelet_friction,
    )


# The largest motor turn of the seed's simulations (Figs. 20-22), +-6 revolutions: the
# range the command line samples workspaces over and bounds `ik` by.
SAMPLE_RANGE = 12 * np.pi
