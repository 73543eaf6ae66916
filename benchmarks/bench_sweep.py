"""Workspace sweeps at scale: N forward solves of rao2021 with `jaxcontinuum.sweep`.

Reports, in one process (float64, every local device):

- compile time (the first chunk, solved and timed on its own before the sweep);
- the sweep: wall time, solves per second, fraction converged, mean Newton iterations,
  with one chunk per CPU core at once (`workers=jc.cpu_workers()`; `--workers` to
  choose), and in the same process the first
  `--reference-n` samples one chunk at a time (`workers=1`), for the ratio;
- peak resident memory of the process (`ru_maxrss`) before and after the sweep: the
  sweep streams chunks to disk and keeps only the tip positions, so the peak must not
  grow with N (compare two values of N);
- the NumPy/SciPy shooting baseline (`benchmarks/scipy_baseline.py`, written the way the
  seeds' MATLAB codes work: one `solve_ivp` shooting + Levenberg-Marquardt per case) on a
  few of the same samples, and the ratio of throughputs.

Samples: `jaxcontinuum.sample_tensions(robot, N, seed)` (each tendon slack with
probability 1/2, else uniform in [0, 5] N), no tip load. Without a tip load the rod's
initial guess (the base wrench balancing the tendon pulls, exact by global equilibrium)
already solves the equations: `solve` checks the guess and returns it without iterating
(0 Newton steps), so the figure measures one residual evaluation and the outputs per
sample.

Usage::

    python benchmarks/bench_sweep.py --n 100000          # the issue's 10^5 figure
    python benchmarks/bench_sweep.py --quick             # smoke run (512 solves)
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

import _common as C
import numpy as np


def _rss_mb() -> float:
    # Linux reports ru_maxrss in kB.
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=100_000, help="number of solves")
    p.add_argument("--chunk-size", type=int, default=None, help="default: jaxcontinuum.auto_chunk_size")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--baseline-cases", type=int, default=5)
    p.add_argument("--workers", type=int, default=None, help="chunks at once (default: jc.cpu_workers())")
    p.add_argument(
        "--reference-n", type=int, default=10_240, help="samples swept again with workers=1, for the ratio (0: skip)"
    )
    p.add_argument("--quick", action="store_true", help="512 solves, 2 baseline cases")
    p.add_argument("--out", default=None, help="JSON output path (default benchmarks/results/; quick: a temp dir)")
    args = p.parse_args(argv)
    if args.quick:
        args.n, args.baseline_cases, args.reference_n = 512, 2, 512

    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxcontinuum as jc

    robot = jc.presets.rao2021()
    n = args.n
    tensions = jc.sample_tensions(robot, n, args.seed)
    zeros = np.zeros((n, 3))
    loads = jc.RodLoads(tensions, zeros, zeros)
    loads = jax.tree_util.tree_map(np.asarray, loads)
    devices = jax.local_devices()
    chunk = args.chunk_size or jc.auto_chunk_size(robot, jax.tree_util.tree_map(lambda x: x[0], loads), len(devices))
    keep = lambda o: o.tip_position  # noqa: E731

    machine = C.machine_info()
    load_start = machine["load_average_at_start"]
    rss_start = _rss_mb()
    first = jax.tree_util.tree_map(lambda x: x[:chunk], loads)
    t0 = time.perf_counter()
    jc.sweep(robot, first, chunk_size=chunk, keep=keep)
    compile_and_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    jc.sweep(robot, first, chunk_size=chunk, keep=keep)
    steady_first = time.perf_counter() - t0
    rss_compiled = _rss_mb()

    workers = jc.cpu_workers(devices) if args.workers is None else args.workers
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = jc.sweep(
            robot, loads, out=Path(tmp) / "sweep", chunk_size=chunk, keep=keep, progress=True, workers=workers
        )
        wall = time.perf_counter() - t0
    rss_end = _rss_mb()
    converged = res["result"] == 0
    reference = None
    m = min(args.reference_n, n)
    if m > 0:
        part = jax.tree_util.tree_map(lambda x: x[:m], loads)
        t0 = time.perf_counter()
        one = jc.sweep(robot, part, chunk_size=chunk, keep=keep, workers=1)
        ref_wall = time.perf_counter() - t0
        reference = {
            "n": m,
            "workers": 1,
            "wall_s": ref_wall,
            "solves_per_s": m / ref_wall,
            "same_tips": bool(np.array_equal(one["outputs"], res["outputs"]["outputs"][:m])),
        }

    # The SciPy baseline on the first few samples.
    sb = C.baseline_module("scipy_baseline")

    spec = sb.rao2021_spec()
    t0 = time.perf_counter()
    for i in range(args.baseline_cases):
        sb.solve(spec, tensions[i])
    baseline_per_solve = (time.perf_counter() - t0) / args.baseline_cases

    report = {
        "machine": machine,
        "devices": [str(d) for d in devices],
        "n": n,
        "chunk_size": chunk,
        "workers": workers,
        "compile_s": compile_and_first - steady_first,
        "sweep_wall_s": wall,
        "solves_per_s": n / wall,
        "converged_fraction": float(converged.mean()),
        "mean_iterations": float(res["num_steps"].mean()),
        "rss_mb": {"start": rss_start, "after_compile": rss_compiled, "after_sweep": rss_end},
        "baseline": {
            "cases": args.baseline_cases,
            "per_solve_s": baseline_per_solve,
            "solves_per_s": 1.0 / baseline_per_solve,
        },
        "ratio_vs_baseline": (n / wall) * baseline_per_solve,
        "one_worker_reference": reference,
    }
    print(
        f"rao2021 sweep: {n} solves in {wall:.1f} s = {n / wall:.0f} solves/s "
        f"(chunk {chunk}, {len(devices)} device(s), {workers} worker(s)), {100 * converged.mean():.2f} % converged, "
        f"{report['mean_iterations']:.2f} iterations/solve; compile {report['compile_s']:.1f} s; "
        f"peak RSS {rss_compiled:.0f} MB after compile, {rss_end:.0f} MB after the sweep; "
        f"SciPy baseline {1.0 / baseline_per_solve:.2f} solves/s -> ratio {report['ratio_vs_baseline']:.0f}x; "
        f"load average {load_start[0]:.1f} at the start, {C.load_average()[0]:.1f} at the end"
    )
    if reference is not None:
        print(
            f"  the first {m} samples with workers=1: {reference['solves_per_s']:.0f} solves/s "
            f"(the sweep's rate is {n / wall / reference['solves_per_s']:.2f}x that); "
            f"same tips: {reference['same_tips']}"
        )
    figures = [
        C.figure(
            f"sweep, {n} solves, {workers} workers",
            n / wall,
            "solves/s",
            baseline="SciPy shooting baseline",
            ratio=report["ratio_vs_baseline"],
        ),
        C.figure("compile (first chunk)", report["compile_s"], "s"),
        C.figure("peak RSS after the sweep", rss_end, "MB"),
        C.figure("converged", report["converged_fraction"], "fraction"),
    ]
    if reference is not None:
        figures.append(C.figure(f"the first {m} samples, one worker", reference["solves_per_s"], "solves/s"))
    C.write_results(
        "bench_sweep",
        report,
        out=args.out,
        quick=args.quick,
        figures=figures,
        argv=argv,
    )
    return report


if __name__ == "__main__":
    main()
