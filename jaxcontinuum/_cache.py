"""Persistent caches, so that a second process reaches its first result in about a
second: JAX's persistent compilation cache and a disk cache of exported (traced and
lowered) programs. `enable_cache` turns both on, for library users and for the command
line alike (which calls it).

JAX's persistent compilation cache skips XLA's compilation on a second run, but not the
tracing and lowering that come before it, which for a rod robot's solve is seconds. This
module stores the lowered program itself with `jax.export`, keyed by everything that
determines it, so that a second run deserialises it, compiles it from the persistent
cache, and runs. `solve` (with concrete inputs) and the batch layer's programs
(`solve_batch`, `iter_solve`, `sweep`, `optimise_trajectory`, through `runner`) use it;
a program traced inside the caller's own `jit` or `grad` gets the compilation cache only.

What makes up the key: the function's name, the versions of Python, jax, jaxlib,
equinox, optimistix, lineax and diffrax, a hash of this package's source files, the
backend, the `jax_enable_x64` flag, the mode of compiled input checks, the pickled
structure of the arguments with every array replaced by its shape and dtype (static
fields, such as a model's integer sizes or a routing function, are part of it), and the
static arguments. Array *values* are not: a robot with other parameters of the same
structure reuses the entry, as `jax.jit` would. Anything that cannot be pickled (e.g. a
lambda in a model's static field) is simply not cached.

An entry holds the serialised `jax.export.Exported` and a pickled skeleton of the output
structure; the directory should be private to the user, like `~/.cache` (unpickling
runs code). Entries are written atomically. Any failure here (a missing `flatbuffers`,
an unwritable directory, an unexportable program) falls back to the jitted function with
one warning, never fails the computation.
"""

import hashlib
import importlib.metadata
import io
import os
import pickle
import sys
import threading
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.tree_util as jtu
import numpy as np

from . import _checks, _scheduling
from ._files import AtomicFile

_DIRECTORY: Path | None = None
_SOURCE_HASH: str | None = None
# Per process: loaded programs by key, and the keys that failed (not retried).
_LOADED: dict[str, tuple[Any, Any]] = {}
_FAILED: set[str] = set()
_LOCK = threading.Lock()
_WARNED = False
_SUFFIX = ".jcx"
# Entries kept (least recently used dropped first): a bound on the directory's size.
MAX_ENTRIES = 64


def enable(directory: str | os.PathLike | None) -> None:
    """Store and reuse exported programs under `directory` and run the batch layer's
    programs through them (`runner`); `None` turns both off."""
    global _DIRECTORY
    _DIRECTORY = None if directory is None else Path(directory)
    _scheduling.set_runner(None if directory is None else runner)


def runner(fn: Callable, name: str, args, static: tuple = ()):
    """The batch layer's runner (`jaxcontinuum._scheduling.Runner`): `fn(*args, *static)`
    through the cache where it can be used, else `fn` itself."""
    out = call(fn, name, args, static)
    return fn(*args, *static) if out is None else out


def enabled() -> bool:
    """Whether `enable` was called with a directory (and more than one device is not in
    use: an exported program here is for one device)."""
    return _DIRECTORY is not None and len(jax.local_devices()) == 1


def _source_hash() -> str:
    global _SOURCE_HASH
    if _SOURCE_HASH is None:
        h = hashlib.sha256()
        root = Path(__file__).resolve().parent  # the whole package
        for p in sorted(root.rglob("*.py")):
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
        _SOURCE_HASH = h.hexdigest()
    return _SOURCE_HASH


def _versions() -> tuple:
    out = [sys.version, jax.__version__]
    for dist in ("jaxlib", "equinox", "optimistix", "lineax", "diffrax"):
        try:
            out.append(importlib.metadata.version(dist))
        except importlib.metadata.PackageNotFoundError:
            out.append(None)
    return tuple(out)


def _is_array(x) -> bool:
    return isinstance(x, (np.ndarray, np.generic, jax.Array))


def _canonical_pickle(obj) -> bytes:
    """`pickle` without its memo: the bytes then depend on the values only, not on which
    parts happen to be the same object (a robot passed twice, an interned string)."""
    buffer = io.BytesIO()
    pickler = pickle.Pickler(buffer, protocol=4)
    pickler.fast = True
    pickler.dump(obj)
    return buffer.getvalue()


def _key(name: str, args, static: tuple) -> tuple[str, list, list, Any, list]:
    leaves, treedef = jtu.tree_flatten(args)
    mask = [_is_array(x) for x in leaves]
    arrays = [np.asarray(x) if isinstance(x, np.generic) else x for x, a in zip(leaves, mask) if a]
    statics = [x for x, a in zip(leaves, mask) if not a]
    on_error = _checks.compiled_checks_mode()
    placeholder = iter([("array", tuple(a.shape), str(a.dtype)) for a in arrays])
    skeleton = jtu.tree_unflatten(treedef, [next(placeholder) if a else x for x, a in zip(leaves, mask)])
    description = (
        name,
        static,
        _versions(),
        _source_hash(),
        jax.default_backend(),
        bool(jax.config.jax_enable_x64),
        on_error,
        skeleton,
    )
    key = hashlib.sha256(_canonical_pickle(description)).hexdigest()
    return key, arrays, mask, treedef, statics


def _warn(reason: str) -> None:
    global _WARNED
    if not _WARNED:
        _WARNED = True
        warnings.warn(
            f"jaxcontinuum: the cache of traced programs does not work here ({reason}); "
            "a second run will trace the solver again.",
            RuntimeWarning,
            stacklevel=3,
        )


def call(fn: Callable, name: str, args, static: tuple = ()):
    """`fn(*args, *static)` through the export cache, or `None` where it cannot be used
    (the caller then runs its own jitted path).

    `fn` must be a pure function of the pytree `args` (its arrays traced, everything
    else static) and of the hashable `static`; `name` must identify `fn` (it is part of
    the key). The result has `fn`'s output structure.
    """
    if not enabled():
        return None
    try:
        key, arrays, mask, treedef, statics = _key(name, args, static)
    except Exception as e:  # unpicklable static data: not cacheable
        _warn(f"{type(e).__name__}: {e}")
        return None
    if key in _FAILED:
        return None
    try:
        entry = _LOADED.get(key)
        if entry is None:
            # Chunks solved in threads (`_scheduling.in_order`) load or export an entry once;
            # calls of entries already loaded do not wait for the lock.
            with _LOCK:
                if key not in _LOADED:
                    _LOADED[key] = _load(key) or _export(key, fn, arrays, mask, treedef, statics, static)
                entry = _LOADED[key]
        exported, out_skeleton = entry
        flat = exported.call(*arrays)
        return jtu.tree_unflatten(jtu.tree_structure(out_skeleton), list(flat))
    except Exception as e:
        _FAILED.add(key)
        _LOADED.pop(key, None)
        _warn(f"{type(e).__name__}: {e}")
        return None


def _path(key: str) -> Path:
    assert _DIRECTORY is not None
    return _DIRECTORY / (key + _SUFFIX)


def _load(key: str):
    path = _path(key)
    try:
        blob = path.read_bytes()
    except OSError:
        return None
    try:
        data = pickle.loads(blob)
        exported = jax.export.deserialize(bytearray(data["exported"]))
        out = exported, data["outputs"]
    except Exception:
        # A damaged or incompatible entry: rebuild it.
        return None
    try:
        os.utime(path)  # recently used
    except OSError:
        pass
    return out


def _prune() -> None:
    """Drop the least recently used entries beyond `MAX_ENTRIES` (entries of an older
    version of the package or its dependencies are never used again)."""
    try:
        entries = sorted(_DIRECTORY.glob("*" + _SUFFIX), key=lambda p: p.stat().st_mtime)
        for p in entries[: max(0, len(entries) - MAX_ENTRIES)]:
            p.unlink()
    except OSError:
        pass


def _export(key, fn, arrays, mask, treedef, statics, static):
    def flat(*dynamic):
        it, st = iter(dynamic), iter(statics)
        args = jtu.tree_unflatten(treedef, [next(it) if a else next(st) for a in mask])
        out = fn(*args, *static)
        leaves, out_treedef = jtu.tree_flatten(out)
        structure[0] = out_treedef
        return tuple(leaves)

    structure = [None]
    specs = [jax.ShapeDtypeStruct(a.shape, a.dtype) for a in arrays]
    exported = jax.export.export(jax.jit(flat))(*specs)
    out_treedef = structure[0]
    out_skeleton = jtu.tree_unflatten(out_treedef, list(range(out_treedef.num_leaves)))
    blob = pickle.dumps({"exported": bytes(exported.serialize()), "outputs": out_skeleton}, protocol=4)
    try:
        _DIRECTORY.mkdir(parents=True, exist_ok=True)
        # No fsync: a lost entry only costs a second export.
        with AtomicFile(_path(key), "wb", fsync=False) as f:
            f.write(blob)
        _prune()
    except OSError as e:
        _warn(f"cannot write {_DIRECTORY}: {e.strerror or e}")
    return exported, out_skeleton


# ---- both caches, as `enable_cache` turns them on ---------------------------------------

ENV = "JAXCONTINUUM_CACHE_DIR"


def default_directory() -> Path | None:
    """`$JAXCONTINUUM_CACHE_DIR`, else `$XDG_CACHE_HOME/jaxcontinuum`, else
    `~/.cache/jaxcontinuum`; `None` where `JAXCONTINUUM_CACHE_DIR` is set but empty (the
    caches off)."""
    path = os.environ.get(ENV)
    if path is None:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        path = os.path.join(base, "jaxcontinuum")
    return Path(path) if path else None


def enable_cache(directory: str | os.PathLike | None = None) -> Path | None:
    """Turn on the persistent caches for the rest of this process, so that a later process
    reaches its first solve, gradient or batched solve without compiling again: JAX's
    persistent compilation cache (`DIRECTORY/xla`) and this package's cache of exported,
    already traced programs (`DIRECTORY/exported`). The command line calls it too, so
    both share one cache.

    - `directory`: where the caches live; default `$JAXCONTINUUM_CACHE_DIR`, else
      `$XDG_CACHE_HOME/jaxcontinuum`, else `~/.cache/jaxcontinuum` (set
      `JAXCONTINUUM_CACHE_DIR=""` to keep them off). Keep it private to the user: its
      entries are unpickled.

    Returns the directory, or `None` where the caches stay off (an empty
    `JAXCONTINUUM_CACHE_DIR`, or a directory that cannot be created: then with a
    warning). Off by default: a library writes to the user's disk only when asked.

    Checks compiled into a program: a program with a check that can raise holds a host
    callback, which no cache can store, so from now on such checks give NaN instead
    (the solve then fails with an honest result code; `set_compiled_checks`). Inputs that
    `solve` receives as concrete arrays are still checked before anything compiles, and
    raise `ValueError`; only values traced under the caller's own `jit`, `vmap` or `grad`
    are checked in the program. Call it before the first compilation of the process
    where you can; it resets JAX's compilation cache, so it takes effect either way.
    """
    path = default_directory() if directory is None else Path(directory)
    if path is None:
        disable_cache()
        return None
    xla = path / "xla"
    try:
        xla.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        warnings.warn(
            f"jaxcontinuum.enable_cache: cannot create {xla} ({e.strerror or e}); the caches stay off.",
            RuntimeWarning,
            stacklevel=2,
        )
        return None
    _checks.set_compiled_checks("nan")
    jax.config.update("jax_compilation_cache_dir", str(xla))
    # Cache every compilation, the small ones too: the few dozen eager operations that
    # set up a run (a starting point, a check) add up to much of a second run.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    _reset_xla_cache()
    enable(path / "exported")
    return path


def disable_cache() -> None:
    """Turn both caches off again (entries on disk stay) and compiled checks back to
    raising."""
    enable(None)
    _checks.set_compiled_checks("raise")
    jax.config.update("jax_compilation_cache_dir", None)
    _reset_xla_cache()


def _reset_xla_cache() -> None:
    # JAX decides once per process, at its first compilation, whether its persistent
    # cache is used; a reset makes it decide again with the new directory.
    from jax.experimental.compilation_cache import compilation_cache

    compilation_cache.reset_cache()
