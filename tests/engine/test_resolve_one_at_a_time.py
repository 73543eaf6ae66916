"""On a CPU, `solve_batch` re-solves the failures of its direct pass one at a time,
without a batch axis and in the model's own form (not `for_batches()`): there a rod
solve in the matrix form costs 0.26-0.29 of a vmapped batch of 4 in the component form
(rao2021, a case needing continuation: 17 against 59 ms; one of 15 steps: 4.8 against
18.6 ms), and a case that needs many iterations holds up no others. Elsewhere
(accelerators) they stay in vmapped batches of `FALLBACK_CHUNK`.

The chain of `test_equilibrium_hook.py` compiles in seconds; its `LARGE` load fails the
direct pass (12 steps) and needs continuation.
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_equilibrium_hook import LARGE, PLAIN, SMALL

import jaxcontinuum as jc
from jaxcontinuum import _batch, _scheduling


class MarkedChain(type(PLAIN)):
    """The chain, with a batch form that is marked (the same equations)."""

    batched: bool = eqx.field(static=True, default=False)

    def for_batches(self):
        return dataclasses.replace(self, batched=True)


MODEL = MarkedChain(PLAIN.stiffness, PLAIN.hardening)
# Two direct-pass failures among easy cases.
LOADS = jnp.stack([SMALL, LARGE, 0.5 * SMALL, -LARGE, 2.0 * SMALL])


_SOLVE_CHUNK = _batch._solve_chunk


def _run(monkeypatch, cpu, warm=None, **kw):
    """`iter_solve` of `LOADS` (one chunk unless `kw` says otherwise), recording each
    compiled call as `(one, batch form, shape of the actuations)`; `cpu` stands for
    `_cpu_only`. Returns the solution of the whole batch and the calls."""
    calls = []

    def record(model, phi, max_steps, max_continuation_steps, warm=None, kind="auto", from_start=False, one=False):
        calls.append((one, model.batched, np.shape(phi)))
        return _SOLVE_CHUNK(model, phi, max_steps, max_continuation_steps, warm, kind, from_start, one)

    monkeypatch.setattr(_batch, "_solve_chunk", record)
    monkeypatch.setattr(_batch, "_cpu_only", lambda place: cpu)
    parts = [sol for _, _, sol in _batch.iter_solve(MODEL, LOADS, warm=warm, **kw)]
    sol = jax.tree_util.tree_map(lambda *x: np.concatenate(x), *parts)
    return sol, calls


@pytest.mark.parametrize("warm", [False, True], ids=["default-start", "warm-start"])
def test_resolves_run_one_at_a_time_on_a_cpu_and_agree_with_batched_ones(monkeypatch, warm):
    start = None
    if warm:
        # Warm starts (as `jc.sweep(warm_start=True)` gives them): exact ones for the
        # easy cases, a poor one (50 everywhere) for one failure, none for the other.
        exact = np.asarray(jc.solve_batch(MODEL, LOADS).value)
        poor = np.array([False, True, False, False, False])
        use = np.array([True, True, True, False, True])
        start = (np.where(poor[:, None], 50.0, exact), use)
    one, one_calls = _run(monkeypatch, True, start)
    batched, batched_calls = _run(monkeypatch, False, start)
    for sol in (one, batched):
        assert np.all(sol.converged) and np.all(np.asarray(sol.residual) <= 1e-9)
        np.testing.assert_array_equal(np.asarray(sol.num_continuation_steps) > 0, [False, True, False, True, False])
    np.testing.assert_allclose(one.value, batched.value, rtol=0, atol=1e-12)
    # The same iterations: a re-solve one at a time (no batch axis) is the batched one's
    # algorithm. Each is its own XLA program, whose last bits may round differently, and a
    # continuation of some 90 steps (about 25 attempts, each accepted or halved on whether
    # it converges within its budget) carries that into a few steps: under the suite's
    # codegen settings (tests/_xla.py) the two failures took 90 one at a time and 93
    # batched. So the counts of a continuation agree to 5 %; the direct solves exactly.
    diff = np.abs(np.asarray(one.num_steps) - np.asarray(batched.num_steps))
    assert np.all(diff <= np.maximum(1, 0.05 * np.asarray(batched.num_steps))), (
        one.num_steps,
        batched.num_steps,
    )
    np.testing.assert_array_equal(
        one.num_steps[~np.asarray(one.num_continuation_steps > 0)],
        batched.num_steps[~np.asarray(one.num_continuation_steps > 0)],
    )
    # The direct pass: vmapped, the batch form, the whole (padded) chunk.
    assert one_calls[0] == (False, True, (8, 5)) and batched_calls[0] == one_calls[0]
    # The re-solves of the two failures: one at a time, no batch axis, the model's own
    # form; or one padded batch of `FALLBACK_CHUNK`, in the batch form.
    assert one_calls[1:] and all(c == (True, False, (5,)) for c in one_calls[1:])
    assert len(one_calls[1:]) % 2 == 0
    assert batched_calls[1:] and all(c == (False, True, (_batch.FALLBACK_CHUNK, 5)) for c in batched_calls[1:])
    assert len(one_calls[1:]) == 2 * len(batched_calls[1:])


def test_resolves_are_vmapped_where_other_chunks_run_beside_them(monkeypatch):
    """One at a time only where the batch is its own tail (at most a chunk per worker):
    in chunks of 2 (three chunks, one worker) the direct passes of the later chunks
    follow the re-solves of the earlier ones, and the re-solves stay vmapped (a
    caller cutting a batch into calls says which call is the tail: `tail`)."""
    one, _ = _run(monkeypatch, True)
    wide, calls = _run(monkeypatch, True, chunk_size=2)
    resolves = [c for c in calls if c[2] != (2, 5)]
    assert resolves and all(c == (False, True, (_batch.FALLBACK_CHUNK, 5)) for c in resolves)
    np.testing.assert_allclose(wide.value, one.value, rtol=0, atol=1e-12)
    assert np.all(wide.converged)
    _, calls = _run(monkeypatch, True, chunk_size=2, tail=True)
    resolves = [c for c in calls if c[2] != (2, 5)]
    assert resolves and all(c == (True, False, (5,)) for c in resolves)


class _Device:
    def __init__(self, platform):
        self.platform = platform


class _Place:
    """A stand-in for `place` with a `sharding` over the given devices."""

    def __init__(self, *platforms):
        self.sharding = type("S", (), {"device_set": {_Device(p) for p in platforms}})()


def test_cpu_only_reads_the_devices_of_the_placement():
    assert _batch._cpu_only(_Place("cpu", "cpu"))
    assert not _batch._cpu_only(_Place("gpu"))
    assert not _batch._cpu_only(_Place("cpu", "gpu"))
    # Without a sharding: the default device.
    assert _batch._cpu_only(lambda x: x) == (jax.devices()[0].platform == "cpu")


def _run_share(share, jobs):
    """`share.run(chunk, items, work)` for each `(chunk, items, work)` of `jobs`, each in
    its own thread, started together; returns `{chunk: results or the exception}`."""
    import threading

    out, barrier = {}, threading.Barrier(len(jobs))

    def go(chunk, items, work):
        barrier.wait()
        try:
            out[chunk] = share.run(chunk, items, work)
        except Exception as e:
            out[chunk] = e

    threads = [threading.Thread(target=go, args=job) for job in jobs]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert not any(t.is_alive() for t in threads)
    return out


def test_a_thread_without_resolves_left_takes_another_chunks():
    """`_TailShare`: chunk 0 has no failure, chunk 1 has four that take 50 ms each; the
    thread of chunk 0 takes some of them, and each chunk gets all of its own results
    (computed by its own function, wherever it ran)."""
    import threading
    import time

    share = _scheduling._TailShare(2)
    ran_on = {}

    def slow(chunk):
        def work(i):
            ran_on[(chunk, i)] = threading.current_thread().name
            time.sleep(0.05)
            return (chunk, i * i)

        return work

    out = _run_share(share, [(0, [], slow(0)), (1, [3, 5, 7, 9], slow(1))])
    assert out[0] == {}
    assert out[1] == {i: (1, i * i) for i in (3, 5, 7, 9)}
    assert len(set(ran_on.values())) == 2  # both threads re-solved chunk 1's failures


def test_shared_resolves_raise_in_the_owners_thread_and_abandoned_chunks_free_the_others():
    def failing(i):
        if i == 2:
            raise ValueError("no equilibrium")
        return i

    out = _run_share(_scheduling._TailShare(2), [(0, [1], lambda i: i), (1, [2, 4], failing)])
    assert out[0] == {1: 1}
    assert isinstance(out[1], ValueError) and "no equilibrium" in str(out[1])
    # A chunk whose direct pass failed never registers: the other returns all the same.
    share = _scheduling._TailShare(2)
    share.abandon(1)
    assert _run_share(share, [(0, [1, 2], lambda i: -i)]) == {0: {1: -1, 2: -2}}


def test_two_chunks_share_their_resolves_and_agree_with_unshared_ones(monkeypatch):
    """16 actuations on 2 workers: two chunks of 8, each on its own thread, every
    direct-pass failure in the second. Shared between the threads, the re-solves give
    the solutions they give without sharing (each failure's fallbacks are the same
    solves, one at a time)."""
    loads = jnp.concatenate(
        [
            jnp.stack([SMALL * (1 + 0.1 * k) for k in range(8)]),
            jnp.stack([LARGE, -LARGE, 1.1 * LARGE, -1.1 * LARGE, SMALL, 0.5 * SMALL, 2.0 * SMALL, -SMALL]),
        ]
    )
    monkeypatch.setattr(_batch, "_cpu_only", lambda place: True)
    runs = []
    share_class = _scheduling._TailShare

    class Recorded(share_class):
        def run(self, chunk, items, work):
            runs.append((chunk, list(items)))
            return super().run(chunk, items, work)

    monkeypatch.setattr(_scheduling, "_TailShare", Recorded)
    shared = jc.solve_batch(MODEL, loads, workers=2)
    assert sorted(runs) == [(0, []), (1, [0, 1, 2, 3])]
    monkeypatch.setattr(_scheduling, "_TailShare", lambda num_chunks: None)
    alone = jc.solve_batch(MODEL, loads, workers=2)
    for sol in (shared, alone):
        assert np.all(sol.converged) and np.all(np.asarray(sol.residual) <= 1e-9)
    np.testing.assert_array_equal(np.asarray(shared.num_continuation_steps) > 0, [False] * 8 + [True] * 4 + [False] * 4)
    np.testing.assert_allclose(shared.value, alone.value, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(shared.num_steps, alone.num_steps)
    np.testing.assert_array_equal(shared.num_continuation_steps, alone.num_continuation_steps)
