"""The tendon-driven continuum robot of Rao, Peyron, Lilge & Burgner-Kahrs (2021),
"How to model tendon-driven continuum robots and benchmark modelling performance",
Front. Robot. AI 7:630245, as its public code `SvenLilge/tdcr-modeling` defines it."""

import jax.numpy as jnp
import numpy as np

from ..rod import FlexibleSegment, straight, TendonRobot

# Tendon angles about the backbone: tendons 1/4 at +y (90 deg), 2/5 at -30 deg, 3/6 at
# 210 deg (c++/main.cpp: pradius*cos(-pi/6), pradius*sin(-pi/6); cos(7pi/6), sin(7pi/6)).
# NumPy (float64) at import: a jnp array made before x64 is enabled would be float32.
_ANGLES = np.array([np.pi / 2, -np.pi / 6, 7 * np.pi / 6])


def _robot(
    lengths, youngs_modulus, pitch_radii, backbone_radius, disks, max_tension, steps, pass_through_loads, tendon_path
):
    # G = E / (2 (1 + 0.3)) = E / 2.6 (c++/src/cosseratrodmodel.cpp, setRobotParameters).
    shear_modulus = youngs_modulus / 2.6
    # Each tendon keeps one offset along the whole robot: tendons 1-3 at the pitch radius
    # of segment 1, tendons 4-6 at that of segment 2 (m_routing in the C++ code).
    offsets = jnp.concatenate([straight(pitch_radii[0], _ANGLES).offsets_, straight(pitch_radii[1], _ANGLES).offsets_])
    routing = straight(1.0, jnp.zeros(6))
    routing = type(routing)(offsets)
    segments = tuple(
        FlexibleSegment(
            length=length,
            youngs_modulus=youngs_modulus,
            shear_modulus=shear_modulus,
            outer_radius=backbone_radius,
            routing=routing,
            num_disks=num,
            steps_per_disk=steps,
        )
        for length, num in zip(lengths, disks)
    )
    return TendonRobot(
        segments=segments,
        # Tendons 1-3 end at the end of segment 1, tendons 4-6 at the tip.
        termination=(0, 0, 0, 1, 1, 1),
        # No gravity in the reference code (f_ext = l_ext = 0 in cosserat_ode).
        gravity=jnp.zeros(3),
        max_tension=jnp.full(6, max_tension),
        # The disks are massless here, so discrete and averaged disk gravity coincide;
        # "averaged" integrates each segment in one piece, which is cheaper.
        disk_gravity="averaged",
        pass_through_loads=pass_through_loads,
        tendon_path=tendon_path,
    )


def rao2021(steps_per_disk: int = 2, pass_through_loads: bool = True, tendon_path: str = "continuous") -> TendonRobot:
    """The reference robot of c++/main.cpp: two segments of 0.2 m with 10 disks each,
    NiTi backbone E = 54 GPa, Poisson 0.3, radius 0.7 mm, tendons at 10 mm. Tensions in N,
    in the order of the C++ code; workspace sampling up to 5 N per tendon (the largest
    tension of the issue's test cases). `steps_per_disk` fixed RK4 steps per disk interval
    (2 cm): 2 keeps tips within 0.02 um of an adaptive-step reference (1: 0.3 um).
    `pass_through_loads=False` is the model convention of tdcr-modeling itself (see
    `TendonRobot`); the default keeps global equilibrium exact. `tendon_path="chords"`:
    tendons straight from disk to disk (tdcr-modeling's `SubsegmentCosseratRodModel`
    with `pass_through_loads=False`; see `TendonRobot`)."""
    return _robot(
        lengths=(0.2, 0.2),  # length[0] = length[1] = 0.2 (main.cpp)
        youngs_modulus=54e9,  # youngs_modulus = 54*1e9 (main.cpp)
        pitch_radii=(10e-3, 10e-3),  # pradius_disks = 10*1e-3 (main.cpp)
        backbone_radius=0.7e-3,  # ro = 0.7*1e-3 (main.cpp)
        disks=(10, 10),  # number_disks = 10 (main.cpp)
        max_tension=5.0,
        steps=steps_per_disk,
        pass_through_loads=pass_through_loads,
        tendon_path=tendon_path,
    )


def rao2021_small(
    steps_per_disk: int = 2, pass_through_loads: bool = True, tendon_path: str = "continuous"
) -> TendonRobot:
    """The defaults of the CosseratRodModel constructor: 2 x 0.1 m, E = 60 GPa, pitch
    radius 8 mm (tendons 1-3) and 6 mm (tendons 4-6), backbone radius 0.5 mm, 10 disks per
    segment; workspace sampling up to 3 N per tendon (our choice). Arguments as for
    `rao2021`."""
    return _robot(
        lengths=(0.1, 0.1),  # m_length (cosseratrodmodel.cpp constructor)
        youngs_modulus=60e9,  # m_youngs_modulus = 60e9
        pitch_radii=(8e-3, 6e-3),  # m_pradius_disks = 0.008, 0.006
        backbone_radius=0.5e-3,  # m_ro = 0.0005
        disks=(10, 10),  # m_number_disks = 10
        max_tension=3.0,
        steps=steps_per_disk,
        pass_through_loads=pass_through_loads,
        tendon_path=tendon_path,
    )
