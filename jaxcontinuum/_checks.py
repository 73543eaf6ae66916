"""Checks of parameter and actuation values, where the values are known.

Models check their fields in `__check_init__`; under `jit`, `vmap` or `grad` a field may
be a tracer, whose value is checked later, in `check_actuation`, by `runtime_check`: a
`ValueError` at once where the value is known, else a check compiled into the program
(`eqx.error_if`). With the caches on (`enable_cache`), `solve` checks concrete inputs
before it compiles and leaves the compiled checks out (`compiled_checks("off")`), so
that a bad input fails in milliseconds and the program holds no host callback (which no
compilation cache can store); `enable_cache` also sets `set_compiled_checks("nan")`, so
that the checks that must be compiled give NaN instead of raising.
"""

import contextlib
import contextvars

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

_MODES = ("raise", "nan", "off")
# The mode of compiled checks: this trace's (`compiled_checks`), else the process's.
_TRACE_MODE: contextvars.ContextVar = contextvars.ContextVar("jaxcontinuum_compiled_checks", default=None)
_PROCESS_MODE = "raise"


def set_compiled_checks(mode: str) -> None:
    """How checks compiled into a program handle a bad value, from now on in this
    process: `"raise"` (the default: an error when the program runs) or `"nan"` (the
    checked value becomes NaN, so the solve fails with an honest result code: the mode in
    which a program can be stored by a compilation cache)."""
    global _PROCESS_MODE
    if mode not in ("raise", "nan"):
        raise ValueError(f"set_compiled_checks: mode must be 'raise' or 'nan', got {mode!r}.")
    _PROCESS_MODE = mode


def compiled_checks_mode() -> str:
    """The mode `runtime_check` compiles checks in now (see `set_compiled_checks`)."""
    return _TRACE_MODE.get() or _PROCESS_MODE


@contextlib.contextmanager
def compiled_checks(mode: str):
    """Within the block, compiled checks use `mode` (`"raise"`, `"nan"` or `"off"`: left
    out, for inputs already checked). Set it inside a traced function whose static
    arguments determine `mode`, so that a cached trace never has the wrong one."""
    if mode not in _MODES:
        raise ValueError(f"compiled_checks: mode must be one of {_MODES}, got {mode!r}.")
    token = _TRACE_MODE.set(mode)
    try:
        yield
    finally:
        _TRACE_MODE.reset(token)


def namespace(*xs):
    """NumPy where every one of `xs` is concrete (a check then costs microseconds, not an
    eager JAX operation each), else `jax.numpy`."""
    return np if is_concrete(*xs) else jnp


def runtime_check(x, bad, msg: str, value=None):
    """`x`, after checking that `bad` is False everywhere: where `bad` is known now, a
    `ValueError` with `msg` (and `value`, where given); where it is traced, a check
    compiled into the program (`eqx.error_if`, in the mode of `compiled_checks_mode`)."""
    if is_concrete(bad):
        if np.any(np.asarray(bad)):
            raise ValueError(msg if value is None or not is_concrete(value) else f"{msg} Got {np.asarray(value)}.")
        return x
    mode = compiled_checks_mode()
    if mode == "off":
        return x
    # "raise" is equinox's default, which respects an explicit `EQX_ON_ERROR`.
    return eqx.error_if(x, bad, msg, on_error="default" if mode == "raise" else mode)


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
