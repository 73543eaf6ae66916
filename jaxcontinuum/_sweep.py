"""Sweeps at scale: any model, any number of actuations, bounded memory, every local
device, results streamed to disk so that an interrupted sweep resumes.

`sweep` cuts the actuations into chunks of one compiled shape (see `_batch.iter_solve`
for the two-pass solve of each chunk), shards every chunk over the local devices along
its batch axis (one code path for one CPU, two forced host devices or several GPUs), and
either returns the results or writes each chunk to a directory as it finishes:

    DIR/manifest.json        what is being swept (counts, chunk size, fingerprints)
    DIR/chunk_000000.npz     result, residual, num_steps, and the kept outputs of
    DIR/chunk_000001.npz     samples [start, stop), written atomically

Run the same call again after an interruption and only the missing chunks are solved;
`load_sweep(DIR)` concatenates them. A directory written for other actuations or another
model is refused, never mixed in. A function in the model (a `CustomRouting`'s) is
fingerprinted by its code and the values it reads, not its address (`_stable`), so a new
process resumes and a changed function is another sweep.

Multi-host clusters: call `jax.distributed.initialize()` first in every process; the
local devices of each host then solve their own share (give each host its slice of the
actuations and its own `out` directory; the code path is the same).
"""

import functools
import hashlib
import json
import os
import re
import types
from collections.abc import Callable
from pathlib import Path

import equinox as eqx
import jax
import jax.tree_util as jtu
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ._batch import _batch_size, DEFAULT_CHUNK, host_arrays, iter_solve
from ._files import AtomicFile, write_atomic
from ._scheduling import check_workers, in_order, Progress

_MANIFEST = "manifest.json"
_FORMAT = "jaxcontinuum-sweep"


def _available_memory() -> int | None:
    """Bytes of memory available to new allocations (Linux `MemAvailable`), or None."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def auto_chunk_size(model, phi_one, num_devices: int = 1, memory: int | None = None) -> int:
    """A chunk size that keeps a sweep's memory bounded whatever its length.

    The bytes one solve keeps (its outputs and solution, from `jax.eval_shape`) times a
    working-set factor of 64 (the solver's intermediates under `vmap`: forward-mode
    Jacobians, stage values), against a quarter of the available memory; at most
    `DEFAULT_CHUNK` per device (where a CPU chunk vectorises best), a multiple of the
    number of devices.
    """
    from ._solve import solve

    shape = jax.eval_shape(lambda m, p: solve(m, p), model, phi_one)
    per_solve = sum(int(np.prod(x.shape)) * x.dtype.itemsize for x in jtu.tree_leaves(shape))
    per_solve = max(per_solve, 1) * 64
    memory = _available_memory() if memory is None else memory
    cap = DEFAULT_CHUNK * num_devices
    if memory is not None:
        cap = min(cap, max(1, int(0.25 * memory // per_solve)))
    return max(num_devices, cap // num_devices * num_devices)


_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")


def _code(code: types.CodeType) -> str:
    """The bytecode, names and constants of a code object and of those it nests."""
    consts = [_code(c) if isinstance(c, types.CodeType) else repr(c) for c in code.co_consts]
    return repr((code.co_code.hex(), code.co_names, code.co_varnames, consts))


def _global_names(code: types.CodeType) -> set:
    names = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            names |= _global_names(c)
    return names


def _stable(obj, memo=None, depth=0) -> str:
    """A description of `obj` that is the same in every process where `obj` means the
    same: a function by its qualified name, bytecode, defaults, closed-over values and
    the module-level values its code names (the functions among them described in turn),
    never by its address; an array by its bytes; any other object by its `repr`, or,
    where that holds an address, by its type and attributes. An object met again is
    referred to by its number (`memo` holds each one, so no id is reused meanwhile)."""
    if obj is None or isinstance(obj, (bool, int, float, complex, str, bytes)):
        return repr(obj)
    memo = {} if memo is None else memo
    if id(obj) in memo:
        return f"<#{memo[id(obj)][1]}>"
    if depth > 8:
        return f"<{type(obj).__module__}.{type(obj).__qualname__}>"
    memo[id(obj)] = (obj, len(memo))
    again = lambda x: _stable(x, memo, depth + 1)  # noqa: E731
    if isinstance(obj, types.FunctionType):
        code = obj.__code__
        cells = []
        for cell in obj.__closure__ or ():
            try:
                cells.append(again(cell.cell_contents))
            except ValueError:  # an empty cell
                cells.append("<empty>")
        named = {n: again(obj.__globals__[n]) for n in sorted(_global_names(code)) if n in obj.__globals__}
        parts = (obj.__module__, obj.__qualname__, _code(code), again(obj.__defaults__), again(obj.__kwdefaults__))
        return f"<function {repr((*parts, cells, named))}>"
    if isinstance(obj, types.MethodType):
        return f"<method {again(obj.__func__)} of {again(obj.__self__)}>"
    if isinstance(obj, functools.partial):
        return f"<partial {again(obj.func)} {again(obj.args)} {again(obj.keywords)}>"
    if isinstance(obj, types.ModuleType):
        return f"<module {obj.__name__}>"
    if isinstance(obj, type):
        return f"<class {obj.__module__}.{obj.__qualname__}>"
    if eqx.is_array(obj):
        a = np.ascontiguousarray(np.asarray(obj))
        return f"<array {a.dtype} {a.shape} {hashlib.sha256(a.tobytes()).hexdigest()}>"
    if isinstance(obj, (tuple, list)):
        return type(obj).__name__ + "(" + ", ".join(again(x) for x in obj) + ")"
    if isinstance(obj, dict):
        return "{" + ", ".join(f"{again(k)}: {again(v)}" for k, v in obj.items()) + "}"
    text = repr(obj)
    if not _ADDRESS.search(text):
        return text
    if hasattr(obj, "__wrapped__"):  # e.g. a jitted function
        return f"<{type(obj).__qualname__} of {again(obj.__wrapped__)}>"
    state = again(vars(obj)) if hasattr(obj, "__dict__") else ""
    return f"<{type(obj).__module__}.{type(obj).__qualname__} {state}>"


def _with_addresses(x, found: dict):
    """Collect into `found` (by `repr`) the objects inside `x` whose `repr` holds an
    address, such as the function of a `CustomRouting` (a static field, so part of the
    pytree's structure)."""
    if isinstance(x, (tuple, list)):
        for y in x:
            _with_addresses(y, found)
    elif isinstance(x, dict):
        for y in x.values():
            _with_addresses(y, found)
    elif _ADDRESS.search(repr(x)):
        found[repr(x)] = x


def _treedef_data(treedef, found: dict):
    data = treedef.node_data()  # None for a leaf, else (type, its static data)
    if data is not None:
        _with_addresses(data[1], found)
    for child in treedef.children():
        _treedef_data(child, found)


def _fingerprint(tree) -> str:
    """SHA-256 of a pytree's structure and array bytes. An object whose `repr` holds a
    memory address (a function in a static field, e.g. of a `CustomRouting`) enters by
    `_stable` instead, so that a second process resumes the same sweep; every other
    structure hashes as its `repr`, as before."""
    h = hashlib.sha256()
    leaves, treedef = jtu.tree_flatten(tree)
    text = str(treedef)
    found = {}
    _treedef_data(treedef, found)
    for key in sorted(found, key=len, reverse=True):
        text = text.replace(key, _stable(found[key]))
    h.update(text.encode())
    for x in leaves:
        if eqx.is_array(x):
            a = np.ascontiguousarray(np.asarray(x))
            h.update(str((a.dtype, a.shape)).encode())
            h.update(a.tobytes())
        else:
            text = repr(x)
            h.update((_stable(x) if _ADDRESS.search(text) else text).encode())
    return h.hexdigest()


def _write_atomic_npz(path: Path, arrays: dict):
    with AtomicFile(path, "wb") as f:
        np.savez(f, **arrays)


def _flatten_outputs(tree, prefix="outputs") -> dict:
    """A pytree of arrays as `{path: array}` for `.npz` (keys like `outputs.tip_position`)."""
    flat = {}
    for path, leaf in jtu.tree_flatten_with_path(tree)[0]:
        key = prefix + "".join(
            f".{p.name}" if hasattr(p, "name") else f".{getattr(p, 'key', getattr(p, 'idx', p))}" for p in path
        )
        flat[key] = np.asarray(leaf)
    return flat


class Sharded:
    """Puts each chunk's actuations on the devices, split along the batch axis."""

    def __init__(self, devices):
        self.devices = list(devices)
        self.mesh = Mesh(np.array(self.devices), ("batch",))
        self.sharding = NamedSharding(self.mesh, PartitionSpec("batch"))

    def __call__(self, phi):
        nd = len(self.devices)
        # The small fallback chunks of the two-pass solve may not split evenly: they run
        # unsharded (they are a few failures, not the bulk).
        if nd == 1 or any(np.shape(x)[0] % nd for x in jtu.tree_leaves(phi)):
            return phi
        return jtu.tree_map(lambda x: jax.device_put(x, self.sharding), phi)


def sweep(
    model,
    phi,
    *,
    out: str | os.PathLike | None = None,
    chunk_size: int | None = None,
    devices=None,
    keep: Callable | None = None,
    progress: bool | Callable[[int, int], None] = False,
    warm_start: bool = False,
    workers: int | None = None,
):
    """Solve a model at every actuation of a batch, in bounded memory, on every local
    device, optionally streaming the results to a directory that a rerun resumes from.

    **Arguments:**

    - `model`: any `AbstractEquilibriumModel` (solved in its form for batches where it
      has one, `model.for_batches()`, as by `solve_batch`).
    - `phi`: the actuation pytree with a leading batch axis on every leaf (NumPy arrays
      are fine, and cheapest: chunks are sliced on the host).
    - `out`: a directory to stream chunks to (created if missing). With `out`, a rerun
      of the same sweep skips the chunks already there.
    - `chunk_size`: solves per compiled call (default `auto_chunk_size`, with the
      available memory shared by the `workers` chunks solved at once); rounded up to a
      multiple of the number of devices.
    - `devices`: the devices to shard each chunk over (default `jax.local_devices()`).
    - `keep`: `keep(outputs) -> pytree` of the (batched) outputs to keep, e.g.
      `lambda o: o.tip_position`; default all outputs.
    - `progress`: `True` to print a line per chunk with rate and time left, or a callable
      `progress(done, total)`.
    - `warm_start`: start sample `i` of every chunk from the solution of sample `i` of
      the chunk before (where that one converged; else from the model's own guess). Lay
      a grid out so that this is a neighbour: for a grid of shape `(rows, cols)`
      flattened row by row, use `chunk_size=cols`, and each sample starts from the
      sample beside it in the previous row. A resumed sweep reads the previous chunk's
      solutions from `out`.
    - `workers`: chunks solved at once, each in a thread (default 1;
      `cpu_workers(devices)` keeps every CPU core busy); 1 with `warm_start`. The
      results do not depend on it. Opt-in, see `iter_solve`.

    **Returns:**

    Without `out`: a dict with `result`, `residual`, `num_steps`, `value` and `outputs`
    (the kept pytree), NumPy arrays with the batch axis first. With `out`: the same,
    loaded from the directory (`load_sweep(out)`).
    """
    total = _batch_size(phi)
    if total == 0:
        raise ValueError("sweep: the batch is empty.")
    devices = jax.local_devices() if devices is None else list(devices)
    if not devices:
        raise ValueError("sweep: no devices.")
    nd = len(devices)
    workers = check_workers(workers)
    phi = jtu.tree_map(np.asarray, phi)
    model = host_arrays(model)
    if warm_start:
        workers = 1  # each chunk starts from the one before
    if chunk_size is None:
        # The chunks solved at once share the memory.
        memory = _available_memory()
        chunk_size = auto_chunk_size(
            model, jtu.tree_map(lambda x: x[0], phi), nd, memory=None if memory is None else memory // workers
        )
    if chunk_size < 1:
        raise ValueError(f"sweep: chunk_size must be >= 1, got {chunk_size}.")
    chunk_size = -(-chunk_size // nd) * nd
    keep = (lambda o: o) if keep is None else keep
    report = Progress(total) if progress is True else (progress or None)

    directory = None
    done_chunks = set()
    if out is not None:
        directory = Path(out)
        if directory.exists() and not directory.is_dir():
            raise ValueError(f"sweep: out={str(directory)!r} exists and is not a directory.")
        directory.mkdir(parents=True, exist_ok=True)
        manifest = {
            "format": _FORMAT,
            "total": total,
            "chunk_size": chunk_size,
            "model": _fingerprint(model),
            "actuations": _fingerprint(phi),
        }
        if warm_start:
            manifest["warm_start"] = True
        path = directory / _MANIFEST
        if path.exists():
            old = json.loads(path.read_text())
            if old != manifest:
                diff = sorted(k for k in manifest if old.get(k) != manifest[k])
                raise ValueError(
                    f"sweep: {str(directory)!r} holds a different sweep (differs in "
                    f"{', '.join(diff)}); use another directory or delete it."
                )
            done_chunks = {int(p.stem.split("_")[1]) for p in directory.glob("chunk_*.npz")}
        else:
            write_atomic(path, json.dumps(manifest, indent=1) + "\n")

    shard = Sharded(devices)
    results = []
    starts = range(0, total, chunk_size)
    if warm_start:
        spec = jax.eval_shape(lambda p: model.initial_guess(p), jtu.tree_map(lambda x: x[0], phi))
        previous = {}  # chunk index -> (value, converged) of that chunk
    todo = [k for k, s in enumerate(starts) if k not in done_chunks]
    done = total - sum(min(chunk_size, total - starts[k]) for k in todo)
    if report is not None and done:
        report(done, total)

    def solve_chunk(k):
        lo = starts[k]
        hi = min(lo + chunk_size, total)
        part = jtu.tree_map(lambda x: x[lo:hi], phi)
        warm = None
        if warm_start:
            # Always a (guesses, mask) pair, also for the first chunk (nothing to start
            # from): one compiled program for the whole sweep.
            guesses = np.zeros((hi - lo, *spec.shape), spec.dtype)
            use = np.zeros(hi - lo, bool)
            if k > 0:
                if k - 1 not in previous and directory is not None:
                    with np.load(directory / f"chunk_{k - 1:06d}.npz") as data:
                        previous[k - 1] = (data["value"], data["result"] == 0)
                value, ok = previous.pop(k - 1)
                m = min(len(ok), hi - lo)
                guesses[:m], use[:m] = value[:m], ok[:m]
            warm = (guesses, use)
        # One chunk through the two-pass solve, on all devices.
        # Its re-solves are the sweep's tail only if the sweep has a chunk per worker.
        ((_, _, sol),) = iter_solve(
            model,
            part,
            chunk_size,
            pad_to=chunk_size,
            place=shard,
            warm=warm,
            workers=1,
            tail=len(todo) <= workers,
        )
        return k, lo, hi, sol

    # Chunks run `workers` at a time (each in a thread), except with `warm_start`,
    # where a chunk starts from the one before.
    for k, lo, hi, sol in in_order(solve_chunk, todo, workers):
        if warm_start:
            previous[k] = (np.asarray(sol.value), np.asarray(sol.result._value) == 0)
        arrays = {
            "start": np.asarray(lo),
            "stop": np.asarray(hi),
            "result": np.asarray(sol.result._value),
            "residual": np.asarray(sol.residual),
            "num_steps": np.asarray(sol.num_steps),
            "value": np.asarray(sol.value),
            **_flatten_outputs(keep(sol.outputs)),
        }
        if directory is not None:
            _write_atomic_npz(directory / f"chunk_{k:06d}.npz", arrays)
        else:
            results.append((arrays, keep(sol.outputs)))
        done += hi - lo
        if report is not None:
            report(done, total)
    if directory is not None:
        return load_sweep(directory)
    out = {name: np.concatenate([a[name] for a, _ in results]) for name in ("result", "residual", "num_steps", "value")}
    out["outputs"] = jtu.tree_map(lambda *xs: np.concatenate(xs), *[o for _, o in results])
    return out


def load_sweep(directory) -> dict:
    """The results of a sweep directory, concatenated in sample order: `result`,
    `residual`, `num_steps`, `value`, and `outputs` as a dict keyed by output path (e.g.
    `"outputs.tip_position"`). Raises if chunks are missing (an unfinished sweep)."""
    directory = Path(directory)
    path = directory / _MANIFEST
    if not path.exists():
        raise ValueError(f"{str(directory)!r} is not a sweep directory (no {_MANIFEST}).")
    manifest = json.loads(path.read_text())
    total, size = manifest["total"], manifest["chunk_size"]
    count = -(-total // size)
    missing = [k for k in range(count) if not (directory / f"chunk_{k:06d}.npz").exists()]
    if missing:
        raise ValueError(
            f"{str(directory)!r}: {len(missing)} of {count} chunks missing (first: {missing[0]}); "
            "rerun the sweep to finish it."
        )
    parts = []
    for k in range(count):
        with np.load(directory / f"chunk_{k:06d}.npz") as data:
            parts.append({name: data[name] for name in data.files})
    merged = {name: np.concatenate([p[name] for p in parts]) for name in parts[0] if name not in ("start", "stop")}
    outputs = {name: merged.pop(name) for name in list(merged) if name.startswith("outputs")}
    merged["outputs"] = outputs
    return merged


def sample_tensions(robot, n: int, seed: int = 0) -> np.ndarray:
    """Reproducible random actuations of a tendon robot, for workspace sampling.

    Each tendon is slack (0 N) with probability 1/2, else uniform in
    `[0, robot.max_tension]`: a tendon robot rarely pulls all its tendons at once, and
    antagonistic pulls mostly stiffen it, so this gives realistic bent shapes.

    **Arguments:**

    - `robot`: a model with `num_tendons` and `max_tension` `(tendons,)` [N].
    - `n`: number of samples.
    - `seed`: seed of `numpy.random.default_rng`; the same seed gives the same samples.

    **Returns:**

    `(n, tendons)` float64 tensions [N].
    """
    if robot.max_tension is None:
        raise ValueError(
            "The robot has no `max_tension`, the range workspace sampling draws tensions "
            "from; set TendonRobot(max_tension=...) [N]."
        )
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}.")
    max_tension = np.broadcast_to(np.asarray(robot.max_tension, np.float64), (robot.num_tendons,))
    if not np.all(np.isfinite(max_tension)) or np.any(max_tension < 0):
        raise ValueError(f"robot.max_tension must be finite and >= 0, got {max_tension}.")
    rng = np.random.default_rng(seed)
    # Two whole-array draws in a fixed order: `(robot, n, seed)` pins the samples down.
    tensions = rng.uniform(0.0, 1.0, (n, robot.num_tendons)) * max_tension
    slack = rng.random((n, robot.num_tendons)) < 0.5
    return np.where(slack, 0.0, tensions)


__all__ = ["auto_chunk_size", "load_sweep", "sample_tensions", "sweep"]
