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
