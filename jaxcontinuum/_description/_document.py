"""A robot description: the document of one robot, in the field's vocabulary.

    format = "jaxcontinuum-robot"
    version = 2
    family = "tendon"        # tendon, tendon-displacement, shaft, takobot, minir, vertebra
    kind = "rao2021"         # optional: the preset whose load cases the command line uses

then the family's tables (`_rod.py`, `_flat.py`), an optional `[numerics]` table, and an
optional `[advanced]` table: what the vocabulary cannot say, as `"path" = value` in the
module-tree encoding of `jaxcontinuum.io`, applied over the described model. The writer
fills `[advanced]` with every field where the described model differs from the robot, so
that reading a written description gives back the robot bit for bit.
"""

import dataclasses
import re

import equinox as eqx
import jax
import numpy as np

from ._flat import build_flat, describe_flat, FAMILIES, FAMILY_OF
from ._rod import build_rod
from ._rod_describe import describe_rod
from ._tables import DescriptionError, Table

FORMAT = "jaxcontinuum-robot"
VERSION = 2
ROD_FAMILIES = ("tendon", "tendon-displacement", "shaft")
FAMILY_NAMES = ROD_FAMILIES + tuple(FAMILIES)
TOP_KEYS = ("format", "version", "family", "kind", "numerics", "advanced")


def _rod_classes():
    from ..rod import DisplacementControlledRobot, ShaftDrivenRobot, TendonRobot

    return (TendonRobot, DisplacementControlledRobot, ShaftDrivenRobot)


def describable(robot) -> bool:
    """Whether `robot`'s class has a description family."""
    return type(robot) in _rod_classes() or type(robot) in FAMILY_OF


# ---- differences between two models -------------------------------------------------------


def _same(a, b) -> bool:
    if isinstance(a, (jax.Array, np.ndarray, np.generic)):
        if not isinstance(b, (jax.Array, np.ndarray, np.generic)):
            return False
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    try:
        return bool(a == b) and type(a) is type(b)
    except (ValueError, TypeError):
        return False


def differences(a, b, path="") -> list[str]:
    """The paths (`"segments[1].routing"`) of the fields where model `b` differs from `a`,
    as deep as both have the same structure there."""
    if isinstance(a, eqx.Module) and type(a) is type(b):
        out = []
        for f in dataclasses.fields(a):
            if f.init:
                out += differences(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}" if path else f.name)
        return out
    if isinstance(a, tuple) and isinstance(b, tuple) and len(a) == len(b) and any(isinstance(x, eqx.Module) for x in a):
        out = []
        for i, (x, y) in enumerate(zip(a, b)):
            out += differences(x, y, f"{path}[{i}]")
        return out
    if a is None or b is None:
        return [] if a is None and b is None else [path]
    return [] if _same(a, b) else [path]


_STEP = re.compile(r"([A-Za-z_][A-Za-z_0-9]*)|\[(\d+)\]")


def _steps(path: str):
    steps = []
    for part in path.split("."):
        for m in _STEP.finditer(part):
            steps.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
    return steps


def _get(obj, steps):
    for s in steps:
        obj = obj[s] if isinstance(s, int) else getattr(obj, s)
    return obj


def _replace(obj, overrides: dict):
    """`obj` with each `{steps tuple: value}` of `overrides` put in, rebuilt bottom-up so
    that every constructor sees its final fields at once."""
    if () in overrides:
        return overrides[()]
    groups = {}
    for steps, value in overrides.items():
        groups.setdefault(steps[0], {})[steps[1:]] = value
    if isinstance(obj, tuple):
        items = list(obj)
        for i, sub in groups.items():
            items[i] = _replace(items[i], sub)
        return tuple(items)
    changes = {name: _replace(getattr(obj, name), sub) for name, sub in groups.items()}
    kwargs = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.init}
    kwargs.update(changes)
    return type(obj)(**kwargs)


# ---- public -------------------------------------------------------------------------------


def describe_robot(robot, kind: str | None = None) -> dict:
    """The description of `robot` as a dictionary (what `save_robot` writes): its family's
    tables in SI units (or unit strings where they read back exactly), with whatever the
    vocabulary cannot express in `[advanced]`. Reading it back gives `robot` bit for bit.

    Raises `ValueError` for a model class without a family (see `describable`).
    """
    from .. import io

    if type(robot) in _rod_classes():
        body = describe_rod(robot)
    elif type(robot) in FAMILY_OF:
        body = describe_flat(robot)
    else:
        raise ValueError(f"a {type(robot).__name__} has no robot description family.")
    doc = {"format": FORMAT, "version": VERSION, "family": body.pop("family")}
    doc["kind"] = kind if kind is not None else io._kind_of(robot)
    doc.update(body)
    back = build_robot(doc, "<written description>")[0]
    advanced = {}
    for path in differences(robot, back):
        advanced[path] = io._encode(_get(robot, _steps(path)), path)
    if advanced:
        doc["advanced"] = advanced
        back = build_robot(doc, "<written description>")[0]
        left = differences(robot, back)
        if left:  # cannot happen unless a constructor changes what it is given
            raise ValueError(f"the description of this robot does not read back exactly at {', '.join(left)}.")
    return doc


def build_robot(doc: dict, source: str = "<description>"):
    """The model of a description (a parsed document); returns `(robot, kind)`.

    Raises `DescriptionError` (a `ValueError`) naming `source`, the key with its table
    path, and what was expected.
    """
    from .. import io, presets

    top = Table(doc, "", source)
    top.allowed = set(TOP_KEYS)
    fmt = top.raw("format", required=True)
    if fmt != FORMAT:
        top.fail("format", f"= {fmt!r} must be {FORMAT!r}")
    version = top.raw("version", required=True)
    if version != VERSION:
        top.fail("version", f"= {version!r} is not supported (a description is version {VERSION})")
    family = top.string("family", FAMILY_NAMES, required=True)
    if family in ROD_FAMILIES:
        top.allowed |= {"segments", "gravity", "tip", "tendon_pattern"}
        top.allowed |= {"shafts", "wrist"} if family == "shaft" else {"tendons"}
    else:
        top.allowed |= {family}
    top.done()  # a misspelt table is named before anything is missed for it
    model = build_rod(top, family) if family in ROD_FAMILIES else build_flat(top, family)
    advanced = top.table("advanced")
    if advanced is not None:
        overrides = {}
        for path, value in advanced.data.items():
            steps = tuple(_steps(path))
            try:
                _get(model, steps)
            except (AttributeError, IndexError, TypeError):
                advanced.fail(repr(path)[1:-1], "is not the path of a field of this robot")
            try:
                overrides[steps] = io._decode(value, f"advanced.{path}")
            except io.RobotFileError as e:
                advanced.fail(None, str(e))
        try:
            model = _replace(model, overrides)
        except ValueError as e:
            advanced.fail(None, f"gives an invalid robot: {e}")
        advanced.used |= set(advanced.data)
    kind = top.raw("kind")
    if kind is None:
        kind = io._kind_of(model)
    elif not isinstance(kind, str):
        top.fail("kind", f"= {kind!r} must be a string (a preset's name)")
    expected = presets.MODEL_TYPES.get(kind)
    if expected is not None and not isinstance(model, expected):
        top.fail("kind", f"= {kind!r} needs a robot of family {_family_of_class(expected)!r}, not {family!r}")
    return model, kind


def _family_of_class(cls) -> str:
    names = dict(zip(_rod_classes(), ROD_FAMILIES))
    return names.get(cls) or FAMILY_OF.get(cls, cls.__name__)


def is_description(doc) -> bool:
    """Whether a parsed document is a description (not the module-tree dump, which holds
    a `model` table)."""
    return isinstance(doc, dict) and "family" in doc and "model" not in doc


__all__ = ["DescriptionError"]
