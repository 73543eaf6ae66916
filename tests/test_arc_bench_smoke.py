"""Smoke run of the CC inverse-kinematics benchmark (`benchmarks/bench_arc.py --quick`)."""

import importlib.util
import json
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_arc.py"


@pytest.mark.slow
def test_bench_arc_quick(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_arc", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "b.json"
    bench.main(["--quick", "--out", str(out)])
    data = json.loads(out.read_text())
    assert {"machine", "target_set", "jax", "baseline_newton_fd", "baseline_scipy_least_squares",
            "ratios", "published_reference", "targets"} <= set(data)
    jax_row = data["jax"]
    assert jax_row["num_targets"] == 1000
    # Every quick target is reachable by construction; the success target is 99.9 %.
    assert data["targets"]["success_ge_99_9_percent"]["met"]
    # The configurations reproduce the targets in the baseline's own NumPy kinematics.
    assert jax_row["max_error_numpy_check_m"] <= 1.0e-6 + 1e-12
    assert jax_row["max_bend_rad"] <= 3.1415926535 / 2 * (1 + 1e-9)
    assert jax_row["solves_per_s"] > 0 and jax_row["compile_s_estimate"] is not None
    for key in ("baseline_newton_fd", "baseline_scipy_least_squares"):
        assert data[key]["num_targets"] == 30 and data[key]["mean_ms"] > 0
    assert data["published_reference"]["mean_solve_ms"] == 42.7
