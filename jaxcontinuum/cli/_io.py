"""What every command reads and writes: robots, load cases, JSON arrays, output files,
progress lines."""

import json
from pathlib import Path

import numpy as np

from .._files import AtomicFile as AtomicFile
from .._scheduling import format_seconds as format_seconds, Progress as Progress
from ..io import load_robot, read_document
from ._adapters import ADAPTERS
from ._errors import MAX_ERRORS, UsageError


def robot(name: str):
    """`(robot, adapter, label)` for a preset name or a robot file (.toml / .json)."""
    if name in ADAPTERS:
        adapter = ADAPTERS[name]
        return adapter.build(), adapter, name
    path = Path(name)
    if path.suffix.lower() in (".toml", ".json"):
        if not path.is_file():
            raise UsageError(f"robot file {name!r} does not exist.")
        try:
            model, kind = load_robot(path)
        except ValueError as e:
            raise UsageError(str(e)) from None
        if kind not in ADAPTERS:
            raise UsageError(f"{name!r}: kind = {kind!r} is not a preset; known: {', '.join(sorted(ADAPTERS))}.")
        return model, ADAPTERS[kind], path.name
    raise UsageError(
        f"Unknown preset {name!r}; known presets: {', '.join(sorted(ADAPTERS))} (or give a robot file, .toml or .json)."
    )


def read_json(path):
    """The parsed content of a UTF-8 JSON file; any failure to read or parse it (not
    UTF-8, bad syntax, nesting too deep, a 5000-digit integer) is a usage error."""
    try:
        return read_document(path, "json")
    except ValueError as e:
        raise UsageError(str(e)) from None


def is_number(x) -> bool:
    """A JSON number that a float64 holds: not a bool, not an integer beyond 1.8e308."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        float(x)
    except OverflowError:
        return False
    return True


def not_a_number(x) -> str:
    """Why a JSON value `x` that `is_number` refuses is not a number, for a message."""
    if isinstance(x, int) and not isinstance(x, bool):
        return f"is an integer of {len(str(abs(x)))} digits, beyond float64 (1.8e308)"
    return f"= {short_json(x)} is not a number"


def short_json(value) -> str:
    """`value` as JSON, cut to 40 characters for a message."""
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def json_array(x) -> list:
    """A nested list of floats, with `null` for non-finite entries: strict JSON has no
    NaN or Infinity, and a failed solve may leave some (e.g. an infinite residual)."""
    x = np.asarray(x)
    if x.dtype == bool:
        return x.tolist()  # true / false, not 1.0 / 0.0
    x = x.astype(float)
    obj = x.astype(object)
    obj[~np.isfinite(x)] = None
    return obj.tolist()


def json_float(x):
    x = float(x)
    return x if np.isfinite(x) else None


def vector(case, key, length, index, errors, what):
    """`case[key]` as a float64 vector of `length`, or `None` after appending errors."""
    where = f"cases[{index}].{key}"
    value = case[key]
    if not isinstance(value, list):
        errors.append(f"{where} must be a list of {length} numbers {what}; got {type(value).__name__}.")
        return None
    if len(value) != length:
        errors.append(f"{where} has {len(value)} entries; expected {length} {what}.")
        return None
    bad = [j for j, x in enumerate(value) if not is_number(x)]
    if bad:
        errors.append(f"{where}[{bad[0]}] {not_a_number(value[bad[0]])}.")
        return None
    out = np.asarray(value, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(out))
    if bad.size:
        errors.append(f"{where}[{bad[0]}] = {out[bad[0]]} is not finite.")
        return None
    return out


def read_cases(path, robot, preset, label):
    """The cases of a CASES.json file as `(count, {key: (count, size) float64 array})`,
    checked against the preset's case keys; every problem is listed at once."""
    doc = read_json(path)
    if not isinstance(doc, dict) or "cases" not in doc:
        raise UsageError(f'{str(path)!r} must hold a JSON object {{"cases": [...]}}.')
    cases = doc["cases"]
    if not isinstance(cases, list):
        raise UsageError(f'{str(path)!r}: "cases" must be a list, got {type(cases).__name__}.')

    keys = {k.name: k for k in preset.case_keys}
    names = ", ".join(keys)
    columns = {name: [] for name in keys}
    errors = []
    for i, case in enumerate(cases):
        if not isinstance(case, dict):
            errors.append(f"cases[{i}] must be an object with keys among {names}.")
            continue
        # A misspelt key ("tip_forces") would otherwise silently mean "no tip force".
        unknown = sorted(set(case) - set(keys))
        if unknown:
            errors.append(f"cases[{i}] has unknown key(s) {', '.join(map(repr, unknown))}; allowed: {names}.")
        for name, key in keys.items():
            size = key.length(robot)
            what = f"({key.help}) [{key.unit}]"
            if name not in case:
                if key.default is None:
                    errors.append(f"cases[{i}] is missing {name!r}: {size} value(s) {what}.")
                    columns[name].append(None)
                else:
                    columns[name].append(np.full(size, key.default, dtype=np.float64))
                continue
            if key.scalar:
                value = case[name]
                if not is_number(value):
                    errors.append(f"cases[{i}].{name} {not_a_number(value)}; it must be a finite number {what}.")
                    columns[name].append(None)
                    continue
                if not np.isfinite(value):
                    errors.append(f"cases[{i}].{name} = {json.dumps(value)} must be a finite number {what}.")
                    columns[name].append(None)
                    continue
                x = np.asarray([value], dtype=np.float64)
            else:
                x = vector(case, name, size, i, errors, what)
                if x is None:
                    columns[name].append(None)
                    continue
            if key.minimum is not None and np.any(x < key.minimum):
                j = int(np.flatnonzero(x < key.minimum)[0])
                where = f"cases[{i}].{name}" + ("" if key.scalar else f"[{j}]")
                if key.minimum == 0:
                    errors.append(f"{where} = {x[j]} is negative; {name} must be >= 0 {key.unit} {what}.")
                else:
                    errors.append(f"{where} = {x[j]} is below its minimum {key.minimum:g} {key.unit} {what}.")
                columns[name].append(None)
                continue
            columns[name].append(x)

    if errors:
        shown = errors[:MAX_ERRORS]
        if len(errors) > MAX_ERRORS:
            shown.append(f"... and {len(errors) - MAX_ERRORS} more.")
        raise UsageError(f"invalid cases in {str(path)!r}:\n  " + "\n  ".join(shown))
    arrays = {}
    for name, key in keys.items():
        stacked = np.stack(columns[name]) if cases else np.zeros((0, key.length(robot)))
        arrays[name] = stacked[:, 0] if key.scalar else stacked
    return len(cases), arrays


def actuation(robot, preset, cases, label):
    """The adapter's actuation of `cases`; a `ValueError` is a usage error."""
    try:
        return preset.actuation(robot, cases)
    except ValueError as e:
        raise UsageError(f"{label}: {e}") from None
