"""The description one model gives the command line (see the package docstring)."""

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
class Calibration:
    """How `jaxcontinuum calibrate` fits a robot to a motion-capture recording.

    - `describe`: `describe(friction=, gravity=, internal_friction=) -> (system, params,
      bounds, scales)` for `jaxcontinuum.calibrate`.
    - `loads`: `loads(data, friction) -> phi`, the batched actuation of a `MotionData`.
    - `num_inputs`: the recording's input columns; `length`: the robot's length [m] (the
      report's errors in % of it).
    - `mappings`: `mappings(per_segment) -> {name: perm}`, candidate numberings of the
      recording's columns; `permute`: `permute(loads, perm) -> loads`.
    """

    describe: Callable
    loads: Callable
    num_inputs: int
    length: float
    mappings: Callable[[bool], dict]
    permute: Callable


@dataclasses.dataclass(frozen=True)
class Adapter:
    """A model as the command line sees it; every field after `report_help` is optional
    and switches a command on.

    - `name`, `summary`: the robot's name and one line for `jaxcontinuum presets`.
    - `build`: `build() -> model`, the robot with its default options.
    - `case_keys`: the keys of one load case.
    - `actuation`: `actuation(model, cases) -> phi`, where `cases` maps every case key to
      a float64 NumPy array of shape `(batch, size)` (`(batch,)` for scalar keys), with
      defaults filled in and `minimum` checked; returns the model's actuation pytree with
      a leading batch axis on every array leaf. May raise `ValueError` with a message
      naming the case and key for inputs the model rejects. Write it with `jax.numpy`:
      `--jacobian` and `ik` also call it on *traced* arrays (batch 1) to differentiate
      through it, so NumPy-only checks must be skipped for tracers.
    - `report`: `report(model, outputs) -> dict[str, np.ndarray]`, from the *batched*
      outputs (NumPy, batch axis first) to the arrays written per case, each with the
      batch axis first, in SI units.
    - `report_help`: lines for `--help` describing the keys of `report` with their units.
    - `tip_position`: `tip_position(outputs) -> (3,)`, on *unbatched* JAX outputs, for
      `--jacobian`; `None` if the robot has no tip.
    - `jacobian_key`: the case key the Jacobian is taken with respect to.
    - `sample`: `sample(model, n, seed) -> cases` (the same dict as `actuation` takes) of
      reproducible random actuations for `workspace`, or `None`.
    - `sample_help`: one line on how `sample` draws.
    - `shape`: `shape(outputs, i) -> (backbone (k, 3), disks (d, 3))` of batched outputs,
      the points `workspace` draws of case `i` [m]; `None` if not drawable.
    - `drawing`: `drawing(model, outputs, i) -> dict` (see `plot.robot_drawing`: backbone,
      disk frames, disk radius, tendon eyelets) of case `i` of batched outputs, for
      `jaxcontinuum draw`; `None` to draw `shape` only.
    - `ik_bounds`: `ik_bounds(model) -> (lower, upper)` bounds of the `jacobian_key`
      entries for `jaxcontinuum ik` / `optimise-trajectory` (scalars or `(size,)`), or
      `None` if those commands do not apply; `ik_pairs`: antagonistic pairs of entries
      that never pull together (seed 003 eqs. 49-50).
    - `calibration`: how `jaxcontinuum calibrate` fits it (`Calibration`), or `None`.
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
    calibration: Calibration | None = None

    @property
    def model_type(self) -> type | None:
        """The model class whose robot files default to this robot's load cases
        (`jaxcontinuum.presets.MODEL_TYPES`), or `None`."""
        from ... import presets

        return presets.MODEL_TYPES.get(self.name)
