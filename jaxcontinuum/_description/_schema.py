"""The JSON Schema of robot descriptions, shipped with the package (`robot.schema.json`
beside this module), for editors and for `jsonschema`."""

import functools
import json
from pathlib import Path

SCHEMA_PATH = Path(__file__).with_name("robot.schema.json")


@functools.cache
def schema() -> dict:
    """The JSON Schema (draft 2020-12) of a robot description, as a dictionary."""
    return json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))


# ---- the schema from the format's own tables ---------------------------------------------


def build_schema() -> dict:
    """The schema from the format's key tables (`_rod.py`, `_flat.py`, `_units.py`);
    the shipped file is this, written once (a test checks they agree)."""
    from . import _flat, _rod, _units

    def q(dim, desc):
        return {"$ref": f"#/$defs/{dim}", "description": f"{desc} [{_units.SI[dim] or '-'}]"}

    def quantity(dim):
        units = [u for u in _units.UNITS[dim] if u]
        number = r"[-+]?(([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?|inf|nan)"
        tail = "" if not units else r"(\s+(" + "|".join(u.replace("^", r"\^") for u in units) + r"))?"
        text = "a number in SI units" + (
            f", or a string '<number> <unit>' with a unit among {', '.join(units)}" if units else ""
        )
        return {
            "description": text,
            "oneOf": [{"type": "number"}, {"type": "string", "pattern": r"^\s*" + number + tail + r"\s*$"}],
        }

    def vec(dim, desc, n=3):
        return {"description": desc, "type": "array", "items": q(dim, desc), "minItems": n, "maxItems": n}

    def arr(dim, desc):
        item = q(dim, desc)
        return {"description": desc, "anyOf": [item, {"type": "array", "items": {"anyOf": [item, {"type": "array"}]}}]}

    def closed(props, required=()):
        return {"type": "object", "properties": props, "required": list(required), "additionalProperties": False}

    numerics = closed(
        {
            "steps_per_disk": {
                "description": "fixed integration steps per disk interval (one, or one per flexible segment)",
                "anyOf": [
                    {"type": "integer", "minimum": 1},
                    {"type": "array", "items": {"type": "integer", "minimum": 1}},
                ],
            },
            "integrator": {
                "type": "string",
                "description": "'RK4' (default) or an explicit diffrax solver's name, e.g. 'Tsit5'",
            },
            "disk_gravity": {"enum": ["discrete", "averaged"]},
            "interface_iterations": {"type": "integer", "minimum": 0, "maximum": 100},
            "interface_derivative": {"enum": ["implicit", "iterations"]},
            "pass_through_loads": {"type": "boolean"},
            "vector_field": {"enum": ["auto", "matrix", "components"]},
            "guess_iterations": {"type": "integer", "minimum": 0},
        }
    )
    disks = closed(
        {
            "count": {"type": "integer", "minimum": 1},
            "spacing": q("length", "disk spacing (alternative to count)"),
            "mass": q("mass", "mass of each disk"),
            "radius": q("length", "outer radius of the disks"),
            "thickness": q("length", "disk thickness (with density, instead of mass)"),
            "density": q("density", "disk material density (with thickness)"),
        }
    )
    segment = {
        "type": "object",
        "additionalProperties": False,
        "properties": {
            "kind": {"enum": ["flexible", "rigid"]},
            "name": {"type": "string"},
            "length": q("length", "arc length"),
            "youngs_modulus": q("modulus", "Young's modulus E"),
            "shear_modulus": q("modulus", "shear modulus G"),
            "poisson_ratio": q("dimensionless", "Poisson's ratio (G = E / (2 (1 + nu)))"),
            "outer_radius": q("length", "backbone outer radius"),
            "inner_radius": q("length", "backbone inner radius (0: solid)"),
            "density": q("density", "backbone density"),
            "precurvature": vec("curvature", "body-frame curvature of the unloaded segment"),
            "disks": disks,
            "mass": q("mass", "mass of a rigid segment"),
            "center_of_mass": vec("length", "centre of mass of a rigid segment, in its start frame"),
        },
        "required": ["length"],
    }
    tendon_props = {
        "name": {"type": "string"},
        "angle": q("angle", "angle of the tendon's hole about the backbone, from the base x axis"),
        "radius": q("length", "distance of the hole from the backbone"),
        "offset": vec("length", "offset vector (x, y, 0) in the disk frame"),
        "twist_rate": q("curvature", "helical routing: rate of the angle along the arc"),
        "helix_pitch": q("length", "helical routing: length of one turn"),
        "ends_at": {
            "anyOf": [{"type": "integer", "minimum": 1}, {"type": "string"}],
            "description": "the segment it is fixed at the end of: its number (1 = the first from the base) or name",
        },
        "max_tension": q("force", "upper end of the tension range (workspace sampling)"),
    }
    disp = {
        "stiffness": q("stiffness", "axial stiffness of the cable"),
        "zero_offset": q("length", "stretch at zero command"),
        "friction": q("dimensionless", "lumped capstan exponent"),
        "internal_friction": q("dimensionless", "capstan coefficient inside the robot, per radian of bend"),
        "controlled": {"type": "boolean"},
    }
    shaft = {
        "static_friction": q("force", "guide tube static friction"),
        "friction_coefficient": q("dimensionless", "guide tube friction coefficient"),
        "wrap_angle": q("angle", "guide tube wrap angle"),
    }

    def tendons(extra):
        return {"type": "array", "items": closed({**tendon_props, **extra}, ["ends_at"])}

    wrist = closed(
        {
            **{k: q(d, k) for k, d in _rod.WRIST.items()},
            "center_of_mass": vec("length", "wrist centre of mass"),
            "twist_sign": {"enum": [1, -1]},
        },
        [k for k in _rod.WRIST if k != "mass"],
    )
    common = {
        "format": {"const": "jaxcontinuum-robot"},
        "version": {"const": 2},
        "kind": {"type": "string", "description": "the preset whose load cases the command line uses"},
        "advanced": {"type": "object", "description": "what the vocabulary cannot say: 'path' = module-tree value"},
    }
    rod_common = {
        "gravity": vec("acceleration", "gravitational acceleration in the base frame"),
        "tip": closed(
            {
                "mass": q("mass", "tip body mass"),
                "center_of_mass": vec("length", "tip body centre of mass, in the tip frame"),
            }
        ),
        "segments": {"type": "array", "items": segment, "minItems": 1},
        "tendon_pattern": closed(
            {
                "radius": q("length", "radius of every hole"),
                "twist": {"type": "array", "items": q("angle", "turn of each group")},
                "per_group": {"type": "integer", "minimum": 1},
            },
            ["radius", "twist"],
        ),
        "numerics": numerics,
    }
    variants = [
        closed(
            {**common, "family": {"const": "tendon"}, **rod_common, "tendons": tendons({})},
            ["format", "version", "family", "segments", "tendons"],
        ),
        closed(
            {**common, "family": {"const": "tendon-displacement"}, **rod_common, "tendons": tendons(disp)},
            ["format", "version", "family", "segments", "tendons"],
        ),
        closed(
            {**common, "family": {"const": "shaft"}, **rod_common, "shafts": tendons(shaft), "wrist": wrist},
            ["format", "version", "family", "segments", "shafts", "wrist"],
        ),
    ]
    for fam, (cls, fields, num) in _flat.FAMILIES.items():

        def field(name, dim):
            simple = {"int": {"type": "integer"}, "bool": {"type": "boolean"}, "str": {"type": "string"}}
            if dim in simple:
                return simple[dim]
            if dim == "pairs":
                pair = {"type": "array", "items": {"type": "integer"}, "minItems": 2, "maxItems": 2}
                return {"type": "array", "items": pair}
            return arr(dim, name)

        design = closed(
            {k: field(k, d) for k, d in fields.items() if k not in num}, sorted(_flat._required(cls) - set(num))
        )
        nums = closed({k: field(k, fields[k]) for k in num})
        variants.append(
            closed(
                {**common, "family": {"const": fam}, fam: design, "numerics": nums},
                ["format", "version", "family", fam],
            )
        )
    schema = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://jaxcontinuum.invalid/robot.schema.json",
        "title": "jaxcontinuum robot description (version 2)",
        "description": "A robot in the field's vocabulary; SI units, or strings '<number> <unit>' (docs: robot files).",
        "oneOf": variants,
        "$defs": {dim: quantity(dim) for dim in _units.UNITS},
    }
    return schema


def write_schema() -> None:
    """Rewrite the shipped schema from `build_schema` (after a change of the format)."""
    SCHEMA_PATH.write_text(json.dumps(build_schema(), indent=1) + "\n", encoding="utf-8")
