from ._capstan import GuideTubes as GuideTubes
from ._displacement import (
    DisplacementControlledRobot as DisplacementControlledRobot,
    DisplacementLoads as DisplacementLoads,
    DisplacementOutputs as DisplacementOutputs,
)
from ._integrate import RK4 as RK4
from ._loads import RodLoads as RodLoads, RodOutputs as RodOutputs
from ._robot import TendonRobot as TendonRobot
from ._routing import (
    AbstractRouting as AbstractRouting,
    CustomRouting as CustomRouting,
    HelicalRouting as HelicalRouting,
    straight as straight,
    StraightRouting as StraightRouting,
)
from ._segment import FlexibleSegment as FlexibleSegment, RigidSegment as RigidSegment
from ._shaft_robot import (
    HeldShaftOutputs as HeldShaftOutputs,
    HeldShaftRobot as HeldShaftRobot,
    ShaftDrivenRobot as ShaftDrivenRobot,
    ShaftLoads as ShaftLoads,
    ShaftRobotOutputs as ShaftRobotOutputs,
)
from ._wrist import RigidWrist as RigidWrist
