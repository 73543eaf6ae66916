"""Smoke run of the dong2025 benchmark (`benchmarks/bench_dong2025.py --quick`). Slow: it
compiles the single, batched and gradient solves of the robot and runs the SciPy model."""

import importlib.util
import json
from pathlib import Path

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

BENCH = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_dong2025.py"


@pytest.mark.slow
def test_bench_dong2025_quick(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_dong2025", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "b.json"
    bench.main(["--quick", "--out", str(out)])
    data = json.loads(out.read_text())
    assert {"machine", "compile", "single", "batched", "gradient", "baseline", "agreement", "ratios"} <= set(data)
    assert all(data["single"]["converged"])
    assert data["batched"][0]["converged"] == data["batched"][0]["batch"]
    # The two models of the same robot agree (SciPy RK45 at rtol 1e-6: ~1e-5 m).
    assert data["agreement"]["max_tip_distance_m"] < 1e-4
    # The implicit-function gradient matches the baseline's central differences in sign
    # and size (the baseline's RK45 tolerance limits its differences to ~1e-2 relative).
    fd = np.array(list(data["baseline"]["fd_gradient_flexible_tip_height"].values()))
    ift = np.array(data["baseline"]["ift_gradient_same_params"])
    np.testing.assert_allclose(ift, fd, rtol=5e-2, atol=1e-6)
    assert all(v > 0 for v in data["ratios"].values())
