"""Built-in robots. Every number carries its source."""

from ._rao2021 import rao2021 as rao2021, rao2021_small as rao2021_small

PRESETS = {
    "rao2021": "Rao et al. (2021) reference robot: 2 x 0.2 m NiTi, 6 tendons at 10 mm (tdcr-modeling c++/main.cpp)",
    "rao2021_small": "tdcr-modeling constructor defaults: 2 x 0.1 m, E = 60 GPa, tendons at 8 / 6 mm",
}


def get(name: str):
    """The preset robot called `name`; a `ValueError` lists the known names."""
    if name not in PRESETS:
        raise ValueError(f"Unknown preset {name!r}; known presets: {', '.join(sorted(PRESETS))}.")
    return globals()[name]()
