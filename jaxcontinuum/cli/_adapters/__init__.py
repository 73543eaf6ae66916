"""How each model plugs into the command line: one `Adapter` per robot, in `ADAPTERS`.

The commands are written once against `Adapter` (`_base.py`), so a new model gets the
command line by ONE registration here: write its adapter in the module of its family
(`_rod.py`, `_lumped.py`, `_arc.py`, `_vertebra.py`, or a new one) and add it to
`ADAPTERS` below. Its fields say what it supports:

- `name`, `summary`, `build`, `case_keys`, `actuation`, `report`, `report_help`
  (required): `jaxcontinuum solve` and `presets`, and robot files of its kind;
- `tip_position` and `jacobian_key`: `solve --jacobian` (the tip's Jacobian by the
  implicit function theorem, through `actuation`);
- `sample` (with `sample_help`) and `shape`: `workspace`;
- `drawing` or `shape`: `draw`;
- `ik_bounds` (with `ik_pairs`), `tip_position` and `jacobian_key`: `ik` and
  `optimise-trajectory`;
- `calibration` (a `Calibration`): `calibrate`.

The robot's numbers and builder belong in `jaxcontinuum.presets` (add it to
`presets.PRESETS` so `presets.get` knows it); nothing here is needed by the library.
"""

import equinox as eqx
import jax.tree_util as jtu

from ._arc import MINIR2
from ._base import Adapter as Adapter, Calibration as Calibration, CaseKey as CaseKey
from ._lumped import TAKOBOT
from ._rod import DONG2025, FTDCR_V4, RAO2021, RAO2021_SMALL
from ._vertebra import SNAKE

# One entry per robot the command line knows, by name.
ADAPTERS: dict[str, Adapter] = {
    a.name: a
    for a in (
        RAO2021,
        RAO2021_SMALL,
        TAKOBOT,
        MINIR2,
        DONG2025,
        SNAKE,
        FTDCR_V4,
    )
}


# The maps `ik` and `solve --jacobian` differentiate through. Modules rather than closures:
# their arrays are traced (not baked into the program) and they pickle, so the cache of
# exported programs can key on them.


class CaseActuation(eqx.Module):
    """`x -> phi`: the adapter's actuation of one case whose key `key` is `x` and whose
    other keys are `others` (each with a batch axis of 1)."""

    preset: str = eqx.field(static=True)
    key: str = eqx.field(static=True)
    robot: object
    others: dict

    def __call__(self, x):
        phi = ADAPTERS[self.preset].actuation(self.robot, {**self.others, self.key: x[None]})
        return jtu.tree_map(lambda a: a[0], phi)


class TipOutput(eqx.Module):
    """`outputs -> ` the first `size` components of the adapter's tip position."""

    preset: str = eqx.field(static=True)
    size: int = eqx.field(static=True)

    def __call__(self, outputs):
        return ADAPTERS[self.preset].tip_position(outputs)[: self.size]
