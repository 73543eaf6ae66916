"""`benchmarks/results_table.py` on synthetic run JSONs: the latest full run of each
benchmark becomes its table (fast, no JAX)."""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import results_table


def _run(bench, date, figures, quick=False, commit="abc123def4567890"):
    return {
        "benchmark": bench,
        "schema": 1,
        "date": date,
        "quick": quick,
        "command": f"python benchmarks/{bench}.py",
        "machine": {
            "cpu_model": "Test CPU 9000",
            "cpu_count": 2,
            "memory_bytes": 8 * 2**30,
            "jax_device": "TFRT_CPU_0",
        },
        "versions": {"python": "3.11.0", "jax": "0.10.2", "git_commit": commit, "git_dirty": False},
        "figures": figures,
    }


def test_latest_run_per_benchmark(tmp_path):
    results = tmp_path / "results"
    (results / "reference").mkdir(parents=True)
    old = _run(
        "bench_rod",
        "2026-01-01T00:00:00Z",
        [
            {
                "name": "single solve, median",
                "value": 9.0,
                "unit": "ms",
                "baseline": None,
                "ratio": None,
                "slowest": None,
            }
        ],
        commit="0ld0ld0ld0ld0ld",
    )
    new = _run(
        "bench_rod",
        "2026-02-01T00:00:00Z",
        [
            {
                "name": "single solve, median",
                "value": 1.25,
                "unit": "ms",
                "baseline": "SciPy baseline",
                "ratio": 300.0,
                "slowest": "case 3: 4.10 ms",
            },
            {"name": "tips | max", "value": 2.5e-7, "unit": "um", "baseline": None, "ratio": None, "slowest": None},
        ],
    )
    # A later quick run does not replace a full one; a reference is not a run.
    quick = _run("bench_rod", "2026-03-01T00:00:00Z", [], quick=True)
    other = _run(
        "bench_arc",
        "2026-01-15T12:00:00Z",
        [
            {
                "name": "batched IK",
                "value": 123456.0,
                "unit": "solves/s",
                "baseline": "NumPy Newton",
                "ratio": 250.0,
                "slowest": None,
            }
        ],
    )
    for name, run in (
        ("bench_rod-20260101T000000Z", old),
        ("bench_rod-20260201T000000Z", new),
        ("bench_rod-20260301T000000Z", quick),
        ("bench_arc-20260115T120000Z", other),
    ):
        (results / f"{name}.json").write_text(json.dumps(run))
    (results / "reference" / "bench_rod.json").write_text(json.dumps({"benchmark": "bench_rod", "tips": []}))
    out = tmp_path / "RESULTS.md"

    assert results_table.main(["--results", str(results), "--out", str(out)]) == 0
    text = out.read_text()
    assert text.index("## bench_arc") < text.index("## bench_rod")
    assert "| single solve, median | 1.25 | ms | 300 x (SciPy baseline) | case 3: 4.10 ms |" in text
    assert "tips \\| max" in text and "2.50e-07" in text
    assert "| batched IK | 1.23e+05 | solves/s | 250 x (NumPy Newton) |  |" in text
    assert "commit abc123def456" in text and "0ld0ld" not in text and "(quick)" not in text
    assert "Test CPU 9000, 2 cores, 8 GiB, TFRT_CPU_0" in text
    assert "bench_rod-20260201T000000Z.json" in text


def test_no_runs(tmp_path):
    out = tmp_path / "RESULTS.md"
    results_table.main(["--results", str(tmp_path), "--out", str(out)])
    assert "No runs are recorded yet." in out.read_text()


def test_where_runs_write(tmp_path):
    """A full run writes into the record, a quick one elsewhere unless `--out` says so."""
    import datetime

    import _common

    now = datetime.datetime(2026, 5, 1, 12, 30, 5, tzinfo=datetime.timezone.utc)
    full = _common.output_path("bench_rod", None, quick=False, now=now)
    assert full == _common.RESULTS_DIR / "bench_rod-20260501T123005Z.json"
    quick = _common.output_path("bench_rod", None, quick=True, now=now)
    assert _common.RESULTS_DIR not in quick.parents and quick.name == full.name
    assert _common.output_path("bench_rod", tmp_path / "x.json", quick=True) == tmp_path / "x.json"
