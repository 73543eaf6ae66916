"""Batched solves of many actuations: chunked, padded, one compilation.

`solve_batch` is model-agnostic: it takes any `AbstractEquilibriumModel` and a pytree of
actuations whose array leaves share a leading batch axis (for a rod robot, a `RodLoads`
with `tensions` of shape `(batch, tendons)`), and solves them with `jaxcontinuum.solve`
under `vmap`, `chunk_size` at a time.

Compilation, not solving, dominates small batches (about a minute for `rao2021` on two
cores, against some 50 ms per solve), so every chunk is given the *same* shape: the last
one is padded and the padding dropped afterwards. Batches smaller than a chunk are padded
up to a power of two (at least 8), so that a session solving batches of varying small
sizes compiles a handful of shapes, not one per size.

On a CPU, one chunk keeps one core busy; `workers=cpu_workers()` solves one chunk per
core at once, in threads (`in_order`), and a batch of at most that many chunks is split
into that many (`compiled_chunk_size`). It is not the default: two executions at once
deadlocked inside XLA's CPU runtime on the snake model (both threads waiting in
`BlockUntilReady`, seen once in a notebook run), though never in the rod's runs.
"""

import itertools
import os
import threading
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor

import equinox as eqx
import jax
import jax.lax as lax
import jax.numpy as jnp
import jax.tree_util as jtu
import numpy as np
from jaxtyping import PyTree

from . import _export_cache
from ._equilibrium import (
    _attempt, _inf_norm, AbstractEquilibriumModel, RESULTS, batch_form, batch_solver,
    default_solver, default_tol, has_continuation_start, has_residual_and_outputs, solve,
    Solution,
)


def _solve_one_impl(model, phi, warm, max_steps, max_continuation_steps, kind="auto",
                    from_start=False):
    """One actuation `phi` (no batch axis), as an element of `_solve_chunk_impl` solves
    it; `warm` is `(guess, use)` or None."""
    solver = batch_solver(kind, model)
    if from_start:
        # From the model's guess at its start actuation (its `continuation_start` hook),
        # continuing along the actuation from there; warm starts are not used.
        return solve(model, phi, solver=solver, max_steps=max_steps,
                     max_continuation_steps=max_continuation_steps, continuation_start="model")
    guess = model.initial_guess(model.check_actuation(phi))
    if warm is not None:
        guess = jnp.where(warm[1], warm[0], guess)
    return solve(model, phi, guess=guess, solver=solver, max_steps=max_steps,
                 max_continuation_steps=max_continuation_steps)


def _solve_chunk_impl(model, phi, warm, max_steps, max_continuation_steps, kind="auto",
                      from_start=False):
    if from_start:
        return eqx.filter_vmap(
            lambda p: _solve_one_impl(model, p, None, max_steps, max_continuation_steps, kind, True)
        )(phi)
    solver = batch_solver(kind, model)
    if warm is None:
        guesses = eqx.filter_vmap(lambda p: model.initial_guess(model.check_actuation(p)))(phi)
    else:
        guesses, use = warm
        # A sample without a usable warm start begins at the model's own guess.
        guesses = eqx.filter_vmap(
            lambda p, g, u: jnp.where(u, g, model.initial_guess(model.check_actuation(p)))
        )(phi, guesses, use)
    if max_continuation_steps == 0:
        return _direct_pass(model, phi, guesses, solver, max_steps)
    return eqx.filter_vmap(
        lambda p, g: solve(model, p, guess=g, solver=solver, max_steps=max_steps,
                           max_continuation_steps=max_continuation_steps)
    )(phi, guesses)


# Under `vmap` a solver's loop runs its body for every element of the batch until the
# slowest one is done (a batched `while_loop` computes every element and selects), so in
# a chunk where a third of the actuations iterate (rao2021 with a tip force) and the rest
# are solved at their guess (tendon loads only), all of them pay the iterations. The
# direct pass therefore first evaluates every residual at its guess, and then solves only
# the unsolved elements, a block of `_direct_block_size` (three eighths of the chunk, at
# least 8) at a time, in order of decreasing residual (so that a block holds cases of
# similar difficulty): a loop over as many blocks as the unsolved elements fill, inside
# the one compiled program. A batched residual costs a fixed part plus a part per
# element (rao2021, component form, one core: about 1.2 ms + 40 us per element from 16
# to 128 elements), and every element of a block pays its slowest one's iterations, so
# fewer, wider blocks win until the padding of a last block outweighs them: three
# eighths hold the unsolved cases of `bench_rod.py`'s mix (a third: 42-45 of a chunk of
# 128, about 85 of 256) in one block. `solve_batch` on that pool, 2 workers, calls
# alternating in one process (medians of 3-7), against an eighth: 256 cases (chunks of
# 128) 0.115 against 0.150 s; 1000 cases 0.411 against 0.475 s (a quarter 0.487, a half
# 0.500: two blocks, or one mostly padding); 10^4 cases 3.71 against 4.04 s (a half
# 4.63); 1000 cases with 1 worker 0.764 against 0.786 s; 256 cases of the weighted robot
# (`bench_resolve.py --weighted`, where every guess iterates) 0.323 against 0.348 s.
# Tips within 3e-11 m (1.4e-10 m, weighted). (An eighth had beaten a quarter in chunks
# of 256, release 13, and a quarter a half, release 11: both second blocks mostly
# padding.) `benchmarks/bench_resolve.py --without wide` times it against an eighth.
def _direct_block_size(size: int) -> int:
    return max(8, min(size, 3 * size // 8))


def _direct_pass(model, phi, guesses, solver, max_steps):
    """`solve` of every element of the chunk `phi` from `guesses`, without continuation
    and without the residual of failures (`failure_residual=False`: they are solved
    again), iterating only on the elements whose guess is not already a solution.

    Each block's attempts start from the residual already known at their guesses
    (`_attempt`, the direct attempt of `solve` without its continuation loop). For a
    model with the `residual_and_outputs` hook (a rod: one integration gives both), the
    first evaluation at the guesses also gives the outputs, so that an element solved
    at its guess (a rod with tendon loads only) costs that one evaluation, and only the
    blocks' elements have their outputs evaluated again, at their solutions; other
    models' outputs are evaluated once, at the end. (Before release 16 each block ran
    `solve`, which evaluates the residuals at the guesses again, and every element's
    outputs were evaluated after the blocks: one rao2021 chunk of 128 of `bench_rod.py`'s
    pool, one core, calls alternating, medians of 20: 61 against 66 ms; `solve_batch`
    with 2 workers, `benchmarks/bench_resolve.py --without first`: 256 cases 0.120
    against 0.127 s, faster in 15 of 15 pairs; 1000 cases 0.406 against 0.431 s; 10^4
    3.03 against 3.19 s.)"""
    size = guesses.shape[0]
    dtype = guesses.dtype
    tol = default_tol(dtype)
    zero = jnp.zeros((), dtype)
    solver = default_solver(tol) if solver is None else solver
    phi = eqx.filter_vmap(model.check_actuation)(phi)
    joint = has_residual_and_outputs(model)
    if joint:
        f0, outs0 = eqx.filter_vmap(lambda p, g: model.residual_and_outputs(g, p))(phi, guesses)
    else:
        f0, outs0 = eqx.filter_vmap(lambda p, g: model.residual(g, p))(phi, guesses), None
    norm0 = jax.vmap(_inf_norm)(f0)
    solved0 = norm0 <= tol
    num_open = jnp.sum(~solved0)
    # Unsolved elements first, the largest residual first; `order` is padded by one
    # block (with a valid index, marked invalid below) so that every slice is in bounds.
    order = jnp.argsort(jnp.where(solved0, jnp.inf, -norm0))
    width = _direct_block_size(size)
    order = jnp.concatenate([order, jnp.broadcast_to(order[:1], (width,))])

    def solve_block(b, state):
        values, converged, steps, norms, outs = state
        idx = lax.dynamic_slice(order, (b * width,), (width,))
        valid = b * width + jnp.arange(width) < num_open
        sub = jtu.tree_map(lambda x: x[idx], phi)
        value, ok, k, norm = eqx.filter_vmap(
            lambda p, g, f: _attempt(model, p, g, f, solver, max_steps, tol)
        )(sub, guesses[idx], f0[idx])
        # A failure returns what `solve` would: the model's unloaded state.
        start = eqx.filter_vmap(lambda p: model.initial_guess(model.homotopy(p, zero)))(sub)
        value = jnp.where(ok[:, None], value, start)
        # Invalid (padding) slots scatter out of bounds and are dropped.
        put = jnp.where(valid, idx, size)
        values = values.at[put].set(value, mode="drop")
        converged = converged.at[put].set(ok, mode="drop")
        steps = steps.at[put].set(k, mode="drop")
        norms = norms.at[put].set(jnp.where(ok, norm, jnp.inf).astype(norms.dtype), mode="drop")
        if joint:
            out = eqx.filter_vmap(model.outputs)(value, sub)
            outs = jtu.tree_map(lambda a, o: a.at[put].set(o, mode="drop"), outs, out)
        return values, converged, steps, norms, outs

    num_blocks = (num_open + width - 1) // width
    init = (guesses, solved0, jnp.zeros(size, int), jnp.where(solved0, norm0, jnp.inf), outs0)
    values, converged, steps, norms, outs = lax.fori_loop(0, num_blocks, solve_block, init)
    return Solution(
        value=values,
        outputs=outs if joint else eqx.filter_vmap(model.outputs)(values, phi),
        result=eqx.filter_vmap(
            lambda c: RESULTS.where(c, RESULTS.successful, RESULTS.continuation_failed)
        )(converged),
        residual=norms,
        num_steps=steps,
        num_continuation_steps=jnp.zeros(size, int),
    )


# One function object for the whole process: `filter_jit` caches its compilations by the
# model's static structure, the shapes and dtypes of the arrays and the (static) integer
# budgets, so every call with the same kind of model and the same chunk size reuses one
# executable, whichever instance of the model (its parameters are traced, not baked in).
_solve_chunk_jit = eqx.filter_jit(_solve_chunk_impl)
_solve_one_jit = eqx.filter_jit(_solve_one_impl)


def _solve_chunk(model, phi, max_steps, max_continuation_steps, warm=None, kind="auto",
                 from_start=False, one=False):
    """One vmapped chunk (or with `one`, a single actuation without a batch axis):
    through the command line's cache of exported programs where that is on
    (`_export_cache`), else the process's one jitted function."""
    impl, name, jitted = (
        (_solve_one_impl, "jaxcontinuum._sweep.solve_one", _solve_one_jit) if one
        else (_solve_chunk_impl, "jaxcontinuum._sweep.solve_chunk", _solve_chunk_jit)
    )
    if _export_cache.enabled():
        out = _export_cache.call(
            impl, name, (model, phi, warm), (max_steps, max_continuation_steps, kind, from_start),
        )
        if out is not None:
            return out
    return jitted(model, phi, warm, max_steps, max_continuation_steps, kind, from_start)


# Under `vmap` the solver's loops run until the *slowest* element of the chunk is done,
# for every element: one case needing continuation made a chunk of 1000 cost 215 Newton
# iterations instead of ~4 (measured on rao2021). So a chunk is first solved directly
# with a short budget (by the chosen solver, Broyden's method by default), and only its
# failures are re-solved, on their own: by the same method from the
# model's guess at its start actuation where it has the hook (`continuation_start`; the
# rod: the tendon-only shape, which that guess solves), then with load continuation from the unloaded state,
# and then, for what Broyden's still leaves, by Newton's: the cheap method first, the
# robust one where it failed. (On the first 1000 typical rao2021 cases, re-solving
# Broyden's failures by Newton took 20.5 s in all against 10.2 s by Broyden, whose
# continuation left one case unconverged that Newton solves. The re-solve from the
# tendon-only shape: see the README, "Re-solves from the tendon-only shape".)
# On a CPU, where a batch is at most one chunk per worker (so that no direct pass of
# another chunk runs beside its re-solves: they are the call's tail), the re-solves run
# one at a time, without a batch axis and in the model's own form (`for_batches()` is
# for wide batches: the rod's component-form field is faster under `vmap`, its matrix
# form alone). One rao2021 residual costs 0.25 ms alone in the matrix form against 0.55
# ms for a vmapped batch of 4 in the component form, and a case that needs many
# iterations then holds up no other. One process, medians of 9: the re-solve of a case
# needing continuation (66 steps) 17 ms alone against 59 ms for a batch of 4, and of one
# of 15 steps 4.8 against 18.6 ms (four of them cost a batch). `solve_batch` with 2
# workers on `bench_rod.py`'s pool, calls alternating (`benchmarks/bench_resolve.py
# --without one`, run before the tail rule), medians of 9: 256 cases (two chunks of
# 128) 0.158 against 0.187 s; with every batch's re-solves one at a time, 1000 cases
# 0.470 against 0.460 s and 10^4 cases 4.61 against 4.30 s (medians of 5; `--without
# tail` times that path now): where other chunks' direct passes run
# beside the re-solves, their throughput matters more than their latency, and thousands
# of lone calls lose it. Elsewhere, and on accelerators (where a lone solve pays a
# kernel launch per operation; not measured), they run `FALLBACK_CHUNK` = 4 at a time,
# vmapped in the batch form, each chunk padded with copies of its last case. (On the
# CPU a batch of 4 float64 elements costs what one does there.) The one-at-a-time
# re-solves of a tail whose chunks each have a thread are shared between those threads
# (`_TailShare`): 256 cases on 2 workers, calls alternating in one process, medians of
# 9, 0.110 against 0.120 s with each chunk's re-solves on its own thread
# (`benchmarks/bench_resolve.py --n 256 --calls 9 --without share`), the same solutions.
DIRECT_STEPS = 12
FALLBACK_CHUNK = 4
# A vmapped call of ~1000 rod solves deadlocked twice on 2 CPU cores inside jaxlib's
# batched LAPACK (getrf/trsm; its multi-threaded path starts near 926 6 x 6 matrices,
# seen in benchmarks/bench_rod.py). Chunks stay well below that.
DEFAULT_CHUNK = 256


def _cpu_only(place) -> bool:
    """Whether the chunks placed by `place` (its `sharding`, else the default device)
    run on CPU devices only."""
    sharding = getattr(place, "sharding", None)
    devices = sharding.device_set if sharding is not None else {jax.devices()[0]}
    return all(d.platform == "cpu" for d in devices)


def host_arrays(tree):
    """`tree` with every array leaf as a NumPy array.

    The compiled chunk is cached by the abstract signature of its arguments, which
    includes JAX's *weak type* flag: `jnp.asarray(0.2)` is weakly typed, the same number
    read from a robot file is not, and the two would compile the solver twice. NumPy
    arrays are never weak, so two models with the same structure share one executable,
    however they were built.
    """
    return jtu.tree_map(lambda x: np.asarray(x) if eqx.is_array(x) else x, tree)


def _batch_size(phi) -> int:
    leaves = jtu.tree_leaves(phi)
    if not leaves:
        raise ValueError("solve_batch: the actuation pytree has no array leaves.")
    sizes = {np.shape(x)[0] if np.ndim(x) > 0 else None for x in leaves}
    if None in sizes or len(sizes) != 1:
        shapes = [np.shape(x) for x in leaves]
        raise ValueError(
            "solve_batch: every array leaf of the actuation needs the same leading batch "
            f"axis; got shapes {shapes}."
        )
    (size,) = sizes
    return size


def compiled_chunk_size(num: int, chunk_size: int, workers: int = 1) -> int:
    """The batch shape `solve_batch` compiles for `num` actuations, `chunk_size` and
    `workers` chunks at once: `chunk_size` itself for large batches, else the next power
    of two >= `num / workers` (at least 8, at most `chunk_size`), so that a batch of at
    most `workers` chunks is still split over the workers (256 rao2021 cases on 2 cores:
    two chunks of 128 at once instead of one of 256 on one core)."""
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}.")
    share = -(-num // max(int(workers), 1))
    bucket = max(8, 1 << max(share - 1, 0).bit_length())
    return min(chunk_size, bucket)


def iter_solve(
    model: AbstractEquilibriumModel,
    phi: PyTree,
    chunk_size: int = DEFAULT_CHUNK,
    *,
    pad_to: int | None = None,
    place: Callable[[PyTree], PyTree] | None = None,
    warm: tuple[np.ndarray, np.ndarray] | None = None,
    solver: str = "auto",
    workers: int | None = None,
    _tail: bool | None = None,
) -> Iterator[tuple[int, int, Solution]]:
    """Solve a batch of actuations chunk by chunk, yielding as each chunk finishes.

    **Arguments:**

    - `model`: any `AbstractEquilibriumModel` (one model for the whole batch, solved in
      its form for batches where it has one: `model.for_batches()`).
    - `phi`: the model's actuation pytree with a leading batch axis on every array leaf.
    - `chunk_size`: actuations per compiled call (see `compiled_chunk_size`).
    - `pad_to`: compile this batch shape instead (>= the chunks), e.g. to share one
      executable between calls with batches of different sizes.
    - `place`: applied to each chunk's actuations before solving, e.g. to shard them
      over devices (`jax.device_put` with a `NamedSharding`).
    - `warm`: `(guesses, use)`, a start `(batch, n)` per actuation and a `(batch,)` mask:
      where `use` is False the solve starts from the model's own guess.
    - `solver`: `"auto"`, `"broyden"` or `"newton"` (see `batch_solver`), for the direct
      pass and the re-solves of its failures: from the model's start actuation where it
      has the `continuation_start` hook (`solve(..., continuation_start="model")`), then
      with load continuation from the unloaded state; what Broyden's method leaves
      unconverged is solved once more by Newton's.
    - `workers`: chunks solved at once, each in its own thread (default 1;
      `cpu_workers()` is one per CPU core). The results do not depend on it, only the
      time. Opt-in: two executions at once deadlocked inside XLA's CPU runtime on the
      snake model once (see the module docstring); the rod ran correctly in every test
      and benchmark.

    **Yields:**

    `(start, stop, solution)`: the `Solution` of actuations `start:stop`, as NumPy arrays
    with the batch axis first and the padding already dropped. Use this rather than
    `solve_batch` to keep only part of each chunk (the full outputs of a rod are a few
    kilobytes per solve).
    """
    num = _batch_size(phi)
    workers = _check_workers(workers)
    size = compiled_chunk_size(num, chunk_size, workers) if pad_to is None else pad_to
    if pad_to is not None and pad_to < min(num, chunk_size):
        raise ValueError(f"pad_to={pad_to} is smaller than the chunks ({min(num, chunk_size)}).")
    place = (lambda x: x) if place is None else place
    # Failures of the direct pass are re-solved by the same method, first from the
    # model's start actuation where it has one (`continuation_start`), then with load
    # continuation from the unloaded state, and what Broyden's method still leaves
    # unconverged, by Newton's (see `DIRECT_STEPS`).
    fallbacks = [(solver, False)] + ([("newton", False)] if batch_solver(solver, model) is not None else [])
    if has_continuation_start(model):
        fallbacks.insert(0, (solver, True))
    # Re-solves of the direct pass's failures: one at a time on a CPU where the batch is
    # its tail (at most one chunk per worker; `_tail` for a caller that cuts a larger
    # batch into calls), in the model's own form (see `FALLBACK_CHUNK`).
    tail = -(-num // size) <= workers if _tail is None else _tail
    one_at_a_time = tail and _cpu_only(place)
    single_model = host_arrays(model)
    # The model's form for vmapped solves (the rod's component-wise field), if it has one.
    model = host_arrays(batch_form(model))
    # Slice and pad on the host: a device array would be copied once per chunk anyway.
    phi = jtu.tree_map(np.asarray, phi)

    # What selects the compiled programs of a chunk, but for its size and method.
    key = _program_key(
        model, jtu.tree_map(lambda x: x[:1], phi), warm is None, getattr(place, "sharding", None),
        _export_cache.enabled(),
    )

    def one_chunk(start):
        stop = min(start + size, num)
        pad = size - (stop - start)

        def take(x):
            x = x[start:stop]
            if pad:
                # Repeat the last real actuation: it is valid for the model (zeros might
                # not be, e.g. for a model rejecting a zero load) and converges like it.
                x = np.concatenate([x, np.repeat(x[-1:], pad, axis=0)])
            return x

        real = stop - start
        start_at = None if warm is None else place(tuple(take(np.asarray(w)) for w in warm))
        chunk = jax.device_get(_compile_once(
            _extend(key, "direct", size, solver),
            lambda: _solve_chunk(model, place(jtu.tree_map(take, phi)), DIRECT_STEPS, 0, start_at, solver),
        ))
        chunk = jtu.tree_map(lambda x: np.array(x)[:real], chunk)
        width = 1 if one_at_a_time else FALLBACK_CHUNK

        def again(idx, again_by, from_start):
            """The re-solves of the chunk's elements `idx` (at most `width`) by one
            fallback, padded with copies of the last."""
            fill = np.concatenate([idx, np.repeat(idx[-1:], width - idx.size)])
            sub = jtu.tree_map(lambda x: x[start + fill], phi)
            sub_warm = None if warm is None else tuple(np.asarray(w)[start + fill] for w in warm)
            if one_at_a_time:
                # Without the batch axis, in the model's own form.
                sub, sub_warm = jtu.tree_map(lambda x: x[0], (sub, sub_warm))
                run_on, place_on = single_model, (lambda x: x)
            else:
                run_on, place_on = model, place
            out = jax.device_get(_compile_once(
                _extend(key, "again", width, again_by, from_start),
                lambda: _solve_chunk(
                    run_on, place_on(sub), 32, 24,
                    None if from_start or sub_warm is None else place_on(sub_warm),
                    again_by, from_start, one_at_a_time,
                ),
            ))
            if one_at_a_time:
                out = jtu.tree_map(lambda x: np.asarray(x)[None], out)
            return out

        def merge(chunk, idx, sol):
            spent = np.asarray(chunk.num_steps)[idx]

            def put(x, y):
                x[idx] = np.asarray(y)[: idx.size].astype(x.dtype)
                return x

            chunk = jtu.tree_map(put, chunk, sol)
            # Iterations count every pass.
            chunk.num_steps[idx] += spent
            return chunk

        if one_at_a_time:
            # Each failure's fallbacks in turn (one at a time, each depends only on its
            # own element), on this thread or, where the tail's chunks share their
            # re-solves, on one whose own chunk has none left.
            def chain(i):
                idx, done, out = np.array([i]), False, []
                for again_by, from_start in fallbacks:
                    if done:
                        break
                    out.append(again(idx, again_by, from_start))
                    done = bool(out[-1].converged[0])
                return out

            failed = np.nonzero(~np.asarray(chunk.converged))[0]
            results = ({int(i): chain(i) for i in failed} if share is None
                       else share.run(start // size, failed, chain))
            for i, sols in results.items():
                for sol in sols:
                    chunk = merge(chunk, np.array([i]), sol)
            return start, stop, chunk
        # Vmapped, `width` at a time: fallback by fallback, each on what is still unsolved.
        for again_by, from_start in fallbacks:
            failed = np.nonzero(~np.asarray(chunk.converged))[0]
            for k in range(0, failed.size, width):
                idx = failed[k : k + width]
                chunk = merge(chunk, idx, again(idx, again_by, from_start))
        return start, stop, chunk

    starts = range(0, num, size)
    # Where every chunk has a thread of its own and their re-solves run one at a time,
    # a thread whose chunk has no re-solve left takes another chunk's (see `_TailShare`).
    share = _TailShare(len(starts)) if one_at_a_time and 1 < len(starts) <= workers else None

    def one_chunk_shared(start):
        try:
            return one_chunk(start)
        except BaseException:
            share.abandon(start // size)
            raise

    yield from in_order(one_chunk if share is None else one_chunk_shared, starts, workers)


class _TailShare:
    """The one-at-a-time re-solves of a batch whose chunks each have a thread of their
    own (the tail of `iter_solve`), shared between those threads.

    Each chunk's thread registers its direct pass's failures (`run`) and re-solves them
    in turn; a thread whose chunk has none left takes the next one of the chunk with the
    most left, and returns once every chunk has registered its failures and its own are
    all solved. Without it, at 256 rao2021 cases on 2 cores, one thread re-solved 5
    failures (one of them needing continuation) while the other had 3 and then waited
    (see the README, "Where the time goes").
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
                    owner = chunk if self._waiting[chunk] else max(
                        self._waiting, key=lambda c: len(self._waiting[c]))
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


# Signatures of the programs this process has run through `_compile_once`.
_COMPILED: set = set()
_COMPILE_LOCK = threading.RLock()


def _compile_once(key, call):
    """`call()`; the first time `key` is seen in this process, under a lock.

    The first call of a compiled function traces and compiles it, and threads calling
    it together before that (`in_order`) would each compile it (a minute for a rod's
    chunk). Under the lock the other threads wait for that one compilation, then reuse
    it; calls of programs already compiled never wait. `key` None (not hashable): no
    lock.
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
    sig = tuple(
        (np.shape(x), np.result_type(x).str) if eqx.is_array(x) else x for x in leaves
    )
    try:
        hash((treedef, sig))
    except TypeError:
        return None
    return treedef, sig


def cpu_workers(devices=None) -> int:
    """The number of chunks to solve at once (`workers=` of `iter_solve`, `solve_batch`
    and `sweep`) that keeps every CPU core busy: on CPU devices, the cores this process
    may use divided by the number of devices a chunk is sharded over (XLA runs the small
    operations of one batched rod solve on one core: a chunk of 256 rao2021 solves kept
    1.05 of 2 cores busy); on accelerators, 1.
    """
    devices = jax.local_devices() if devices is None else list(devices)
    if not devices or any(d.platform != "cpu" for d in devices):
        return 1
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, cores // len(devices))


def _check_workers(workers):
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


def solve_batch(
    model: AbstractEquilibriumModel,
    phi: PyTree,
    chunk_size: int = DEFAULT_CHUNK,
    progress: Callable[[int, int], None] | None = None,
    solver: str = "auto",
    workers: int | None = None,
) -> Solution:
    """Solve a batch of actuations of one model with a single compiled, vmapped solve.

    **Arguments:**

    - `model`: any `AbstractEquilibriumModel`; solved in its form for batches where it
      has one (`model.for_batches()`: for the Cosserat rod, its vector field written
      with explicit components, the same equations).
    - `phi`: the model's actuation pytree, every array leaf with a leading batch axis
      (e.g. `RodLoads(tensions=(batch, tendons) [N], tip_force=(batch, 3) [N],
      tip_moment=(batch, 3) [N m])`).
    - `chunk_size`: actuations per compiled call. The last chunk is padded to the same
      shape (so nothing recompiles) and the padding dropped; larger chunks vectorise
      better, smaller ones report progress more often and bound memory.
    - `progress`: called as `progress(done, total)` after every chunk, or `None`.
    - `solver`: `"auto"` (default), `"broyden"` or `"newton"` (see `batch_solver`). The
      failures of the direct pass are re-solved from the model's start actuation where
      it has the `continuation_start` hook (the rod: the tendon-only shape), then with
      load continuation; what Broyden's method still leaves unconverged is re-solved by
      Newton's. On a CPU, where the batch is at most one chunk per worker, each failure
      is re-solved on its own, in the model's own form (not `for_batches()`), and a
      thread whose chunk has none left takes another chunk's; elsewhere 4 at a time,
      vmapped.
    - `workers`: chunks solved at once, in threads (default 1; `cpu_workers()` is one
      per CPU core, where one chunk keeps one core busy). The solutions do not depend on
      it. Opt-in, see `iter_solve`.

    **Returns:**

    The batched `Solution` (NumPy leaves, batch axis first, in the order of `phi`). Each
    element carries its own `result`: a failed solve never fails the batch, see
    `solution.converged`.
    """
    total = _batch_size(phi)
    if total == 0:
        raise ValueError("solve_batch: the batch is empty.")
    chunks = []
    for _, stop, sol in iter_solve(model, phi, chunk_size, solver=solver, workers=workers):
        chunks.append(sol)
        if progress is not None:
            progress(stop, total)
    if len(chunks) == 1:
        return chunks[0]
    return jtu.tree_map(lambda *xs: np.concatenate(xs, axis=0), *chunks)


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


__all__ = ["compiled_chunk_size", "cpu_workers", "iter_solve", "sample_tensions", "solve_batch"]
