from ._robot import RK4 as RK4, RodLoads as RodLoads, RodOutputs as RodOutputs, TendonRobot as TendonRobot
from ._routing import (
    AbstractRouting as AbstractRouting,
    CustomRouting as CustomRouting,
    HelicalRouting as HelicalRouting,
    straight as straight,
    StraightRouting as StraightRouting,
)
from ._segment import FlexibleSegment as FlexibleSegment, RigidSegment as RigidSegment
