"""Checks of parameter values at construction, where the values are known.

Models check their fields in `__check_init__`; under `jit`, `vmap` or `grad` a field may
be a tracer, whose value is checked later (by `eqx.error_if` in `check_actuation`).
"""

import jax
import numpy as np


def is_concrete(*xs) -> bool:
    """Whether every one of `xs` has a value now (none is a JAX tracer)."""
    return not any(isinstance(x, jax.core.Tracer) for x in xs)


def concrete(x, dtype=None) -> np.ndarray | None:
    """`x` as a NumPy array, or None where it is traced (then it is checked where its
    value is known)."""
    return np.asarray(x, dtype=dtype) if is_concrete(x) else None


def check_values(owner: str, rule: str, ok, **fields) -> None:
    """`ValueError` naming the field and its value for each concrete field whose values
    are not all `ok` (`ok` maps a NumPy array to booleans; `rule` says it in words)."""
    for name, value in fields.items():
        v = concrete(value)
        if v is not None and not np.all(ok(v)):
            raise ValueError(f"{owner}.{name} must be {rule}, got {v}.")


def check_positive(owner: str, **fields) -> None:
    """`check_values` for fields that must be positive and finite."""
    check_values(owner, "positive and finite", lambda v: np.isfinite(v) & (v > 0), **fields)


def check_nonnegative(owner: str, **fields) -> None:
    """`check_values` for fields that must be >= 0 and finite."""
    check_values(owner, ">= 0 and finite", lambda v: np.isfinite(v) & (v >= 0), **fields)


def check_int(owner: str, name: str, value, minimum: int, maximum: int) -> None:
    """`ValueError` unless `value` is an integer (not a bool) in `[minimum, maximum]`: a
    static count that shapes the traced program, so a float, `True` or a huge value
    would fail late or make tracing run for ever."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{owner}.{name} must be an integer in [{minimum}, {maximum}], got {value!r}.")
    if not minimum <= value <= maximum:
        raise ValueError(f"{owner}.{name} must be an integer in [{minimum}, {maximum}], got {value}.")
