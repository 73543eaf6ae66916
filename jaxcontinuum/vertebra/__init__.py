"""Snake head-neck robots: tendon-driven chains of compliant constant-curvature vertebrae
(seed 003)."""

from ._friction import friction_coefficient as friction_coefficient, normal_force as normal_force
from ._kinematics import arc_point as arc_point, arc_transform as arc_transform
from ._robot import (
    VertebraLoads as VertebraLoads,
    VertebraOutputs as VertebraOutputs,
    VertebraRobot as VertebraRobot,
)
