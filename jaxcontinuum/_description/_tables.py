"""Reading one table of a robot description, with errors that name the file, the key
with its table path, and what was expected."""

import difflib

import numpy as np

from ..io import RobotFileError
from . import _units


class DescriptionError(RobotFileError):
    """A robot description that cannot be read: the file, the key and what was expected."""


class Table:
    """A table of a description being read: `get` takes its keys one by one, `done`
    refuses any key left over (naming the nearest valid one)."""

    def __init__(self, data, path: str, source: str, allowed=()):
        self.path = path
        self.source = source
        if not isinstance(data, dict):
            self.fail(None, f"must be a table, got {_kind(data)}")
        self.data = data
        self.allowed = set(allowed)
        self.used = set()
        if self.allowed:
            self.done()  # a misspelt key is named before anything is missed for it

    def where(self, key) -> str:
        if key is None:
            return self.path or "the top level"
        return f"{self.path}.{key}" if self.path else key

    def fail(self, key, message):
        raise DescriptionError(f"{self.source}: {self.where(key)} {message.rstrip('.')}.")

    def has(self, key) -> bool:
        self.allowed.add(key)
        return key in self.data

    def raw(self, key, default=None, required=False):
        self.allowed.add(key)
        self.used.add(key)
        if key not in self.data:
            if required:
                self.fail(None, f"is missing the key {key!r}")
            return default
        return self.data[key]

    def quantity(self, key, dim, default=None, required=False, positive=False, nonnegative=False):
        """A float [SI] (or `default` where the key is absent and not `required`)."""
        value = self.raw(key, required=required)
        if value is None:
            return default
        try:
            x = _units.parse(value, dim)
        except _units.QuantityError as e:
            self.fail(key, str(e))
        if not np.isfinite(x) and (positive or nonnegative):
            self.fail(key, f"= {value!r} must be finite")
        if positive and not x > 0:
            self.fail(key, f"= {value!r} must be > 0 ({_units.SI[dim]})")
        if nonnegative and not x >= 0:
            self.fail(key, f"= {value!r} must be >= 0 ({_units.SI[dim]})")
        return x

    def array(self, key, dim, shape=None, default=None, required=False):
        value = self.raw(key, required=required)
        if value is None:
            return default
        try:
            return _units.parse_array(value, dim, shape)
        except _units.QuantityError as e:
            self.fail(key, str(e))

    def integer(self, key, default=None, required=False, minimum=None):
        value = self.raw(key, required=required)
        if value is None:
            return default
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"= {value!r} must be an integer")
        if minimum is not None and value < minimum:
            self.fail(key, f"= {value} must be an integer >= {minimum}")
        return value

    def boolean(self, key, default=None):
        value = self.raw(key)
        if value is None:
            return default
        if not isinstance(value, bool):
            self.fail(key, f"= {value!r} must be true or false")
        return value

    def string(self, key, choices=None, default=None, required=False):
        value = self.raw(key, required=required)
        if value is None:
            return default
        if not isinstance(value, str):
            self.fail(
                key, f"= {value!r} must be a string" + (f", one of {', '.join(map(repr, choices))}" if choices else "")
            )
        if choices is not None and value not in choices:
            self.fail(key, f"= {value!r} must be one of {', '.join(map(repr, choices))}")
        return value

    def table(self, key, required=False, allowed=()):
        value = self.raw(key, required=required)
        if value is None:
            return None
        return Table(value, self.where(key), self.source, allowed)

    def tables(self, key, required=False, allowed=()):
        """An array of tables (`[[key]]`), each a `Table` of `allowed` keys."""
        value = self.raw(key, required=required)
        if value is None:
            return []
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            self.fail(key, f"must be an array of tables ([[{key}]] in TOML), got {_kind(value)}")
        return [Table(v, f"{self.where(key)}[{i}]", self.source, allowed) for i, v in enumerate(value)]

    def done(self):
        """Refuse the keys nobody asked for, suggesting the nearest valid key."""
        unknown = sorted(set(self.data) - self.allowed - self.used)
        if unknown:
            key = unknown[0]
            near = difflib.get_close_matches(key, sorted(self.allowed | self.used), n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            valid = ", ".join(sorted(self.allowed | self.used))
            self.fail(None, f"has an unknown key {key!r}{hint} (valid keys: {valid})")


def _kind(value) -> str:
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "an array"
    return f"{type(value).__name__} {value!r}"
