"""Robot files (TOML or JSON) and exports of shapes to the formats other codes read.

A robot file is a *robot description*: a document in the field's vocabulary (segments
with their length, material and disks; tendons by name with their angle, radius and the
segment they end at; the tip body; gravity; the other families' own tables), in SI
units or with unit strings (`"200 mm"`), and an optional `[numerics]` table:

    format = "jaxcontinuum-robot"
    version = 2
    family = "tendon"
    [[segments]]
    length = "200 mm"
    ...

The format, its units and a full example are in the docs (robot files); its JSON Schema
ships with the package (`robot_schema`). `save_robot` writes every robot of a described
family so that `load_robot` gives it back bit for bit (what the vocabulary cannot say
goes to an `[advanced]` table, never lost).

The module-tree dump of earlier versions (`version = 1`, a `[model]` table holding the
model's `eqx.Module` field by field) is still read, and written with `tree=True` or for
models without a description family: a module is a table with its `type` (the import
path of its class) and `fields`; an array is a table `{array = [...], dtype = "float64"}`;
a tuple is a table `{tuple = [...]}`; `None` is `{none = true}`; numbers, strings and
booleans are themselves. Floats are written with Python's shortest round-trip
representation, so nothing is lost. Files are read through the classes' own
constructors, so a hand-edited file is validated like code. Only classes of
`jaxcontinuum` (and `diffrax` solvers) are loaded: a file cannot make the loader import
anything else. Arrays are float64 or float32 (int32, int64 and bool where a model holds
indices or flags); a `kind` that names a preset needs a model of that preset's class
(`jaxcontinuum.presets.MODEL_TYPES`).
"""

import dataclasses
import importlib
import inspect
import json
import math
import re
from pathlib import Path

import equinox as eqx
import jax
import numpy as np
import tomllib

from ._files import AtomicFile as _AtomicFile, write_atomic as _write_atomic

FORMAT = "jaxcontinuum-robot"
VERSION = 1
_ALLOWED_MODULES = ("jaxcontinuum.", "diffrax.")
# The dtypes of arrays in a robot file: the models compute in float64 (or float32 without
# x64); float16 would lose the parameters' precision and complex numbers are not physical.
ARRAY_DTYPES = ("float64", "float32", "int64", "int32", "bool")


class RobotFileError(ValueError):
    """A robot file that cannot be read: the message names the file and the key."""


# ---- encoding ------------------------------------------------------------------------


def _encode(value, where: str):
    if isinstance(value, eqx.Module):
        cls = type(value)
        fields = {}
        for f in dataclasses.fields(value):
            if not f.init:
                continue
            fields[f.name] = _encode(getattr(value, f.name), f"{where}.{f.name}")
        return {"type": _class_path(cls), "fields": fields}
    if isinstance(value, (jax.Array, np.ndarray, np.generic)):
        arr = np.asarray(value)
        if str(arr.dtype) not in ARRAY_DTYPES:
            raise ValueError(
                f"{where}: cannot write an array of dtype {arr.dtype} (robot files hold {', '.join(ARRAY_DTYPES)})."
            )
        return {"array": arr.tolist(), "dtype": str(arr.dtype)}
    if isinstance(value, tuple):
        return {"tuple": [_encode(v, f"{where}[{i}]") for i, v in enumerate(value)]}
    if isinstance(value, list):
        return [_encode(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if value is None:
        return {"none": True}
    if isinstance(value, (bool, int, float, str)):
        return value
    if callable(value):
        raise ValueError(
            f"{where} is a Python function ({getattr(value, '__name__', value)!r}); a robot "
            "with custom functions (e.g. CustomRouting) cannot be written to a file."
        )
    raise ValueError(f"{where}: cannot write a value of type {type(value).__name__}.")


def _class_path(cls) -> str:
    """The shortest public import path of `cls`: `jaxcontinuum.rod.TendonRobot`, not
    `jaxcontinuum.rod._robot.TendonRobot`, where a package re-exports it."""
    parts = cls.__module__.split(".")
    best = cls.__module__
    for k in range(len(parts) - 1, 0, -1):
        parent = ".".join(parts[:k])
        try:
            module = importlib.import_module(parent)
        except ImportError:
            break
        if getattr(module, cls.__qualname__, None) is cls:
            best = parent
        else:
            break
    return f"{best}.{cls.__qualname__}"


def _class(path: str, where: str):
    if not path.startswith(_ALLOWED_MODULES):
        raise RobotFileError(
            f"{where}.type = {path!r}: only classes of jaxcontinuum (and diffrax solvers) "
            "can be loaded from a robot file."
        )
    module, _, name = path.rpartition(".")
    try:
        obj = importlib.import_module(module)
        for part in name.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError):
        raise RobotFileError(f"{where}.type = {path!r} is not a known class.") from None
    if not (isinstance(obj, type) and issubclass(obj, eqx.Module)):
        raise RobotFileError(f"{where}.type = {path!r} is not a model class.")
    return obj


def _decode(value, where: str):
    if isinstance(value, dict):
        keys = set(value)
        if keys == {"type", "fields"} or keys == {"type"}:
            cls = _class(value["type"], where)
            fields = value.get("fields", {})
            if not isinstance(fields, dict):
                raise RobotFileError(f"{where}.fields must be a table.")
            known = {f.name for f in dataclasses.fields(cls) if f.init}
            unknown = sorted(set(fields) - known)
            if unknown:
                raise RobotFileError(
                    f"{where}.fields has unknown key(s) {', '.join(map(repr, unknown))} for "
                    f"{cls.__name__}; its fields are: {', '.join(sorted(known))}."
                )
            kwargs = {k: _decode(v, f"{where}.fields.{k}") for k, v in fields.items()}
            try:
                inspect.signature(cls).bind(**kwargs)
            except TypeError as e:
                raise RobotFileError(f"{where}: {cls.__name__}: {e}.") from None
            try:
                return cls(**kwargs)
            except (ValueError, TypeError, OverflowError) as e:  # OverflowError: an int beyond float
                raise RobotFileError(f"{where}: {e}") from None
        if "array" in keys and keys <= {"array", "dtype"}:
            dtype = value.get("dtype", "float64")
            if dtype not in ARRAY_DTYPES:
                raise RobotFileError(f"{where}.dtype = {dtype!r} is not one of {', '.join(ARRAY_DTYPES)}.")
            try:
                return np.asarray(value["array"], dtype=np.dtype(dtype))
            except (TypeError, ValueError, OverflowError) as e:
                raise RobotFileError(f"{where}: not an array of {dtype}: {e}.") from None
        if keys == {"tuple"}:
            items = value["tuple"]
            if not isinstance(items, list):
                raise RobotFileError(f"{where}.tuple must be a list.")
            return tuple(_decode(v, f"{where}[{i}]") for i, v in enumerate(items))
        if keys == {"none"}:
            return None
        raise RobotFileError(
            f"{where} is a table with keys {sorted(keys)}; expected a model "
            "({type, fields}), an array ({array, dtype}), a tuple ({tuple}) or {none}."
        )
    if isinstance(value, list):
        # A plain list: a tuple of whatever it holds (array fields convert it themselves).
        return tuple(_decode(v, f"{where}[{i}]") for i, v in enumerate(value))
    if isinstance(value, int) and not isinstance(value, bool):
        try:
            float(value)
        except OverflowError:
            raise RobotFileError(f"{where} is an integer of {len(str(abs(value)))} digits, beyond float64.") from None
    return value


# ---- TOML writing (the standard library only reads TOML) -------------------------------

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        text = repr(value)  # shortest round-trip form, e.g. 1e-09, 0.2, 54000000000.0
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(type(value))


def _is_model(value) -> bool:
    return isinstance(value, dict) and "type" in value and "fields" in value


def _toml_table(lines: list, path: str, table: dict):
    """Writes `table` under header `path`: plain values first, then sub-models as their
    own tables (tuples of models as arrays of tables), so files stay readable."""
    simple = {}
    nested = {}
    for key, value in table.items():
        if _is_model(value):
            nested[key] = ("table", value)
        elif (
            isinstance(value, dict)
            and set(value) == {"tuple"}
            and value["tuple"]
            and all(_is_model(v) for v in value["tuple"])
        ):
            nested[key] = ("tuple_of_models", value["tuple"])
        else:
            simple[key] = value
    for key, value in simple.items():
        lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, (how, value) in nested.items():
        sub = f"{path}.{_toml_key(key)}"
        if how == "table":
            _toml_model(lines, sub, value)
        else:
            # A tuple of models: `key.tuple` is an array of tables.
            for item in value:
                lines.append("")
                lines.append(f"[[{sub}.tuple]]")
                lines.append(f"type = {_toml_value(item['type'])}")
                _toml_fields(lines, f"{sub}.tuple", item["fields"], in_array=True)


def _toml_fields(lines, path, fields, in_array=False):
    # Inside an array of tables, a sub-table header refers to the array's last element.
    lines.append("")
    lines.append(f"[{path}.fields]")
    _toml_table(lines, f"{path}.fields", fields)


def _toml_model(lines, path, model):
    lines.append("")
    lines.append(f"[{path}]")
    lines.append(f"type = {_toml_value(model['type'])}")
    _toml_fields(lines, path, model["fields"])


def _to_toml(doc: dict) -> str:
    lines = [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in doc.items() if k != "model"]
    _toml_model(lines, "model", doc["model"])
    return "\n".join(lines) + "\n"


# ---- public --------------------------------------------------------------------------


def _format(path: Path, fmt: str | None) -> str:
    fmt = fmt or path.suffix.lstrip(".").lower()
    if fmt not in ("toml", "json"):
        raise ValueError(
            f"cannot tell the format of {str(path)!r}: give a .toml or .json file name (or format='toml' / 'json')."
        )
    return fmt


def robot_document(robot: eqx.Module, kind: str | None = None) -> dict:
    """The module-tree dump of `robot` as a dictionary (`save_robot(..., tree=True)`)."""
    if kind is None:
        kind = _kind_of(robot)
    return {"format": FORMAT, "version": VERSION, "kind": kind, "model": _encode(robot, "model")}


def describe_robot(robot: eqx.Module, kind: str | None = None) -> dict:
    """The robot description of `robot` as a dictionary (what `save_robot` writes).

    **Arguments:**

    - `robot`: a `TendonRobot`, `DisplacementControlledRobot`, `ShaftDrivenRobot`,
      `TakoBot`, `MinirII` or `VertebraRobot`.
    - `kind`: the preset whose load cases the command line uses (default: the first preset
      of the same model class).

    **Returns:** the document (SI numbers, or unit strings that read back exactly);
    `build_robot` of it gives `robot` bit for bit. A `ValueError` for other models.
    """
    from ._description import describe_robot as describe

    return describe(robot, kind)


def build_robot(doc: dict, source: str = "<description>"):
    """The robot of a parsed robot description; returns `(robot, kind)`.

    Raises `RobotFileError` naming `source`, the key with its table path (e.g.
    `segments[1].disks.count`) and what was expected.
    """
    from ._description import build_robot as build

    return build(doc, source)


def robot_schema() -> dict:
    """The JSON Schema (draft 2020-12) of robot descriptions, shipped with the package
    (`jaxcontinuum/_description/robot.schema.json`), e.g. for an editor or `jsonschema`."""
    from ._description import schema

    return schema()


def _kind_of(robot) -> str:
    from . import presets

    for name, model_type in presets.MODEL_TYPES.items():
        if isinstance(robot, model_type):
            return name
    raise ValueError(
        f"no preset drives a {type(robot).__name__}; pass kind= (the preset whose load "
        f"cases apply), one of: {', '.join(sorted(presets.PRESETS))}."
    )


def save_robot(robot: eqx.Module, path, kind: str | None = None, format: str | None = None, tree: bool = False) -> Path:
    """Write `robot` to a TOML or JSON robot file (chosen by the suffix, or `format`).

    **Arguments:**

    - `robot`: any model of the library (an `eqx.Module`); functions inside it (e.g. a
      `CustomRouting`) cannot be written and raise `ValueError`.
    - `path`: the file to write (`.toml` or `.json`).
    - `kind`: the preset whose load cases and outputs the command line uses with this
      robot (default: the first preset of the same model class, e.g. `"rao2021"` for any
      `TendonRobot`).
    - `tree`: write the module-tree dump instead of the description (the only form of
      models without a description family, e.g. a `MountedModel`).

    **Returns:** the path written.
    """
    path = Path(path)
    text = robot_text(robot, _format(path, format), kind, tree=tree)
    _write_atomic(path, text)
    return path


def robot_text(robot: eqx.Module, format: str, kind: str | None = None, tree: bool = False) -> str:
    """The text of the robot file `save_robot` writes, in `format` `"toml"` or `"json"`."""
    from ._description import describable, to_toml

    if format not in ("toml", "json"):
        raise ValueError(f"format must be 'toml' or 'json', got {format!r}.")
    described = not tree and describable(robot)
    doc = describe_robot(robot, kind) if described else robot_document(robot, kind)
    if format == "json":
        try:
            return json.dumps(doc, indent=1, allow_nan=False) + "\n"
        except ValueError:
            raise ValueError("the robot has non-finite parameters, which JSON cannot hold; use TOML.") from None
    return to_toml(doc) if described else _to_toml(doc)


def read_document(path, format: str, error: type[Exception] = ValueError):
    """The parsed content of a UTF-8 TOML or JSON file; every way it can fail to parse (an
    unreadable file, bytes that are not UTF-8, bad syntax, integers of more than 4300
    digits, nesting deeper than the parser recurses) raises `error` naming the file."""
    path = Path(path)
    name = "TOML" if format == "toml" else "JSON"
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as e:
        raise error(f"cannot read {str(path)!r}: {e.strerror}.") from None
    except UnicodeDecodeError as e:
        raise error(f"{str(path)!r} is not UTF-8 text (byte {e.start}: {e.object[e.start : e.start + 1]!r}).") from None
    try:
        return tomllib.loads(text) if format == "toml" else json.loads(text)
    except RecursionError:
        raise error(f"{str(path)!r} is not valid {name}: nested too deeply.") from None
    except ValueError as e:  # TOMLDecodeError, JSONDecodeError, over-long integers
        raise error(f"{str(path)!r} is not valid {name}: {e}.") from None


def read_robot_document(path, format: str | None = None) -> dict:
    """Parse a robot file into its dictionary (no model built); errors name the line. A
    description is told from a module-tree dump by its keys (`family`, not `model`)."""
    from ._description import is_description

    path = Path(path)
    fmt = _format(path, format)
    doc = read_document(path, fmt, RobotFileError)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise RobotFileError(f'{str(path)!r} is not a robot file: it needs format = "{FORMAT}".')
    if is_description(doc):
        return doc
    if doc.get("version") != VERSION:
        raise RobotFileError(
            f"{str(path)!r}: version {doc.get('version')!r} is not supported (2: a description with a "
            f"'family'; {VERSION}: a module-tree dump with a 'model')."
        )
    for key in ("kind", "model"):
        if key not in doc:
            raise RobotFileError(f"{str(path)!r} is missing the key {key!r}.")
    unknown = sorted(set(doc) - {"format", "version", "kind", "model"})
    if unknown:
        raise RobotFileError(f"{str(path)!r} has unknown top-level key(s) {', '.join(map(repr, unknown))}.")
    return doc


def load_robot(path, format: str | None = None):
    """Read a robot file (a description, or a module-tree dump); returns `(robot, kind)`.

    Raises `RobotFileError` (a `ValueError`) naming the file and the key at fault.
    """
    from ._description import is_description

    doc = read_robot_document(path, format)
    if is_description(doc):
        try:
            return build_robot(doc, repr(str(path)))
        except RecursionError:
            raise RobotFileError(f"{str(path)!r}: nested too deeply.") from None
    model = doc["model"]
    if not _is_model(model) and not (isinstance(model, dict) and set(model) == {"type"}):
        raise RobotFileError(f"{str(path)!r}: 'model' must be a table with 'type' and 'fields'.")
    try:
        robot = _decode(model, "model")
    except RobotFileError as e:
        raise RobotFileError(f"{str(path)!r}: {e}") from None
    except RecursionError:  # lists nested deeper than the decoder recurses
        raise RobotFileError(f"{str(path)!r}: 'model' is nested too deeply.") from None
    kind = doc["kind"]
    if not isinstance(kind, str):
        raise RobotFileError(f"{str(path)!r}: kind = {kind!r} must be a string (a preset's name).")
    from . import presets

    expected = presets.MODEL_TYPES.get(kind)
    if expected is not None and not isinstance(robot, expected):
        raise RobotFileError(
            f"{str(path)!r}: kind = {kind!r} needs a {_class_path(expected)} model; "
            f"model.type is {_class_path(type(robot))}."
        )
    return robot, kind


# ---- exports of shapes ---------------------------------------------------------------


def frames_to_text(frames) -> str:
    """A `(n, 4, 4)` stack of homogeneous frames as the 4 x 4n text layout of
    tdcr-modeling and CRVisToolkit: four rows, the frames side by side, whitespace
    separated, positions in the unit of `frames` (m here)."""
    frames = np.asarray(frames, dtype=float)
    if frames.ndim != 3 or frames.shape[1:] != (4, 4):
        raise ValueError(f"frames must have shape (n, 4, 4), got {frames.shape}.")
    block = np.concatenate(list(frames), axis=1)  # (4, 4n)
    return "\n".join(" ".join(repr(float(x)) for x in row) for row in block) + "\n"


def text_to_frames(text: str) -> np.ndarray:
    """Inverse of `frames_to_text`: the 4 x 4n layout back to `(n, 4, 4)`."""
    block = np.array([[float(x) for x in line.split()] for line in text.strip().splitlines()])
    if block.ndim != 2 or block.shape[0] != 4 or block.shape[1] % 4:
        raise ValueError(f"expected 4 rows of 4n numbers, got shape {block.shape}.")
    return block.reshape(4, -1, 4).transpose(1, 0, 2)


def save_frames(frames, path) -> Path:
    """Write disk frames `(n, 4, 4)` as `.npy` (the stack) or `.txt` (4 x 4n layout)."""
    path = Path(path)
    if path.suffix == ".npy":
        frames = np.asarray(frames, dtype=float)
        if frames.ndim != 3 or frames.shape[1:] != (4, 4):
            raise ValueError(f"frames must have shape (n, 4, 4), got {frames.shape}.")
        with _AtomicFile(path, "wb") as f:
            np.save(f, frames)
    elif path.suffix == ".txt":
        _write_atomic(path, frames_to_text(frames))
    else:
        raise ValueError(f"{str(path)!r}: give a .npy or .txt file name.")
    return path


def save_backbone_csv(positions, path, arclength=None) -> Path:
    """Write a backbone curve `(k, 3)` [m] as CSV with header `s_m,x_m,y_m,z_m` (or
    `x_m,y_m,z_m` without `arclength`)."""
    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"positions must have shape (k, 3), got {positions.shape}.")
    cols, header = [positions], "x_m,y_m,z_m"
    if arclength is not None:
        arclength = np.asarray(arclength, dtype=float)
        if arclength.shape != (positions.shape[0],):
            raise ValueError(f"arclength must have shape ({positions.shape[0]},), got {arclength.shape}.")
        cols, header = [arclength[:, None], positions], "s_m," + header
    np.savetxt(path, np.concatenate(cols, axis=1), delimiter=",", header=header, comments="", fmt="%.17g")
    return Path(path)


__all__ = [
    "build_robot",
    "describe_robot",
    "frames_to_text",
    "load_robot",
    "RobotFileError",
    "save_backbone_csv",
    "save_frames",
    "robot_schema",
    "robot_text",
    "save_robot",
    "text_to_frames",
]
