"""Built-in robots: their numbers, each with its source, and the functions building them.

`PRESETS` maps each name to its builder and `get(name)` builds the robot with its default
options. How the command line drives each robot (load cases, reports, sampling,
calibration) is `jaxcontinuum.cli._adapters`', not this package's.
"""

from collections.abc import Callable

from ..arc import MinirII
from ..lumped import TakoBot
from ..rod import DisplacementControlledRobot, ShaftDrivenRobot, TendonRobot
from ..vertebra import VertebraRobot
from ._dong2025 import dong2025 as dong2025
from ._ftdcr_v4 import ftdcr_v4 as ftdcr_v4, ftdcr_v4_calibration as ftdcr_v4_calibration
from ._minir2 import minir2 as minir2
from ._rao2021 import rao2021 as rao2021, rao2021_small as rao2021_small
from ._snake import snake as snake
from ._takobot import takobot as takobot

# One entry per built-in robot, by name.
PRESETS: dict[str, Callable] = {
    "rao2021": rao2021,
    "rao2021_small": rao2021_small,
    "takobot": takobot,
    "minir2": minir2,
    "dong2025": dong2025,
    "snake": snake,
    "ftdcr_v4": ftdcr_v4,
}

# The model class of each preset. A robot file's `kind` must name a preset of its model's
# class (`io.load_robot`); the kind it gets by default (`io.save_robot`) is the first name
# whose model class the robot is an instance of.
MODEL_TYPES: dict[str, type] = {
    "rao2021": TendonRobot,
    "rao2021_small": TendonRobot,
    "takobot": TakoBot,
    "minir2": MinirII,
    "dong2025": ShaftDrivenRobot,
    "snake": VertebraRobot,
    "ftdcr_v4": DisplacementControlledRobot,
}


def get(name: str):
    """The preset robot called `name`; a `ValueError` lists the known names."""
    if name not in PRESETS:
        raise ValueError(f"Unknown preset {name!r}; known presets: {', '.join(sorted(PRESETS))}.")
    return PRESETS[name]()
