"""Built-in robots. Every number carries its source.

`PRESETS` maps each name to its `Preset` (how the command line builds, drives and reports
it); `get(name)` builds the robot with its default options.
"""

from ._dong2025 import DONG2025, dong2025 as dong2025
from ._ftdcr_v4 import FTDCR_V4, ftdcr_v4 as ftdcr_v4, ftdcr_v4_calibration as ftdcr_v4_calibration
from ._rao2021 import RAO2021, RAO2021_SMALL, rao2021 as rao2021, rao2021_small as rao2021_small
from ._minir2 import MINIR2, minir2 as minir2
from ._registry import CaseKey as CaseKey, Preset as Preset
from ._snake import SNAKE, snake as snake
from ._takobot import TAKOBOT, takobot as takobot

# One entry per built-in robot; a new model registers its `Preset` here.
PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        RAO2021,
        RAO2021_SMALL,
        TAKOBOT,
        MINIR2,
        DONG2025,
        SNAKE,
        FTDCR_V4,
    )
}


def get(name: str):
    """The preset robot called `name`; a `ValueError` lists the known names."""
    if name not in PRESETS:
        raise ValueError(f"Unknown preset {name!r}; known presets: {', '.join(sorted(PRESETS))}.")
    return PRESETS[name].build()
