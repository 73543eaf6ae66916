"""Smoke run of the forward-solve benchmark (`benchmarks/bench_rod.py --quick`).

Slow: it compiles the single, batched (one size with --quick: each batch size is its own
compiled program) and gradient solves of rao2021, a few minutes on two CPU cores.
"""

import importlib.util
import json
from pathlib import Path

import jax
import pytest

# tests/conftest.py enables float64 too; the benchmark itself also does.
jax.config.update("jax_enable_x64", True)

BENCH = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_rod.py"

EXPECTED_KEYS = {
    "machine",
    "config",
    "cases",
    "compile",
    "single",
    "single_zero_guess",
    "warm",
    "batched",
    "gradient",
    "baseline",
    "agreement",
    "hard_case",
    "published_reference",
    "targets",
    "total_wall_s",
}


def _load_bench():
    spec = importlib.util.spec_from_file_location("bench_rod", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_bench_rod_quick(tmp_path):
    bench = _load_bench()
    out = tmp_path / "b.json"
    bench.main(["--quick", "--out", str(out)])
    data = json.loads(out.read_text())

    assert EXPECTED_KEYS <= set(data)
    machine = data["machine"]
    for key in ("platform", "cpu_count", "versions", "jax_device", "x64"):
        assert key in machine
    for pkg in ("jax", "jaxlib", "equinox", "diffrax", "optimistix", "numpy", "scipy"):
        assert pkg in machine["versions"]
    assert machine["x64"] is True

    # Every quick-run case converged: single (cold and warm), hard case, batched.
    single, warm = data["single"], data["warm"]
    assert single["num_cases"] == len(data["cases"]) > 0
    assert all(c["converged"] for c in single["per_case"])
    assert single["fraction_converged"] == 1.0
    assert all(c["converged"] for c in warm["per_case"])
    assert data["hard_case"]["jax"]["converged"]
    ran = [row for row in data["batched"] if not row["skipped"]]
    # --quick runs one batch size (one vmapped compilation); the full run adds 1, 100, 1000,
    # 10000. Batch 10's elements need different numbers of Newton iterations (1 to
    # 11 in the full run's JSON), so the vmapped while loop's common stopping is exercised.
    assert [row["batch_size"] for row in ran] == [10]
    assert all(row["num_calls_per_batch"] == 1 for row in ran)
    for row in ran:
        assert row["fraction_converged"] == 1.0
        assert row["solves_per_s"] > 0
    assert data["targets"]["every_case_converges"]["met"]

    for key in ("single_s", "batched_s", "gradient_s"):
        assert data["compile"][key] is not None
    for key in ("median_ms", "p90_ms", "mean_newton_iterations", "mean_continuation_steps"):
        assert single[key] is not None

    grad = data["gradient"]
    assert grad["ok"] and grad["all_finite"], grad
    assert grad["ratio_to_single_solve"] > 0

    base = data["baseline"]
    assert base["num_cases"] == single["num_cases"]
    assert base["ratio_to_jax_single"] > 0
    # Without a tip force the JAX tips agree with the SciPy reference mode (about a
    # micrometre by design; with a tip force the reference's omitted boundary kink forces
    # show, see the benchmark's agreement note).
    agreement = data["agreement"]
    assert agreement["num_reference_cases"] >= 1
    assert agreement["reference_max_um_no_tip_force"] < 10.0
    assert agreement["jax_max_base_balance_N"] < 1e-6

    assert set(data["targets"]) == {
        "every_case_converges",
        "single_solve_le_2ms",
        "batched_ge_2000_per_s",
        "gradient_le_3x_solve",
    }
    assert data["published_reference"]["median_solve_ms"] == 47.0
