"""Smoke run of benchmarks/bench_snake.py --quick (slow: compiles the optimiser)."""

import json
import sys

import pytest

from helpers import BENCHMARKS


@pytest.mark.slow
def test_bench_snake_quick(tmp_path):
    sys.path.insert(0, str(BENCHMARKS))
    import bench_snake

    out = tmp_path / "bench_snake.json"
    bench_snake.main(["--quick", "--out", str(out)])
    data = json.loads(out.read_text())
    for row in data["trajectory_241"].values():
        assert row["reachable"] == 241
        assert row["max_error_m"] <= 1e-3  # the target: 1 mm at every point
    # The NumPy/fsolve baseline solves the same model.
    assert data["baseline_tip_agreement_m"] < 1e-6
    de = data["differential_evolution"]
    assert de["ours_equal_error_max_m"] <= de["max_error_m"]
