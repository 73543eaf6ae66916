import os
import sys
from pathlib import Path

# The shared helpers (`helpers.py`, `_closed_forms.py`, `_takobot.py`) sit here, beside the
# test folders (engine/, models/, transforms/, cli/, project/) that import them.
sys.path.insert(0, str(Path(__file__).resolve().parent))

# Before NumPy (hence OpenBLAS) is first imported: one BLAS thread per process. The
# suite runs on 2 shared cores, where OpenBLAS's default pool of one thread per core
# made a dense 299 x 299 LU take 170 ms instead of 1.3 ms (TakoBot benchmark, load
# average 8). An explicit setting in the environment is respected.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# Compile the suite's programs with LLVM's cheap settings (`_xla.py` says why). Only this
# process's backend is configured here (the variable is restored once it is up);
# subprocesses get them from `_xla.subprocess_env`.
from _xla import with_flags  # noqa: E402

_XLA_FLAGS = os.environ.get("XLA_FLAGS")
os.environ["XLA_FLAGS"] = with_flags(_XLA_FLAGS)

import jax  # noqa: E402

jax.devices()  # the CPU backend reads XLA_FLAGS here
if _XLA_FLAGS is None:
    del os.environ["XLA_FLAGS"]
else:
    os.environ["XLA_FLAGS"] = _XLA_FLAGS

# float64 is the reference precision of the library (README: "Precision").
jax.config.update("jax_enable_x64", True)

# The command line turns on JAX's persistent compilation cache (and equinox's NaN mode
# for runtime checks, which the cache needs). Tests call `cli.main` in-process: keep both
# off here, so no test depends on, or leaves behind, state in ~/.cache. Subprocesses
# inherit this; the test of the cache sets its own directory.
os.environ["JAXCONTINUUM_CACHE_DIR"] = ""


import gc  # noqa: E402

import pytest  # noqa: E402

# A worker drops its compiled executables once it holds more than this much memory.
_MAX_RESIDENT_BYTES = 3 * 2**30


def _resident_bytes() -> int | None:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return None


@pytest.fixture(autouse=True, scope="module")
def _free_compiled_code():
    """Drop every compiled executable after a test module once the process holds more
    than `_MAX_RESIDENT_BYTES` (or always, where that cannot be read).

    One pytest process compiles a few hundred solver programs across the suite; kept
    alive together they grew the process past 6 GB and twice crashed XLA's compiler
    (a segmentation fault late in the run, in a different test each time). Below the
    bound they stay: the library's own jitted functions (`jc.solve` on the preset robots
    of `helpers.py`) are then compiled once for the modules that share them. No test
    depends on what was compiled before it (trace counts are asserted on functions a
    test defines itself).
    """
    yield
    resident = _resident_bytes()
    if resident is None or resident > _MAX_RESIDENT_BYTES:
        jax.clear_caches()
        gc.collect()


# The test files that take longest, longest first: the slow stage's, then the fast
# stage's (durations of this session's verification). pytest-xdist (`--dist loadfile`) hands out whole files in
# collection order, so starting these first keeps the two workers busy to the end
# instead of leaving one long file running alone. Order within a file is unchanged.
_HEAVY_FIRST = (
    "test_benchmarks_smoke.py",
    "test_notebooks.py",
    "test_dong2025_slow.py",
    "test_presets_cli.py",
    "test_cli_calibrate.py",
    "test_cli_ik.py",
    "test_calibration_synthetic.py",
    "test_precision.py",
    "test_rod_physics.py",
    "test_cli.py",
    "test_gradients.py",
    "test_dong2025_robot.py",
    "test_rod_closed_forms.py",
    "test_bad_input.py",
    "test_displacement_tendons.py",
    "test_snake_model.py",
    "test_takobot_model.py",
    "test_export_cache.py",
)


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(_HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
