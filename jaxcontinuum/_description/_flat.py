"""The lumped, arc and vertebra families in the description format: one table each
(`[takobot]`, `[minir]`, `[vertebra]`) whose keys are the model's design quantities, as
the classes' docstrings define them (seed 000 Table 1, seed 002 section V, seed 003),
and the options that are numerics in `[numerics]`."""

import inspect

import numpy as np

from ..arc import MinirII
from ..lumped import TakoBot
from ..vertebra import VertebraRobot
from ._tables import Table
from ._units import format_array, parse_array, QuantityError

_L, _A, _M = "length", "angle", "mass"
# family -> (class, {field: dimension, or "int" / "bool" / "str" / "pairs"}, numerics fields)
FAMILIES = {
    "takobot": (
        TakoBot,
        {
            "num_units": "int",
            "num_proximal": "int",
            **{
                k: _L
                for k in (
                    "segment_length",
                    "base_offset",
                    "tip_offset",
                    "reference_slide",
                    "eyelet_radius",
                    "spring_free_length",
                    "spring_solid_length",
                    "pretension_compression",
                    "lead",
                    "slide_min",
                    "slide_max",
                )
            },
            "spring_stiffness": "stiffness",
            "pretension_stiffness": "stiffness",
            "disc_mass": _M,
            "rod_mass": _M,
            "payload": _M,
            "gravity": "acceleration",
            "sliding": "bool",
            "fixed_boundary": "bool",
            "twisting": "bool",
            "tip_twists": "bool",
            "twist_stiffness": "rotational_stiffness",
            "eyelet_friction": "dimensionless",
            "motor_direction": "dimensionless",
            "capstan": "bool",
            "balance": "str",
        },
        ("balance",),
    ),
    "minir": (
        MinirII,
        {
            "lengths": _L,
            "r1": _L,
            "r2": _L,
            "flexural_rigidity": "flexural_rigidity",
            "max_arc_angle": _A,
            "kinematics": "str",
        },
        ("kinematics",),
    ),
    "vertebra": (
        VertebraRobot,
        {
            "lengths": _L,
            "stiffness": "rotational_stiffness",
            "torsional_stiffness": "rotational_stiffness",
            "limits": _A,
            "tendon_offset": _L,
            "tendon_angles": _A,
            "disk_masses": _M,
            "joint_masses": _M,
            "disk_volumes": "volume",
            "joint_volumes": "volume",
            "gravity": "acceleration",
            "fluid_density": "density",
            "friction_coefficient": "dimensionless",
            "friction_decay": "dimensionless",
            "max_tension": "force",
            "twist": "bool",
            "antagonistic_pairs": "pairs",
            "antagonistic": "str",
            "balance": "str",
            "backbone_points": "int",
        },
        ("balance", "backbone_points"),
    ),
}
FAMILY_OF = {cls: name for name, (cls, _, _) in FAMILIES.items()}


def describe_flat(model) -> dict:
    family = FAMILY_OF[type(model)]
    _, fields, numerics = FAMILIES[family]
    design, options = {}, {}
    for name, dim in fields.items():
        value = getattr(model, name)
        if dim == "pairs":
            value = [list(p) for p in value]
        elif dim not in ("int", "bool", "str"):
            value = format_array(np.asarray(value), dim)
        (options if name in numerics else design)[name] = value
    doc = {"family": family, family: design}
    if options:
        doc["numerics"] = options
    return doc


def _required(cls) -> set:
    return {
        p.name
        for p in inspect.signature(cls).parameters.values()
        if p.default is inspect.Parameter.empty and p.kind is not inspect.Parameter.VAR_KEYWORD
    }


def build_flat(doc: Table, family: str):
    cls, fields, numerics = FAMILIES[family]
    design = doc.table(family, required=True, allowed=[k for k in fields if k not in numerics])
    options = doc.table("numerics", allowed=numerics) or Table({}, "numerics", doc.source, numerics)
    kwargs = {}
    required = _required(cls)
    for name, dim in fields.items():
        table = options if name in numerics else design
        if not table.has(name):
            if name in required:
                table.raw(name, required=True)
            continue
        if dim == "int":
            kwargs[name] = table.integer(name)
        elif dim == "bool":
            kwargs[name] = table.boolean(name)
        elif dim == "str":
            kwargs[name] = table.string(name)
        elif dim == "pairs":
            value = table.raw(name)
            if not (isinstance(value, list) and all(isinstance(p, list) and len(p) == 2 for p in value)) or not all(
                isinstance(i, int) and not isinstance(i, bool) for p in value for i in p
            ):
                table.fail(name, f"= {value!r} must be a list of pairs of tendon numbers, e.g. [[0, 3], [1, 2]]")
            kwargs[name] = tuple(tuple(p) for p in value)
        else:
            value = table.raw(name)
            try:
                kwargs[name] = parse_array(value, dim)
            except QuantityError as e:
                table.fail(name, str(e))
    design.done()
    options.done()
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as e:
        design.fail(None, f"does not describe a valid {cls.__name__}: {e}")
