"""Smoke run of `benchmarks/bench_calibration.py --quick` (slow: compiles the 3-segment
FTDCR v4 solve and its parameter Jacobian; needs ../shared/data)."""

import importlib.util
import json
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_calibration.py"
DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "opencr-ftdcr-v4"


@pytest.mark.slow
@pytest.mark.skipif(not DATA.exists(), reason=f"opencr-ftdcr-v4 data not found at {DATA}")
def test_bench_calibration_quick(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_calibration", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "bench.json"
    mod.main(["--quick", "--out", str(out)])
    data = json.loads(out.read_text())
    assert data["config"]["quick"]
    lm, powell = data["lm"], data["powell"]
    # Two LM iterations on 16 samples (39 parameter entries: 16 x 3 = 48 coordinates).
    # LM accepts only decreasing steps, so the fit is at most the prior's error.
    assert 0 < lm["train_rmse_mm"] <= data["prior"]["train_rmse_mm"]
    assert lm["val_rmse_mm"] > 0 and powell["val_rmse_mm"] > 0 and powell["evaluations"] > 1
    # Powell's budget (30 s with --quick) is enforced per evaluation: it may overrun by one
    # evaluation (seconds of solves with continuation on a loaded machine), not by a sweep.
    assert powell["seconds"] <= powell["budget_s"] + 30.0
    assert 1 <= len(powell["starts"]) <= 3
