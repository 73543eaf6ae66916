"""Smoke runs of every benchmark's `--quick` path (`benchmarks/bench_*.py`), checking the
JSON each writes (to a temporary directory: `--out`) and the record's common keys
(`benchmarks/_common.py`).

Slow: their time is almost all XLA compilation of their models' solves (single, batched,
gradient, IK or calibration programs). The benchmarks run in two processes
(`_bench_group.py`), started together when the first test of this module runs: one for
the benchmarks of rao2021, which share many of their programs (the same jitted solves at
the same shapes compile once in one process), one for the other robots. Each test waits
for its benchmark's run and checks its JSON; its reported duration is that wait (the
run's own time is printed).

The runs compile with the suite's cheap XLA settings (tests/_xla.py: results that agree
to rounding in a fraction of the compile time).
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from _xla import subprocess_env

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
CALIBRATION_DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "opencr-ftdcr-v4"
# JAXCONTINUUM_TEST_PARALLEL overrides it (1: one group at a time).
PARALLEL = max(1, int(os.environ.get("JAXCONTINUUM_TEST_PARALLEL", "2")))
TIMEOUT_S = 2400
# One process per group, the benchmarks in order; about the same compile time each.
# (bench_integration's hybrid robot shares no program with rao2021's benchmarks.)
GROUPS = [
    ["gradient", "rod", "resolve", "sweep"],  # rao2021
    ["dong2025", "integration", "calibration", "takobot", "snake", "arc", "latency"],
]


def _run(names: list[str], workdir: Path):
    """Runs `_bench_group.py` on `names`; returns (CompletedProcess, seconds)."""
    env = subprocess_env(JAX_PLATFORMS="cpu", MPLBACKEND="Agg")
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).with_name("_bench_group.py")), str(workdir), *names],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        env=env,
        cwd=BENCHMARKS.parent,
    )
    return proc, time.perf_counter() - t0


@pytest.fixture(scope="module")
def bench_runs(request):
    """Futures of the selected tests' benchmark groups (`-k` selects fewer)."""
    selected = {item.originalname for item in request.session.items if item.module is request.module}
    skip = set() if CALIBRATION_DATA.exists() else {"calibration"}
    groups = [[n for n in g if f"test_bench_{n}_quick" in selected and n not in skip] for g in GROUPS]
    with tempfile.TemporaryDirectory() as workdir, ThreadPoolExecutor(PARALLEL) as pool:
        futures = {}
        for names in filter(None, groups):
            future = pool.submit(_run, names, Path(workdir))
            futures.update({n: future for n in names})
        yield _Results(futures, Path(workdir))
        for f in futures.values():  # a failed test must not leave runs queued
            f.cancel()


class _Results:
    def __init__(self, futures, workdir):
        self.futures = futures
        self.workdir = workdir

    def json(self, name):
        """The benchmark's JSON and stdout, after checking that it ran cleanly."""
        proc, seconds = self.futures[name].result()
        status_file = self.workdir / f"bench_{name}.status.json"
        assert status_file.exists(), (
            f"bench_{name} did not run (its group's process exited {proc.returncode} after "
            f"{seconds:.0f} s):\n{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"
        )
        status = json.loads(status_file.read_text())
        stdout = (self.workdir / f"bench_{name}.out").read_text()
        print(f"bench_{name}.py --quick: {status['seconds']:.0f} s in its group's process")
        assert status["returncode"] == 0, (
            f"bench_{name} failed after {status['seconds']:.0f} s:\n{stdout[-3000:]}\n{status['error'][-6000:]}"
        )
        data = json.loads((self.workdir / f"bench_{name}.json").read_text())
        # The record's schema, the same for every benchmark (benchmarks/_common.py).
        assert data["benchmark"] == f"bench_{name}" and data["quick"] is True
        assert {"date", "command", "machine", "versions", "figures"} <= set(data)
        assert {"cpu_model", "cpu_count", "memory_bytes"} <= set(data["machine"])
        assert {"python", "jaxcontinuum", "git_commit"} <= set(data["versions"])
        for figure in data["figures"]:
            assert {"name", "value", "unit", "baseline", "ratio", "slowest"} == set(figure)
        return data, stdout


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


@pytest.mark.slow
def test_bench_rod_quick(bench_runs):
    data, _ = bench_runs.json("rod")

    assert EXPECTED_KEYS <= set(data)
    machine = data["machine"]
    for key in ("platform", "cpu_count", "jax_device", "x64"):
        assert key in machine
    for pkg in ("jax", "jaxlib", "equinox", "diffrax", "optimistix", "numpy", "scipy"):
        assert pkg in data["versions"]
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
    # The ratio split by whether the solve iterated: every differentiated case in one.
    kinds = grad["by_solve_kind"]
    assert set(kinds) <= {"iterated", "exact_guess"} and kinds
    assert sum(row["num_cases"] for row in kinds.values()) == grad["num_cases"]
    for row in kinds.values():
        assert row["ratio"] == pytest.approx(row["median_gradient_ms"] / row["median_solve_ms"])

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


@pytest.mark.slow
def test_bench_dong2025_quick(bench_runs):
    """Single, batched and gradient solves of the robot and the SciPy model."""
    data, _ = bench_runs.json("dong2025")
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


@pytest.mark.slow
@pytest.mark.skipif(not CALIBRATION_DATA.exists(), reason=f"opencr-ftdcr-v4 data not found at {CALIBRATION_DATA}")
def test_bench_calibration_quick(bench_runs):
    """The 3-segment FTDCR v4 solve and its parameter Jacobian; needs ../shared/data."""
    data, _ = bench_runs.json("calibration")
    assert data["config"]["quick"]
    lm, powell = data["lm"], data["powell"]
    # Two LM iterations on 16 samples (39 parameter entries: 16 x 3 = 48 coordinates).
    # LM accepts only decreasing steps, so the fit is at most the prior's error.
    assert 0 < lm["train_rmse_mm"] <= data["prior"]["train_rmse_mm"]
    assert lm["val_rmse_mm"] > 0 and powell["val_rmse_mm"] > 0 and powell["evaluations"] > 1
    # Powell's budget (10 s with --quick) is enforced per evaluation: it may overrun by one
    # evaluation (seconds of solves with continuation on a loaded machine), not by a sweep.
    assert powell["seconds"] <= powell["budget_s"] + 30.0
    assert 1 <= len(powell["starts"]) <= 3


@pytest.mark.slow
def test_bench_takobot_quick(bench_runs):
    """The solve, the vmapped solve, an IK step and a 50-step IK task for n = 7 and 10."""
    data, _ = bench_runs.json("takobot")
    assert data["config"]["quick"] and [r["n"] for r in data["sizes"]] == [7, 10]
    for row in data["sizes"]:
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


@pytest.mark.slow
def test_bench_gradient_quick(bench_runs):
    """One reverse pass against two: the same gradient (the two paths differ only in the
    order of the linear algebra; agreement measured 2e-10 relative on 6 rao2021 cases)."""
    r, stdout = bench_runs.json("gradient")
    assert r["config"]["cases"] == 2
    for name in ("one_pass", "two_pass"):
        assert r[name]["ok"] and r[name]["num_parameters"] == 69 and r[name]["median_ms"] > 0
    assert r["max_relative_difference"] < 1e-7
    assert "speed-up of the median" in stdout
    # The parts of the gradient, split by whether the solve iterated.
    parts = r["parts_ms"]
    assert set(parts) <= {"iterated", "exact_guess"} and sum(p["num_cases"] for p in parts.values()) == 2
    for p in parts.values():
        for key in ("solve", "gradient_one_pass", "joint_evaluation", "forward_mode_J_and_P", "reverse_pass"):
            assert p[key] > 0


@pytest.mark.slow
def test_bench_sweep_quick(bench_runs):
    """512 rao2021 solves streamed to disk, peak memory reported, against the SciPy baseline."""
    r, stdout = bench_runs.json("sweep")
    assert r["n"] == 512 and r["converged_fraction"] > 0.99
    assert r["solves_per_s"] > 0 and r["ratio_vs_baseline"] > 1.0
    assert r["rss_mb"]["after_sweep"] >= r["rss_mb"]["after_compile"] > 0
    assert "solves/s" in stdout
    # The default number of chunks at once, and the one-chunk-at-a-time reference of the
    # same samples: the same tips, bit for bit.
    import jaxcontinuum as jc

    assert r["workers"] == jc.cpu_workers()
    ref = r["one_worker_reference"]
    assert ref["n"] == 512 and ref["workers"] == 1 and ref["same_tips"] is True


@pytest.mark.slow
def test_bench_integration_quick(bench_runs):
    """The implicit interface derivative against the iterated one, every part timed, and
    the tips and gradients against the committed reference of an earlier commit
    (benchmarks/results/reference/bench_integration.json): the same."""
    r, stdout = bench_runs.json("integration")
    assert r["config"]["quick"] is True
    assert r["reference"]["commit"] is not None
    assert r["max_tip_difference_m"] < 1e-12
    assert r["max_relative_difference_gradients"] < 1e-10
    # The two interface derivatives: the same tips, the same gradients to rounding.
    assert r["max_tip_difference_iterations_m"] < 1e-12
    assert r["max_relative_difference_gradients_iterations"] < 1e-8
    for key in ("solve", "gradient", "forward_mode_J_and_P", "reverse_pass"):
        for kind in ("exact_guess", "iterated"):
            entry = r["ms"][f"{key}/{kind}"]
            assert entry["this_median"] > 0 and entry["iterations_median"] > 0
    assert "iterations" in stdout and "largest relative difference" in stdout


@pytest.mark.slow
def test_bench_resolve_quick(bench_runs):
    """solve_batch on 256 mixed rao2021 cases as it is, without the re-solve from the
    tendon-only shape, with its re-solves vmapped 4 at a time instead of one at a time,
    with direct-pass blocks of an eighth of the chunk and with each chunk's re-solves on
    its own thread: all converge every case, to the same tips, which are those of the
    committed reference of an earlier commit (benchmarks/results/reference/bench_resolve.json)."""
    r, stdout = bench_runs.json("resolve")
    assert r["n"] == 256 and r["quick"] is True
    assert set(r["calls"]) == {"default", "without_start", "vmapped_resolves", "eighth_blocks", "unshared_resolves"}
    for calls in r["calls"].values():
        assert calls[0]["fraction_converged"] == 1.0
    # Broyden's and Newton's stopping points differ within the 1e-9 residual tolerance
    # (2.7e-8 m between the two vector-field forms over 1000 cases); a wrong re-solve
    # moves a tip by millimetres.
    assert r["calls"]["without_start"][0]["max_tip_difference_m"] < 1e-7
    # The same re-solves, one at a time in the matrix form or vmapped in the component
    # form: equal to rounding (3e-12 m on 10^4 cases).
    assert r["calls"]["vmapped_resolves"][0]["max_tip_difference_m"] < 1e-9
    # Other blocks: each element's Broyden steps are its own, up to the rounding of the
    # batched linear algebra (1.4e-13 m seen).
    assert r["calls"]["eighth_blocks"][0]["max_tip_difference_m"] < 1e-9
    # Shared or not, each failure's re-solves are the same solves.
    assert r["calls"]["unshared_resolves"][0]["max_tip_difference_m"] == 0.0
    # The default against the earlier commit's tips of the same 256 cases.
    ref = r["reference"]
    assert ref["commit"] is not None and ref["num_cases"] == 256
    assert ref["num_converged_differently"] == 0 and ref["max_tip_difference_m"] < 1e-9
    assert all(x > 0 for x in r["ratio"].values()) and "solves/s" in stdout


@pytest.mark.slow
def test_bench_snake_quick(bench_runs):
    """The snake's trajectory optimiser (compiles the optimiser)."""
    data, _ = bench_runs.json("snake")
    for row in data["trajectory_241"].values():
        assert row["reachable"] == 241
        assert row["max_error_m"] <= 1e-3  # the target: 1 mm at every point
    # The NumPy/fsolve baseline solves the same model.
    assert data["baseline_tip_agreement_m"] < 1e-6
    de = data["differential_evolution"]
    assert de["ours_equal_error_max_m"] <= de["max_error_m"]


@pytest.mark.slow
def test_bench_arc_quick(bench_runs):
    """The CC inverse-kinematics benchmark."""
    data, _ = bench_runs.json("arc")
    assert {
        "machine",
        "target_set",
        "jax",
        "baseline_newton_fd",
        "baseline_scipy_least_squares",
        "ratios",
        "published_reference",
        "targets",
    } <= set(data)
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


@pytest.mark.slow
def test_bench_latency_quick(bench_runs):
    """Fresh processes of minir2: caches off, filling, filled; each first solve, gradient
    and batched solve timed with its compilation apart, and the three processes' tips the
    same to the bit (checked by the benchmark)."""
    data, stdout = bench_runs.json("latency")
    assert [(r["preset"], r["mode"]) for r in data["runs"]] == [("minir2", m) for m in ("off", "fill", "cached")]
    for run in data["runs"]:
        assert run["converged"]
        for kind in ("solve", "grad", "batch"):
            t = run[kind]
            assert t["first_s"] > 0 and t["run_s"] > 0 and t["compile_s"] >= 0
    assert len({tuple(r["tip"]) for r in data["runs"]}) == 1
    assert len(data["figures"]) == 6 and "cached" in stdout
