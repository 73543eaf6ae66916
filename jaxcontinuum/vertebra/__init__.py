"""Snake head-neck robots: tendon-driven chains of compliant constant-curvature vertebrae
(seed 003)."""

from ._friction import friction_coefficient as friction_coefficient, normal_force as normal_force
from ._kinematics import (
    arc_jacobians as arc_jacobians,
    arc_point as arc_point,
    arc_transform as arc_transform,
)
from ._robot import (
    pulley_angles as pulley_angles,
    VertebraLoads as VertebraLoads,
    VertebraOutputs as VertebraOutputs,
    VertebraRobot as VertebraRobot,
)
from ._trajectories import (
    head_trajectory_3d as head_trajectory_3d,
    lateral_undulation as lateral_undulation,
    load_trajectory_csv as load_trajectory_csv,
    tip_xy as tip_xy,
)
from ._work import work_of_forces as work_of_forces
