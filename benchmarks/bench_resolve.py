"""`jc.solve_batch` with and without its re-solves' choices (from the model's start
actuation; one at a time on a CPU for a batch's tail, shared between its threads) and
its direct pass's wide blocks.

The direct pass of `solve_batch` leaves a few per cent of rao2021's mixed cases (the
strongly bent ones with a tip force) unsolved. They are re-solved first from the rod's
`continuation_start` (the same tensions without the tip load, whose equilibrium the
default guess gives exactly), then by load continuation from the unloaded robot; on a
CPU, where the batch is at most one chunk per worker (its re-solves are then the call's
tail), one at a time, unbatched and in the model's own form (the rod's matrix form),
else vmapped 4 at a time. This script times `solve_batch` on `bench_rod.py`'s batch pool
(the same cases as its `solve_batch` rows) as it is (`default`) and without each choice:
`without_start` (`--without start`: the hook hidden from `solve_batch`, the path before
it existed), `vmapped_resolves` (`one`: the re-solves vmapped 4 at a time in the batch
form, as on accelerators; the same as the default for batches of more than a chunk per
worker), `one_everywhere` (`tail`: the re-solves of every batch one at a time, as
before that rule), `eighth_blocks` (`wide`: the direct pass iterating on blocks of
an eighth of the chunk, as before release 15, instead of three eighths) and
`unshared_resolves` (`share`: each chunk's one-at-a-time re-solves on its own thread,
as before release 15, instead of a free thread taking another chunk's) and
`previous_direct_pass` (`first`: the direct pass of revision `--rev`, default 7e15e31,
release 15, loaded with `git show`: each block solved by `jc.solve`, which evaluates
its residuals at the guesses again, and every element's outputs evaluated at the end,
instead of the outputs of the elements solved at their guesses from the first
evaluation; needs `git` and the repository's history), alternating calls in one
process after a first call of each that compiles its programs, and writes JSON.

`--weighted` gives the robot weight (NiTi backbone, 6450 kg/m^3, and 1 g disks, under
gravity along -y; rao2021 itself is weightless), so that the guess at the start actuation
is no longer exact: the re-solve then starts from an approximate equilibrium.

Usage::

    python benchmarks/bench_resolve.py                 # 10^4 cases, 2 workers, 3 calls each
    python benchmarks/bench_resolve.py --n 256 --calls 9 --without one
    python benchmarks/bench_resolve.py --n 10000 --calls 5 --without one,tail
    python benchmarks/bench_resolve.py --n 256 --calls 7 --without wide
    python benchmarks/bench_resolve.py --n 256 --calls 9 --without share
    python benchmarks/bench_resolve.py --n 256 --calls 9 --without first
    python benchmarks/bench_resolve.py --n 2560 --workers 1 --without start
    python benchmarks/bench_resolve.py --n 512 --weighted --calls 1
    python benchmarks/bench_resolve.py --quick         # smoke run: 256 cases, one call each,
                                                       # also --without wide,share,first
"""

import argparse
import functools
import json
import os
import time
from pathlib import Path

import numpy as np

import bench_rod

def previous_direct_pass(rev: str):
    """`_sweep._direct_pass` as revision `rev` wrote it."""
    from jaxcontinuum import _sweep

    return bench_rod.function_at(rev, "jaxcontinuum/_sweep.py", _sweep, "_direct_pass")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10000, help="cases (default 10^4)")
    ap.add_argument("--workers", type=int, default=2, help="chunks at once (default 2)")
    ap.add_argument("--calls", type=int, default=3, help="timed calls of each (default 3)")
    ap.add_argument("--weighted", action="store_true", help="backbone and disk weight under gravity")
    ap.add_argument("--quick", action="store_true", help="smoke run: 256 cases, one timed call each")
    ap.add_argument("--seed", type=int, default=1, help="seed of bench_rod's batch pool (default 1, its own)")
    ap.add_argument("--without", default="start,one",
                    help="the choices to time without, comma-separated: start (the re-solve from "
                         "the model's start actuation), one (re-solves one at a time on a CPU), "
                         "tail (one at a time only for a batch's tail), wide (direct-pass blocks of "
                         "three eighths of the chunk, not an eighth), share (a free thread takes "
                         "another chunk's one-at-a-time re-solves), first (the direct pass's outputs "
                         "from its first evaluation, its blocks from the residuals known there; "
                         "against --rev's); default start,one")
    ap.add_argument("--rev", default="7e15e31",
                    help="the revision whose direct pass --without first times (default 7e15e31)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_resolve.json"))
    args = ap.parse_args(argv)
    args.without = {w.strip() for w in args.without.split(",") if w.strip()}
    if not args.without <= {"start", "one", "tail", "wide", "share", "first"}:
        ap.error(f"--without takes start, one, tail, wide, share and/or first, got {sorted(args.without)}")
    if args.quick:
        args.n, args.calls = 256, 1
        args.without |= {"wide", "share", "first"}

    import equinox as eqx
    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxcontinuum as jc
    from jaxcontinuum import _sweep

    robot = jc.presets.rao2021()
    if args.weighted:
        segments = tuple(
            eqx.tree_at(lambda q: (q.density, q.disk_mass), seg, (np.asarray(6450.0), np.asarray(1e-3)))
            for seg in robot.segments
        )
        robot = eqx.tree_at(lambda r: (r.segments, r.gravity), robot,
                            (segments, np.array([0.0, -9.81, 0.0])))
    # bench_rod.py's pool for its solve_batch rows (seed 0 + 1) by default.
    loads = bench_rod._stack_loads(bench_rod.batch_pool(args.n, args.seed))
    # What each variant swaps into `_sweep`. A variant with other direct-pass blocks has a
    # `filter_jit` of its own function, so that its chunks are traced with its block
    # width (`filter_jit` shares its cache between wrappers of one function object).
    names = ("has_continuation_start", "_cpu_only", "iter_solve", "_direct_block_size", "_solve_chunk_jit",
             "_TailShare", "_direct_pass")
    saved = {k: getattr(_sweep, k) for k in names}
    variants = {"default": {}}
    if "start" in args.without:
        variants["without_start"] = {"has_continuation_start": lambda model: False}
    if "one" in args.without:
        variants["vmapped_resolves"] = {"_cpu_only": lambda place: False}
    if "tail" in args.without:
        variants["one_everywhere"] = {"iter_solve": functools.partial(saved["iter_solve"], _tail=True)}
    if "wide" in args.without:
        variants["eighth_blocks"] = {
            "_direct_block_size": lambda size: max(8, min(size, size // 8)),
            "_solve_chunk_jit": eqx.filter_jit(lambda *a: _sweep._solve_chunk_impl(*a)),
        }
    if "share" in args.without:
        variants["unshared_resolves"] = {"_TailShare": lambda num_chunks: None}
    if "first" in args.without:
        variants["previous_direct_pass"] = {
            "_direct_pass": previous_direct_pass(args.rev),
            "_solve_chunk_jit": eqx.filter_jit(lambda *a: _sweep._solve_chunk_impl(*a)),
        }
    result = {"machine": bench_rod.machine_info(), "n": args.n, "workers": args.workers,
              "weighted": args.weighted, "quick": args.quick, "seed": args.seed,
              "rev": args.rev if "first" in args.without else None, "calls": {}}

    def use(name):
        for k in names:
            setattr(_sweep, k, variants[name].get(k, saved[k]))

    try:
        for name in variants:
            use(name)
            # Its first call compiles its own programs (not waiting on another's).
            _sweep._COMPILED.clear()
            t0 = time.perf_counter()
            jc.solve_batch(robot, loads, workers=args.workers)
            result[f"first_call_s_{name}"] = time.perf_counter() - t0
            result["calls"][name] = []
        for _ in range(args.calls):
            for name in variants:
                use(name)
                t0 = time.perf_counter()
                sol = jc.solve_batch(robot, loads, workers=args.workers)
                dt = time.perf_counter() - t0
                row = {
                    "time_s": dt,
                    "solves_per_s": args.n / dt,
                    "fraction_converged": float(np.mean(sol.converged)),
                    "cases_with_continuation": int(np.sum(np.asarray(sol.num_continuation_steps) > 0)),
                    "mean_iterations": float(np.mean(sol.num_steps)),
                }
                if name == "default":
                    tips, converged = sol.outputs.tip_position, np.asarray(sol.converged)
                else:
                    both = converged & np.asarray(sol.converged)
                    row["max_tip_difference_m"] = float(np.max(np.abs(tips[both] - sol.outputs.tip_position[both])))
                result["calls"][name].append(row)
                print(f"{name:>16}: {row['solves_per_s']:7.0f} solves/s "
                      f"({dt:.2f} s), converged {row['fraction_converged']:.4f}, "
                      f"{row['cases_with_continuation']} with continuation"
                      + (f", tips within {row['max_tip_difference_m']:.1e} m of the default's"
                         if "max_tip_difference_m" in row else ""), flush=True)
    finally:
        for k in names:
            setattr(_sweep, k, saved[k])
    med = {k: float(np.median([r["solves_per_s"] for r in v])) for k, v in result["calls"].items()}
    result["median_solves_per_s"] = med
    # How much faster the default is than each variant without one of its choices.
    result["ratio"] = {k: med["default"] / v for k, v in med.items() if k != "default"}
    result["machine"]["load_average_at_end"] = list(os.getloadavg())
    for k, r in result["ratio"].items():
        print(f"median {med['default']:.0f} (default) against {med[k]:.0f} solves/s ({k}): {r:.2f}x")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
