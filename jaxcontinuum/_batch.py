"""Batched solves of many actuations: chunked, padded, one compilation (numerics only;
threads and the compile lock are `_scheduling`'s).

`solve_batch` is model-agnostic: it takes any `AbstractEquilibriumModel` and a pytree of
actuations whose array leaves share a leading batch axis (for a rod robot, a `RodLoads`
with `tensions` of shape `(batch, tendons)`), and solves them with `jaxcontinuum.solve`
under `vmap`, `chunk_size` at a time.

Compilation, not solving, dominates small batches, so every chunk is given the *same*
shape: the last one is padded and the padding dropped afterwards. Batches smaller than a
chunk are padded up to a power of two (at least 8), so that a session solving batches of
varying small sizes compiles a handful of shapes, not one per size.

On a CPU, one chunk keeps one core busy; `workers=cpu_workers()` solves one chunk per
core at once, in threads (`_scheduling.in_order`), and a batch of at most that many
chunks is split into that many (`compiled_chunk_size`). It is not the default: two
executions at once deadlocked inside XLA's CPU runtime on the snake model once (both
threads waiting in `BlockUntilReady`), though never in the rod's runs.

Each chunk is solved in two passes: a direct pass of every element with a short budget
(`DIRECT_STEPS`), then re-solves of its failures only (under `vmap` a solver's loop runs
until the slowest element is done, for every element), by the same method from the
model's start actuation where it has the `continuation_start` hook, then with load
continuation, then by Newton's method where Broyden's still fails. Where the batch is
the caller's tail on a CPU the re-solves run one at a time, in the model's own form;
elsewhere `FALLBACK_CHUNK` at a time, vmapped in the batch form.
"""

from collections.abc import Callable, Iterator

import equinox as eqx
import jax
import jax.lax as lax
import jax.numpy as jnp
import jax.tree_util as jtu
import numpy as np
from jaxtyping import PyTree

from . import _scheduling
from ._model import AbstractEquilibriumModel, supplies
from ._scheduling import _compile_once, _extend, _program_key, check_workers, in_order
from ._solution import _inf_norm, default_tol, RESULTS, Solution
from ._solve import batch_solver, solve
from ._solver.newton import _attempt, default_solver


def _solve_one_impl(model, phi, warm, max_steps, max_continuation_steps, kind="auto", from_start=False):
    """One actuation `phi` (no batch axis), as an element of `_solve_chunk_impl` solves
    it; `warm` is `(guess, use)` or None."""
    solver = batch_solver(kind, model)
    if from_start:
        # From the model's guess at its start actuation (its `continuation_start` hook),
        # continuing along the actuation from there; warm starts are not used.
        return solve(
            model,
            phi,
            solver=solver,
            max_steps=max_steps,
            max_continuation_steps=max_continuation_steps,
            continuation_start="model",
        )
    guess = model.initial_guess(model.check_actuation(phi))
    if warm is not None:
        guess = jnp.where(warm[1], warm[0], guess)
    return solve(
        model, phi, guess=guess, solver=solver, max_steps=max_steps, max_continuation_steps=max_continuation_steps
    )


def _solve_chunk_impl(model, phi, warm, max_steps, max_continuation_steps, kind="auto", from_start=False):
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
        guesses = eqx.filter_vmap(lambda p, g, u: jnp.where(u, g, model.initial_guess(model.check_actuation(p))))(
            phi, guesses, use
        )
    if max_continuation_steps == 0:
        return _direct_pass(model, phi, guesses, solver, max_steps)
    return eqx.filter_vmap(
        lambda p, g: solve(
            model, p, guess=g, solver=solver, max_steps=max_steps, max_continuation_steps=max_continuation_steps
        )
    )(phi, guesses)


# Under `vmap` every element of a batched `while_loop` pays the slowest one's iterations,
# so the direct pass evaluates every residual at its guess first and then solves only the
# unsolved elements, a block of three eighths of the chunk (at least 8) at a time, the
# largest residual first (a block then holds cases of similar difficulty): fewer, wider
# blocks win until the padding of a last block outweighs them.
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
    models' outputs are evaluated once, at the end."""
    size = guesses.shape[0]
    dtype = guesses.dtype
    tol = default_tol(dtype)
    zero = jnp.zeros((), dtype)
    solver = default_solver(tol) if solver is None else solver
    phi = eqx.filter_vmap(model.check_actuation)(phi)
    joint = supplies(model, "residual_and_outputs")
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
        value, ok, k, norm = eqx.filter_vmap(lambda p, g, f: _attempt(model, p, g, f, solver, max_steps, tol))(
            sub, guesses[idx], f0[idx]
        )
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
        result=eqx.filter_vmap(lambda c: RESULTS.where(c, RESULTS.successful, RESULTS.continuation_failed))(converged),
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


def _solve_chunk(model, phi, max_steps, max_continuation_steps, warm=None, kind="auto", from_start=False, one=False):
    """One vmapped chunk (or with `one`, a single actuation without a batch axis), through
    the runner now in use (`_scheduling.set_runner`; by default the jitted function)."""
    name, jitted = (
        ("jaxcontinuum._batch.solve_one", _solve_one_jit)
        if one
        else ("jaxcontinuum._batch.solve_chunk", _solve_chunk_jit)
    )
    return _scheduling.run(
        jitted,
        name,
        (model, phi, warm),
        (max_steps, max_continuation_steps, kind, from_start),
    )


# The direct pass's budget: most elements are solved in a few iterations, and one that
# is not is cheaper to re-solve on its own than to make the whole chunk iterate for it.
DIRECT_STEPS = 12
# Re-solves vmapped this many at a time (off the CPU tail): on a CPU a batch of 4 float64
# elements costs what one does, and a few failures fill it.
FALLBACK_CHUNK = 4
# A vmapped call of ~1000 rod solves deadlocked on 2 CPU cores inside jaxlib's batched
# LAPACK (getrf/trsm; its multi-threaded path starts near 926 6 x 6 matrices): chunks stay
# well below that.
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
            f"solve_batch: every array leaf of the actuation needs the same leading batch axis; got shapes {shapes}."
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
    tail: bool | None = None,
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
    - `tail`: whether this batch is the end of the caller's work, with nothing else solved
      beside its re-solves (default: when it has at most one chunk per worker). On a CPU
      the re-solves of a tail run one at a time, in the model's own form (latency
      matters there); otherwise `FALLBACK_CHUNK` at a time, vmapped (throughput
      matters). A caller that cuts a larger batch into calls (`sweep`) says which call
      is its tail.

    **Yields:**

    `(start, stop, solution)`: the `Solution` of actuations `start:stop`, as NumPy arrays
    with the batch axis first and the padding already dropped. Use this rather than
    `solve_batch` to keep only part of each chunk (the full outputs of a rod are a few
    kilobytes per solve).
    """
    num = _batch_size(phi)
    workers = check_workers(workers)
    size = compiled_chunk_size(num, chunk_size, workers) if pad_to is None else pad_to
    if pad_to is not None and pad_to < min(num, chunk_size):
        raise ValueError(f"pad_to={pad_to} is smaller than the chunks ({min(num, chunk_size)}).")
    place = (lambda x: x) if place is None else place
    # Failures of the direct pass are re-solved by the same method, first from the
    # model's start actuation where it has one (`continuation_start`), then with load
    # continuation from the unloaded state, and what Broyden's method still leaves
    # unconverged, by Newton's (see `DIRECT_STEPS`).
    fallbacks = [(solver, False)] + ([("newton", False)] if batch_solver(solver, model) is not None else [])
    if supplies(model, "continuation_start"):
        fallbacks.insert(0, (solver, True))
    # Re-solves of the direct pass's failures: one at a time on a CPU where the batch is
    # its tail (at most one chunk per worker, or as the caller says), in the model's own
    # form (see `FALLBACK_CHUNK`).
    tail = -(-num // size) <= workers if tail is None else tail
    one_at_a_time = tail and _cpu_only(place)
    single_model = host_arrays(model)
    # The model's form for vmapped solves (the rod's component-wise field), if it has one.
    model = host_arrays(model.for_batches())
    # Slice and pad on the host: a device array would be copied once per chunk anyway.
    phi = jtu.tree_map(np.asarray, phi)

    # What selects the compiled programs of a chunk, but for its size and method.
    key = _program_key(
        model,
        jtu.tree_map(lambda x: x[:1], phi),
        warm is None,
        getattr(place, "sharding", None),
        _scheduling.get_runner(),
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
        chunk = jax.device_get(
            _compile_once(
                _extend(key, "direct", size, solver),
                lambda: _solve_chunk(model, place(jtu.tree_map(take, phi)), DIRECT_STEPS, 0, start_at, solver),
            )
        )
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
            out = jax.device_get(
                _compile_once(
                    _extend(key, "again", width, again_by, from_start),
                    lambda: _solve_chunk(
                        run_on,
                        place_on(sub),
                        32,
                        24,
                        None if from_start or sub_warm is None else place_on(sub_warm),
                        again_by,
                        from_start,
                        one_at_a_time,
                    ),
                )
            )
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
            results = {int(i): chain(i) for i in failed} if share is None else share.run(start // size, failed, chain)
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
    share = _scheduling._TailShare(len(starts)) if one_at_a_time and 1 < len(starts) <= workers else None

    def one_chunk_shared(start):
        try:
            return one_chunk(start)
        except BaseException:
            share.abandon(start // size)
            raise

    yield from in_order(one_chunk if share is None else one_chunk_shared, starts, workers)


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


__all__ = ["compiled_chunk_size", "iter_solve", "solve_batch"]
