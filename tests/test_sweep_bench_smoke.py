"""Smoke run of the sweep benchmark (`benchmarks/bench_sweep.py --quick`): 512 rao2021
solves streamed to disk, peak memory reported, against the SciPy baseline."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_sweep.py"


@pytest.mark.slow
def test_bench_sweep_quick(tmp_path):
    out = tmp_path / "bench_sweep.json"
    proc = subprocess.run([sys.executable, str(BENCH), "--quick", "--out", str(out)],
                          capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-4000:]
    r = json.loads(out.read_text())
    assert r["n"] == 512 and r["converged_fraction"] > 0.99
    assert r["solves_per_s"] > 0 and r["ratio_vs_baseline"] > 1.0
    assert r["rss_mb"]["after_sweep"] >= r["rss_mb"]["after_compile"] > 0
    assert "solves/s" in proc.stdout
