"""How batched work is run: threads, the compile lock, the runner, progress lines.

Nothing here computes. `in_order` runs chunks in threads (XLA releases the interpreter
lock while a program runs), `_compile_once` keeps threads from compiling one program
twice, `_TailShare` lets threads share the one-at-a-time re-solves of a batch's last
chunks, and the *runner* decides how a jitted program is called (`set_runner`): the
library calls it directly; the command line hands in its cache of exported programs.
"""

import itertools
import os
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Protocol

import equinox as eqx
import jax
import jax.tree_util as jtu
import numpy as np

# ---- the runner ------------------------------------------------------------------------


class Runner(Protocol):
    """Runs one jitted program of the batch layer: `runner(fn, name, args, static)` must
    return `fn(*args, *static)`.

    - `fn`: the jitted function (e.g. one chunk's vmapped solve);
    - `name`: a stable name of `fn` (a cache may key on it);
    - `args`: a tuple of pytrees whose arrays `fn` traces (models, actuations);
    - `static`: a tuple of hashable Python values `fn` compiles in (iteration budgets).

    A runner may call `fn` some other way (e.g. an exported, already lowered copy of
    it), but its result must be what `fn` gives.
    """

    def __call__(self, fn: Callable, name: str, args: tuple, static: tuple) -> Any: ...


def _direct(fn: Callable, name: str, args: tuple, static: tuple):
    return fn(*args, *static)


_RUNNER: Runner = _direct


def set_runner(runner: Runner | None) -> None:
    """Run the batch layer's jitted programs (`solve_batch`, `iter_solve`, `sweep`,
    `optimise_trajectory`) through `runner` from now on, in this process; `None` restores
    the default, which calls them directly. One setting for the process, not an argument:
    an application (the command line) decides once how programs run, and every batched
    call it makes, however deep, follows it."""
    global _RUNNER
    _RUNNER = _direct if runner is None else runner


def get_runner() -> Runner:
    """The runner now in use (see `set_runner`)."""
    return _RUNNER


def run(fn: Callable, name: str, args: tuple, static: tuple = ()):
    """`fn(*args, *static)` through the runner now in use."""
    return _RUNNER(fn, name, args, static)


# ---- threads ---------------------------------------------------------------------------


def cpu_workers(devices=None) -> int:
    """The number of chunks to solve at once (`workers=` of `iter_solve`, `solve_batch`
    and `sweep`) that keeps every CPU core busy: on CPU devices, the cores this process
    may use divided by the number of devices a chunk is sharded over (XLA runs the small
    operations of one batched rod solve on one core); on accelerators, 1.
    """
    devices = jax.local_devices() if devices is None else list(devices)
    if not devices or any(d.platform != "cpu" for d in devices):
        return 1
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, cores // len(devices))


def check_workers(workers):
    """The worker-thread count `workers` as an int (None: 1, threads are opt-in); a
    ValueError naming the value for anything but an integer >= 1."""
    if workers is None:
        return 1
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1 (or None for the default), got {workers!r}.")
    return int(workers)


def in_order(fn: Callable, items, workers: int) -> Iterator:
    """`fn(item)` for every item, up to `workers` of them at once in threads, yielded in
    the order of `items`.

    XLA releases the interpreter lock while a program runs, so the threads run in
    parallel; `_compile_once` keeps them from compiling one program twice. At most
    `2 * workers` items are started and not yet yielded (memory stays bounded). With
    `workers` 1, each item starts only when the consumer asks for it (after it has used
    the one before). If the consumer stops early, the calls already started finish first.
    """
    items = iter(items)
    if workers <= 1:
        for item in items:
            yield fn(item)
        return
    with ThreadPoolExecutor(workers, thread_name_prefix="jaxcontinuum") as pool:
        # Twice as many items queued as threads: a thread that finishes early takes the
        # next item instead of waiting for a slow item ahead of it to be yielded.
        pending = deque(pool.submit(fn, item) for item in itertools.islice(items, 2 * workers))
        while pending:
            done = pending.popleft().result()
            item = next(items, _NOTHING)
            if item is not _NOTHING:
                pending.append(pool.submit(fn, item))
            yield done


_NOTHING = object()


class _TailShare:
    """The one-at-a-time re-solves of a batch whose chunks each have a thread of their
    own (the tail of `iter_solve`), shared between those threads.

    Each chunk's thread registers its direct pass's failures (`run`) and re-solves them
    in turn; a thread whose chunk has none left takes the next one of the chunk with the
    most left, and returns once every chunk has registered its failures and its own are
    all solved. Without it, a thread whose chunk has few failures waits while another
    re-solves many.
    """

    def __init__(self, num_chunks: int):
        self._cond = threading.Condition()
        self._waiting: dict = {}  # chunk -> deque of its failures not yet taken
        self._unfinished: dict = {}  # chunk -> number of its failures not yet solved
        self._results: dict = {}  # chunk -> {failure: result}
        self._work: dict = {}  # chunk -> the function that re-solves one of its failures
        self._unregistered = set(range(num_chunks))

    def run(self, chunk: int, items, work: Callable) -> dict:
        """`{item: work(item)}` for the `items` of chunk number `chunk`, computed on this
        thread or on others. An exception of `work` is raised here, in the chunk's own
        thread."""
        with self._cond:
            self._waiting[chunk] = deque(int(i) for i in items)
            self._unfinished[chunk] = len(self._waiting[chunk])
            self._results[chunk] = {}
            self._work[chunk] = work
            self._unregistered.discard(chunk)
            self._cond.notify_all()
        while True:
            with self._cond:
                while True:
                    owner = chunk if self._waiting[chunk] else max(self._waiting, key=lambda c: len(self._waiting[c]))
                    if self._waiting[owner]:
                        item = self._waiting[owner].popleft()
                        fn = self._work[owner]
                        break
                    if not self._unregistered and self._unfinished[chunk] == 0:
                        results = self._results.pop(chunk)
                        for r in results.values():
                            if isinstance(r, BaseException):
                                raise r
                        return results
                    self._cond.wait()
            try:
                result = fn(item)
            except BaseException as e:  # raised in the owner's thread
                result = e
            with self._cond:
                self._results[owner][item] = result
                self._unfinished[owner] -= 1
                self._cond.notify_all()

    def abandon(self, chunk: int):
        """Chunk number `chunk` failed before registering its failures: nobody waits for
        them."""
        with self._cond:
            self._unregistered.discard(chunk)
            self._cond.notify_all()


# ---- the compile lock ------------------------------------------------------------------

# Signatures of the programs this process has run through `_compile_once`.
_COMPILED: set = set()
_COMPILE_LOCK = threading.RLock()


def _compile_once(key, call):
    """`call()`; the first time `key` is seen in this process, under a lock.

    The first call of a compiled function traces and compiles it, and threads calling
    it together before that (`in_order`) would each compile it. Under the lock the other
    threads wait for that one compilation, then reuse it; calls of programs already
    compiled never wait. `key` None (not hashable): no lock.
    """
    if key is not None and key not in _COMPILED:
        with _COMPILE_LOCK:
            if key not in _COMPILED:
                out = call()
                _COMPILED.add(key)
                return out
    return call()


def _extend(key, *more):
    return None if key is None else key + more


def _program_key(*tree):
    """A tuple that tells compiled programs apart: the pytree structure of `tree`, the
    shapes and dtypes of its arrays and its other (static) leaves; None if a static leaf
    is not hashable."""
    leaves, treedef = jtu.tree_flatten(tree)
    sig = tuple((np.shape(x), np.result_type(x).str) if eqx.is_array(x) else x for x in leaves)
    try:
        hash((treedef, sig))
    except TypeError:
        return None
    return treedef, sig


# ---- progress --------------------------------------------------------------------------


def format_seconds(seconds: float) -> str:
    """`"42 s"`, `"3 min 07 s"`, `"2 h 05 min"`; `"--"` when not finite."""
    if not np.isfinite(seconds):
        return "--"
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    minutes, seconds = divmod(seconds, 60)
    if minutes < 60:
        return f"{minutes} min {seconds:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


class Progress:
    """Prints `done/total`, rate and ETA, one line per chunk (`progress(done, total)`).

    The first chunk includes the compilation, so once a second chunk is done the rate is
    measured from the end of the first, or the ETA would be far too long.
    """

    def __init__(self, total: int, stream=None):
        self.total = total
        self.stream = stream
        self.start = time.perf_counter()
        self.first = None  # (time, done) at the end of the first chunk

    def __call__(self, done: int, total: int | None = None):
        now = time.perf_counter()
        total = self.total if total is None else total
        if self.first is None:
            # No rate or ETA yet: they would be compilation time, not solving time.
            self.first = (now, done)
            rate = "compiled + solved"
            eta = 0.0 if done >= total else float("nan")
        else:
            t1, d1 = self.first
            speed = (done - d1) / max(now - t1, 1e-9)
            rate = f"{speed:8.1f} solves/s"
            eta = (total - done) / speed if speed > 0 else float("inf")
        width = len(str(total))
        print(
            f"  {done:>{width}}/{total} ({100.0 * done / total:5.1f}%)  {rate}  "
            f"elapsed {format_seconds(now - self.start)}  ETA {format_seconds(eta)}",
            file=sys.stdout if self.stream is None else self.stream,
            flush=True,
        )
