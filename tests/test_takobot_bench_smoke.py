"""Smoke run of `benchmarks/bench_takobot.py --quick` (slow: compiles the solve, the
vmapped solve, an IK step and a 50-step IK task for n = 7 and 10)."""

import importlib.util
import json
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_takobot.py"


@pytest.mark.slow
def test_bench_takobot_quick(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_takobot", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "bench.json"
    res = mod.main(["--quick", "--out", str(out)])
    data = json.loads(out.read_text())
    assert data["config"]["quick"] and [r["n"] for r in data["sizes"]] == [7, 10]
    for row in res["sizes"]:
        assert row["converged"] == 1.0 and row["batch_converged"] == 1.0
        assert row["baseline_converged"] == 1.0
        # The NumPy baseline is an independent implementation of the same residual.
        assert row["tip_max_difference_m"] < 1e-9
        # 1 mm steps: second-order error, largest on the first step (~0.1 mm measured).
        assert row["ik_task_converged"] and row["ik_task_max_error_m"] < 4e-4
        assert row["solve_median_ms"] > 0 and row["ratio_baseline_over_jax"] > 0
        # The Jacobian hook and the default forward-mode path solve the same problem
        # (measured: tips equal to 4e-15 m up to n = 100).
        assert row["forward_mode_tip_max_difference_m"] < 1e-12
        assert row["solve_median_cpu_ms"] > 0 and row["mean_continuation_steps"] >= 0
