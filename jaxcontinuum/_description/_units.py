"""Quantities in robot descriptions: a plain number in SI units, or a string of a number
and a unit (`"200 mm"`, `"54 GPa"`, `"90 deg"`) from a short list per quantity.

Each quantity of the format has one dimension (`length`, `angle`, ...) and accepts only
that dimension's units, so a unit string is never ambiguous (`"5 m"` is refused where a
mass is expected). Decimal prefixes are applied as exact integer products or quotients
(`"0.7 mm"` is `0.7 / 1000`, correctly rounded); degrees as `numpy.deg2rad`.
"""

import math

import numpy as np

# unit -> (power of ten, or "deg") per dimension; the first unit is the SI one.
UNITS: dict[str, dict[str, int | str]] = {
    "length": {"m": 0, "cm": -2, "mm": -3, "um": -6},
    "angle": {"rad": 0, "deg": "deg"},
    "modulus": {"Pa": 0, "kPa": 3, "MPa": 6, "GPa": 9},
    "mass": {"kg": 0, "g": -3, "mg": -6},
    "force": {"N": 0, "mN": -3},
    "density": {"kg/m^3": 0, "g/cm^3": 3},
    "acceleration": {"m/s^2": 0},
    "stiffness": {"N/m": 0, "N/mm": 3},
    "curvature": {"1/m": 0, "rad/m": 0},
    "rotational_stiffness": {"N m/rad": 0, "N mm/rad": -3},
    "flexural_rigidity": {"N m^2": 0},
    "volume": {"m^3": 0, "cm^3": -6, "mm^3": -9},
    "dimensionless": {"": 0},
}
SI = {dim: next(iter(units)) for dim, units in UNITS.items()}
# The units the writer tries for each dimension, in order (the first that gives back the
# same float is written; otherwise the plain SI number).
PREFERRED = {"length": "mm", "angle": "deg", "modulus": "GPa", "mass": "g"}


class QuantityError(ValueError):
    """A value that is not a quantity of the expected dimension (the message says what)."""


def expected(dim: str) -> str:
    """In words, what a quantity of `dim` may be, for error messages."""
    if dim == "dimensionless":
        return "a number (dimensionless)"
    units = ", ".join(repr(u) for u in UNITS[dim])
    example = {"length": "200 mm", "angle": "90 deg", "modulus": "54 GPa", "mass": "2 g"}.get(dim)
    tail = f', e.g. "{example}"' if example else ""
    return f"a number in {SI[dim]} or a string with a unit among {units}{tail}"


def _apply(x: float, unit) -> float:
    if unit == "deg":
        return float(np.deg2rad(x))
    if unit >= 0:
        return x * 10**unit
    return x / 10**-unit


def parse(value, dim: str) -> float:
    """The SI float of `value` (a number, or `"<number> <unit>"`); `QuantityError` otherwise."""
    if isinstance(value, bool):
        raise QuantityError(f"must be {expected(dim)}; got the boolean {str(value).lower()}")
    if isinstance(value, (int, float)):
        try:
            return float(value)
        except OverflowError:
            raise QuantityError(f"must be {expected(dim)}; got an integer beyond float64") from None
    if not isinstance(value, str):
        raise QuantityError(f"must be {expected(dim)}; got {type(value).__name__} {value!r}")
    number, _, unit = value.strip().partition(" ")
    unit = unit.strip()
    try:
        x = float(number)
    except ValueError:
        raise QuantityError(f"must be {expected(dim)}; got {value!r}, whose number {number!r} is not one") from None
    units = UNITS[dim]
    if unit not in units and not (unit == "" and dim != "dimensionless"):
        hint = next((d for d, us in UNITS.items() if unit in us and d != dim), None)
        also = f" ({unit!r} is a unit of {hint.replace('_', ' ')})" if hint else ""
        raise QuantityError(f"must be {expected(dim)}; got {value!r}: unknown unit {unit!r}{also}")
    return _apply(x, units.get(unit, 0))


def parse_array(value, dim: str, shape=None) -> np.ndarray:
    """A float64 array of quantities (nested lists of numbers or unit strings)."""
    if isinstance(value, list):
        items = [parse_array(v, dim) for v in value]
        if items and len({a.shape for a in items}) != 1:
            raise QuantityError("must be a rectangular array (nested lists of equal lengths)")
        out = np.stack(items) if items else np.zeros((0,))
    else:
        out = np.asarray(parse(value, dim), dtype=np.float64)
    if shape is not None and out.shape != tuple(shape):
        raise QuantityError(f"must have shape {tuple(shape)} ({expected(dim)} each); got shape {out.shape}")
    return out


def _number(x: float):
    """`x` for a TOML or JSON file: a float, or a string for non-finite values (JSON has none)."""
    if math.isfinite(x):
        return x
    return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")


def format_quantity(x, dim: str):
    """`x` [SI] in the writer's preferred unit where that reads back to the same float
    (`0.2 -> "200 mm"`), else the plain SI number."""
    x = float(x)
    unit = PREFERRED.get(dim)
    if unit is not None and math.isfinite(x) and x != 0:
        code = UNITS[dim][unit]
        y = float(np.rad2deg(x)) if code == "deg" else x / 10**code if code >= 0 else x * 10**-code
        for digits in (6, 9, 12, 15, 17):
            candidate = float(f"{y:.{digits}g}")
            if _apply(candidate, code) == x:
                return f"{candidate!r} {unit}".replace(".0 ", " ")
    return _number(x)


def format_array(x, dim: str):
    """Nested lists of `format_quantity` values."""
    x = np.asarray(x)
    if x.ndim == 0:
        return format_quantity(x, dim)
    return [format_array(v, dim) for v in x]
