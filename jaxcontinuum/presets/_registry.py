"""How a built-in robot plugs into the command line and the generic tools.

Every preset is described by one `Preset`: how to build the model, which keys a load case
of `jaxcontinuum solve` holds (with sizes and units), how those keys become the model's
actuation pytree, and which of its outputs are reported. The command line is written
once against this description, so a new model gets `solve`, `--jacobian` and `workspace`
by registering a `Preset` in `jaxcontinuum.presets.PRESETS`; nothing in `cli.py` changes.
"""

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np


@dataclasses.dataclass(frozen=True)
class CaseKey:
    """One key of a load case.

    - `name`: the JSON key, e.g. `"tensions"`.
    - `size`: number of entries, or a function of the model giving it.
    - `unit`: SI unit of every entry (`"N"`, `"rad"`, `"m"`, `"kg"`, `"-"`).
    - `help`: one line for `--help` (what the entries are, in which order).
    - `default`: `None` if the key is required, else the value every entry takes when the
      key is absent.
    - `minimum`: entries below it are rejected (e.g. `0.0` for tensions), or `None`.
    - `scalar`: the value is one number, not a list (`size` must then be 1).
    """

    name: str
    size: int | Callable[[Any], int]
    unit: str
    help: str
    default: float | None = None
    minimum: float | None = None
    scalar: bool = False

    def length(self, model) -> int:
        return self.size(model) if callable(self.size) else int(self.size)


@dataclasses.dataclass(frozen=True)
class Preset:
    """A built-in robot as the command line sees it.

    - `name`, `summary`: the preset's name and one line for `jaxcontinuum presets`.
    - `build`: `build() -> model`, the preset with its default options.
    - `case_keys`: the keys of one load case.
    - `actuation`: `actuation(model, cases) -> phi`, where `cases` maps every case key to
      a float64 NumPy array of shape `(batch, size)` (`(batch,)` for scalar keys), with
      defaults filled in and `minimum` checked; returns the model's actuation pytree with
      a leading batch axis on every array leaf. May raise `ValueError` with a message
      naming the case and key for inputs the model rejects. Write it with `jax.numpy`:
      `--jacobian` also calls it on *traced* arrays (batch 1) to differentiate through it,
      so NumPy-only checks must be skipped for tracers.
    - `report`: `report(model, outputs) -> dict[str, np.ndarray]`, from the *batched*
      outputs (NumPy, batch axis first) to the arrays written per case, each with the
      batch axis first, in SI units.
    - `report_help`: lines for `--help` describing the keys of `report` with their units.
    - `tip_position`: `tip_position(outputs) -> (3,)`, on *unbatched* JAX outputs, for
      `--jacobian`; `None` if the preset has no tip.
    - `jacobian_key`: the case key the Jacobian is taken with respect to.
    - `sample`: `sample(model, n, seed) -> cases` (the same dict as `actuation` takes) of
      reproducible random actuations for `workspace`, or `None`.
    - `sample_help`: one line on how `sample` draws.
    - `drawing`: `drawing(model, outputs, i) -> dict` (see `plot.robot_drawing`: backbone,
      disk frames, disk radius, tendon eyelets) of case `i` of batched outputs, for
      `jaxcontinuum draw`; `None` to draw `shape` only.
    - `ik_bounds`: `ik_bounds(model) -> (lower, upper)` bounds of the `jacobian_key`
      entries for `jaxcontinuum ik` / `optimise-trajectory` (scalars or `(size,)`), or
      `None` if those commands do not apply; `ik_pairs`: antagonistic pairs of entries
      that never pull together (seed 003 eqs. 49-50).
    - `model_type`: the model class this preset drives (robot files of that class use
      this preset's load cases by default), or `None`.
    - `shape`: `shape(outputs, i) -> (backbone (k, 3), disks (d, 3))` of batched outputs,
      the points `workspace` draws of case `i` [m]; `None` if not drawable.
    """

    name: str
    summary: str
    build: Callable[[], Any]
    case_keys: tuple[CaseKey, ...]
    actuation: Callable[[Any, dict[str, np.ndarray]], Any]
    report: Callable[[Any, Any], dict[str, np.ndarray]]
    report_help: str
    tip_position: Callable[[Any], Any] | None = None
    jacobian_key: str | None = None
    sample: Callable[[Any, int, int], dict[str, np.ndarray]] | None = None
    sample_help: str = ""
    shape: Callable[[Any, int], tuple[np.ndarray, np.ndarray]] | None = None
    drawing: Callable[[Any, Any, int], dict] | None = None
    ik_bounds: Callable[[Any], tuple] | None = None
    ik_pairs: tuple = ()
    model_type: type | None = None
