"""`jaxcontinuum.sweep`: chunked, sharded, streamed to disk, resumable. A toy model
(a nonlinear spring per coordinate, compiled in a second) exercises the machinery; the
rod's batched solves are covered by tests/cli/test_cli.py and the benchmarks."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from _xla import subprocess_env
from helpers import Springs, springs_root

import jaxcontinuum as jc

MODEL = Springs(jnp.asarray(2.0))
FORCES = np.linspace(-5.0, 40.0, 50 * 2).reshape(50, 2)
# What a converged sample guarantees: |w| <= tol = 1e-9 with w = (k v + v^3 - f) / (1 + |f|),
# and w(v) - w(v*) = (k + 3 xi^2)(v - v*) / (1 + |f|) for some xi, so
# |v - v*| <= tol (1 + |f|) / k. (Broyden's method, the batched default, may stop anywhere
# inside that bound when it runs out of direct steps; Newton lands far inside it.)
ROOT_ATOL = 1e-9 * (1.0 + np.abs(FORCES)) / 2.0


def _near_roots(value, forces=FORCES, atol=ROOT_ATOL):
    assert np.all(np.abs(value - springs_root(forces)) <= atol)


def test_sweep_in_memory_matches_closed_form():
    res = jc.sweep(MODEL, FORCES, chunk_size=16)
    assert res["value"].shape == (50, 2)
    assert np.all(res["result"] == 0) and np.all(res["residual"] <= 1e-9)
    _near_roots(res["value"])
    np.testing.assert_allclose(res["outputs"]["v"], res["value"], rtol=0, atol=0)


def test_sweep_streams_and_resumes(tmp_path):
    out = tmp_path / "sw"
    calls = []

    def stop_after_two(done, total):
        calls.append(done)
        if len(calls) == 2:
            raise KeyboardInterrupt  # an interrupted sweep

    with pytest.raises(KeyboardInterrupt):
        jc.sweep(MODEL, FORCES, out=out, chunk_size=16, keep=lambda o: o["v"], progress=stop_after_two)
    chunks = sorted(p.name for p in out.glob("chunk_*.npz"))
    assert chunks == ["chunk_000000.npz", "chunk_000001.npz"]
    assert not list(out.glob(".*tmp"))  # nothing half-written
    with pytest.raises(ValueError, match="2 of 4 chunks missing"):
        jc.load_sweep(out)

    seen = []
    res = jc.sweep(MODEL, FORCES, out=out, chunk_size=16, keep=lambda o: o["v"], progress=lambda d, t: seen.append(d))
    # The rerun starts from the 32 samples on disk and solves only the last two chunks.
    assert seen == [32, 48, 50]
    _near_roots(res["value"])
    np.testing.assert_allclose(res["outputs"]["outputs"], res["value"], rtol=0, atol=0)
    assert json.loads((out / "manifest.json").read_text())["total"] == 50


def test_sweep_refuses_a_directory_of_another_sweep(tmp_path):
    out = tmp_path / "sw"
    jc.sweep(MODEL, FORCES[:8], out=out, chunk_size=8)
    with pytest.raises(ValueError, match="different sweep.*actuations"):
        jc.sweep(MODEL, FORCES[:8] + 1.0, out=out, chunk_size=8)
    with pytest.raises(ValueError, match="different sweep.*model"):
        jc.sweep(Springs(jnp.asarray(3.0)), FORCES[:8], out=out, chunk_size=8)


def test_sweep_refuses_an_out_that_is_not_a_directory(tmp_path):
    path = tmp_path / "file"
    path.write_text("kept")
    with pytest.raises(ValueError, match="out=.*file.*not a directory"):
        jc.sweep(MODEL, FORCES[:8], out=path, chunk_size=8)
    assert path.read_text() == "kept"


def test_auto_chunk_size_is_bounded_by_memory():
    one = FORCES[0]
    assert jc.auto_chunk_size(MODEL, one) == 256  # small outputs: the CPU default
    # 1 kB of memory: a single solve per chunk, never zero.
    assert jc.auto_chunk_size(MODEL, one, memory=1024) == 1
    assert jc.auto_chunk_size(MODEL, one, num_devices=2, memory=1024) == 2
    with pytest.raises(ValueError, match="empty"):
        jc.sweep(MODEL, FORCES[:0])


_TWO_DEVICES = textwrap.dedent(
    """
    import os, sys
    sys.path[:0] = [{tests!r}, {helpers!r}]
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    assert len(jax.local_devices()) == 2, jax.local_devices()
    import jaxcontinuum as jc
    from test_sweep import MODEL, FORCES
    two = jc.sweep(MODEL, FORCES, chunk_size=16)
    one = jc.sweep(MODEL, FORCES, chunk_size=16, devices=jax.local_devices()[:1])
    np.save({out!r}, np.stack([two["value"], one["value"]]))
    """
)


def test_two_forced_host_devices_give_the_same_results(tmp_path):
    out = tmp_path / "values.npy"
    script = _TWO_DEVICES.format(tests=str(Path(__file__).parent), helpers=str(Path(__file__).parents[1]), out=str(out))
    env = subprocess_env(XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    two, one = np.load(out)
    np.testing.assert_array_equal(two, one)
    _near_roots(two)


def test_warm_start_along_a_grid(tmp_path):
    # A 10 x 10 grid of forces, flattened row by row; chunk_size = 10 columns, so each
    # sample starts from its neighbour in the previous row. Same roots as cold starts
    # (to the solver's tolerance), fewer Newton iterations in all (the neighbour is
    # close), and a resumed sweep continues from the solutions on disk.
    rows = np.linspace(0.0, 30.0, 10)
    grid = rows[:, None, None] + np.linspace(0.0, 1.0, 10)[None, :, None] * np.array([1.0, -1.0])
    forces = grid.reshape(100, 2)
    cold = jc.sweep(MODEL, forces, chunk_size=10)
    warm = jc.sweep(MODEL, forces, chunk_size=10, warm_start=True)
    assert np.all(warm["result"] == 0)
    np.testing.assert_allclose(warm["value"], springs_root(forces), rtol=0, atol=1e-10)
    # The first row has no neighbour: it starts cold, identically.
    np.testing.assert_array_equal(warm["num_steps"][:10], cold["num_steps"][:10])
    assert warm["num_steps"][10:].sum() < 0.8 * cold["num_steps"][10:].sum()

    out = tmp_path / "warm"
    calls = []

    def stop_after_three(done, total):
        calls.append(done)
        if len(calls) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        jc.sweep(MODEL, forces, out=out, chunk_size=10, warm_start=True, progress=stop_after_three)
    resumed = jc.sweep(MODEL, forces, out=out, chunk_size=10, warm_start=True)
    np.testing.assert_array_equal(resumed["num_steps"], warm["num_steps"])
    np.testing.assert_array_equal(resumed["value"], warm["value"])
    # A directory of the cold sweep is not resumed as a warm-started one.
    jc.sweep(MODEL, forces[:20], out=tmp_path / "cold", chunk_size=10)
    with pytest.raises(ValueError, match="warm_start"):
        jc.sweep(MODEL, forces[:20], out=tmp_path / "cold", chunk_size=10, warm_start=True)


# ---- chunks in threads ---------------------------------------------------------------


def test_workers_do_not_change_the_results(tmp_path):
    calls = {}
    sols = {}
    for w in (1, 2, 3):
        calls[w] = []
        sols[w] = jc.solve_batch(MODEL, FORCES, chunk_size=8, workers=w, progress=lambda d, t, w=w: calls[w].append(d))
    for w in (2, 3):
        np.testing.assert_array_equal(sols[w].value, sols[1].value)
        np.testing.assert_array_equal(sols[w].num_steps, sols[1].num_steps)
        assert calls[w] == calls[1] == list(range(8, 50, 8)) + [50]
    _near_roots(sols[2].value)
    one = jc.sweep(MODEL, FORCES, chunk_size=8, workers=1)
    two = jc.sweep(MODEL, FORCES, out=tmp_path / "two", chunk_size=8, workers=2)
    for key in ("value", "result", "num_steps", "residual"):
        np.testing.assert_array_equal(two[key], one[key])


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_bad_workers_are_refused(bad):
    with pytest.raises(ValueError, match="workers"):
        jc.solve_batch(MODEL, FORCES[:4], workers=bad)
    with pytest.raises(ValueError, match="workers"):
        jc.sweep(MODEL, FORCES[:4], workers=bad)


def test_in_order_runs_items_together_and_yields_them_in_order():
    import threading
    import time

    from jaxcontinuum._scheduling import in_order

    barrier = threading.Barrier(2, timeout=30)
    log = []

    def fn(i):
        log.append(("start", i))
        if i in (1, 2):
            barrier.wait()  # only passes if items 1 and 2 run at the same time
            time.sleep(0.2 if i == 1 else 0.0)  # 2 finishes first ...
        log.append(("end", i))
        return i

    assert list(in_order(fn, range(4), workers=2)) == [0, 1, 2, 3]  # ... yielded after 1
    assert log.index(("end", 2)) < log.index(("end", 1))
    # One at a time: each item starts after the one before has ended.
    log.clear()
    assert list(in_order(fn, [0, 3], workers=1)) == [0, 3]
    assert log == [("start", 0), ("end", 0), ("start", 3), ("end", 3)]
    assert list(in_order(fn, [], workers=2)) == []

    def fails(i):
        if i == 2:
            raise RuntimeError("item 2")
        return i

    with pytest.raises(RuntimeError, match="item 2"):
        list(in_order(fails, range(5), workers=2))


def test_a_program_compiles_once_when_threads_first_call_it_together():
    import threading
    import time

    from jaxcontinuum._scheduling import _compile_once, in_order

    key = ("test", object())  # never seen before
    log = []
    lock = threading.Lock()
    running = [0]

    def call():
        with lock:
            running[0] += 1
            log.append(("start", running[0]))
        time.sleep(0.2)
        with lock:
            running[0] -= 1
            log.append(("end", running[0]))
        return "done"

    # Four threads call the program at once: the first call holds the others back until
    # it is done (it would compile the program); after that they run together.
    assert list(in_order(lambda i: _compile_once(key, call), range(8), workers=4)) == ["done"] * 8
    assert log[:2] == [("start", 1), ("end", 0)]
    assert max(n for what, n in log if what == "start") > 1
    assert _compile_once(None, lambda: 3) == 3  # unhashable programs: no lock


def test_cpu_workers():
    import jax

    cores = len(os.sched_getaffinity(0))
    assert jc.cpu_workers() == cores  # one CPU device here
    cpu = jax.local_devices()[0]
    assert jc.cpu_workers([cpu] * 2) == max(1, cores // 2)

    class Accelerator:
        platform = "gpu"

    assert jc.cpu_workers([Accelerator()]) == 1
    from jaxcontinuum._scheduling import check_workers

    assert check_workers(None) == 1  # threads are opt-in


def test_default_chunks_share_the_memory_between_workers(tmp_path, monkeypatch):
    from jaxcontinuum import _sweep

    memory = 200_000  # bytes: small enough to bound the chunk below 256
    monkeypatch.setattr(_sweep, "_available_memory", lambda: memory)
    one = FORCES[0]
    full, half = (jc.auto_chunk_size(MODEL, one, memory=m) for m in (memory, memory // 2))
    assert full > half > 1
    for workers, expected in ((1, full), (2, half)):
        out = tmp_path / f"w{workers}"
        res = jc.sweep(MODEL, FORCES, out=out, workers=workers)
        assert json.loads((out / "manifest.json").read_text())["chunk_size"] == expected
        _near_roots(res["value"])
    # warm_start solves one chunk at a time: the whole memory for it.
    jc.sweep(MODEL, FORCES, out=tmp_path / "warm", workers=2, warm_start=True)
    assert json.loads((tmp_path / "warm" / "manifest.json").read_text())["chunk_size"] == full
