"""`jc.solve_batch` with and without its re-solves' choices (from the model's start
actuation; one at a time on a CPU for a batch's tail, shared between its threads) and
its direct pass's wide blocks; its tips against a committed reference.

The direct pass of `solve_batch` leaves a few per cent of rao2021's mixed cases (the
strongly bent ones with a tip force) unsolved. They are re-solved first from the rod's
`continuation_start` (the same tensions without the tip load, whose equilibrium the
default guess gives exactly), then by load continuation from the unloaded robot; on a
CPU, where the batch is at most one chunk per worker (its re-solves are then the call's
tail), one at a time, unbatched and in the model's own form (the rod's matrix form),
else vmapped 4 at a time. This script times `solve_batch` on the batch pool of
`_common.batch_pool` (seed 1: the cases of bench_rod's `solve_batch` rows) as it is
(`default`) and without each choice, alternating calls in one process after a first call
of each that compiles its programs:

- `without_start` (`--without start`): the hook hidden from `solve_batch`;
- `vmapped_resolves` (`one`): the re-solves vmapped 4 at a time in the batch form, as on
  accelerators (the same as the default for batches of more than a chunk per worker);
- `one_everywhere` (`tail`): the re-solves of every batch one at a time;
- `eighth_blocks` (`wide`): direct-pass blocks of an eighth of the chunk instead of three
  eighths;
- `unshared_resolves` (`share`): each chunk's one-at-a-time re-solves on its own thread
  instead of a free thread taking another chunk's.

The default's tips of the first 256 cases are compared with
`results/reference/bench_resolve.json` (the tips of a named earlier commit;
`--write-reference` writes it from this code, untimed).

`--weighted` gives the robot weight (NiTi backbone, 6450 kg/m^3, and 1 g disks, under
gravity along -y; rao2021 itself is weightless), so that the guess at the start actuation
is no longer exact: the re-solve then starts from an approximate equilibrium.

Usage::

    python benchmarks/bench_resolve.py                 # 10^4 cases, 2 workers, 3 calls each
    python benchmarks/bench_resolve.py --n 256 --calls 9 --without one
    python benchmarks/bench_resolve.py --n 10000 --calls 5 --without one,tail
    python benchmarks/bench_resolve.py --n 256 --calls 7 --without wide
    python benchmarks/bench_resolve.py --n 256 --calls 9 --without share
    python benchmarks/bench_resolve.py --n 2560 --workers 1 --without start
    python benchmarks/bench_resolve.py --n 512 --weighted --calls 1
    python benchmarks/bench_resolve.py --quick         # smoke run: 256 cases, one call each,
                                                       # also --without wide,share
    python benchmarks/bench_resolve.py --write-reference
"""

import argparse
import functools
import json
import time

import _common as C
import numpy as np

REFERENCE = "bench_resolve"
REFERENCE_CASES = 256


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10000, help="cases (default 10^4)")
    ap.add_argument("--workers", type=int, default=2, help="chunks at once (default 2)")
    ap.add_argument("--calls", type=int, default=3, help="timed calls of each (default 3)")
    ap.add_argument("--weighted", action="store_true", help="backbone and disk weight under gravity")
    ap.add_argument("--quick", action="store_true", help="smoke run: 256 cases, one timed call each")
    ap.add_argument("--seed", type=int, default=1, help="seed of the batch pool (default 1, bench_rod's)")
    ap.add_argument(
        "--without",
        default="start,one",
        help="the choices to time without, comma-separated: start (the re-solve from "
        "the model's start actuation), one (re-solves one at a time on a CPU), "
        "tail (one at a time only for a batch's tail), wide (direct-pass blocks of "
        "three eighths of the chunk, not an eighth), share (a free thread takes "
        "another chunk's one-at-a-time re-solves); default start,one",
    )
    ap.add_argument("--out", default=None, help="JSON output path (default benchmarks/results/; quick: a temp dir)")
    ap.add_argument(
        "--write-reference",
        action="store_true",
        help=f"write results/reference/{REFERENCE}.json (the default's tips of the first "
        f"{REFERENCE_CASES} cases, untimed) and stop",
    )
    args = ap.parse_args(argv)
    args.without = {w.strip() for w in args.without.split(",") if w.strip()}
    if not args.without <= {"start", "one", "tail", "wide", "share"}:
        ap.error(f"--without takes start, one, tail, wide and/or share, got {sorted(args.without)}")
    if args.quick:
        args.n, args.calls = 256, 1
        args.without |= {"wide", "share"}

    import equinox as eqx
    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxcontinuum as jc
    from jaxcontinuum import _batch, _scheduling

    robot = jc.presets.rao2021()
    if args.weighted:
        segments = tuple(
            eqx.tree_at(lambda q: (q.density, q.disk_mass), seg, (np.asarray(6450.0), np.asarray(1e-3)))
            for seg in robot.segments
        )
        robot = eqx.tree_at(lambda r: (r.segments, r.gravity), robot, (segments, np.array([0.0, -9.81, 0.0])))
    if args.write_reference:
        write_reference(robot, args)
        return None
    # bench_rod.py's pool for its solve_batch rows (seed 0 + 1) by default.
    loads = C.stack_loads(C.batch_pool(args.n, args.seed))
    # What each variant swaps into `_batch` (and `_scheduling`). A variant with other direct-pass blocks has a
    # `filter_jit` of its own function, so that its chunks are traced with its block
    # width (`filter_jit` shares its cache between wrappers of one function object).
    names = ("supplies", "_cpu_only", "iter_solve", "_direct_block_size", "_solve_chunk_jit", "_TailShare")
    home = {k: _scheduling if k == "_TailShare" else _batch for k in names}
    saved = {k: getattr(home[k], k) for k in names}
    variants = {"default": {}}
    if "start" in args.without:
        variants["without_start"] = {
            "supplies": lambda model, hook: hook != "continuation_start" and saved["supplies"](model, hook)
        }
    if "one" in args.without:
        variants["vmapped_resolves"] = {"_cpu_only": lambda place: False}
    if "tail" in args.without:
        variants["one_everywhere"] = {"iter_solve": functools.partial(saved["iter_solve"], tail=True)}
    if "wide" in args.without:
        variants["eighth_blocks"] = {
            "_direct_block_size": lambda size: max(8, min(size, size // 8)),
            "_solve_chunk_jit": eqx.filter_jit(lambda *a: _batch._solve_chunk_impl(*a)),
        }
    if "share" in args.without:
        variants["unshared_resolves"] = {"_TailShare": lambda num_chunks: None}
    result = {
        "machine": C.machine_info(),
        "n": args.n,
        "workers": args.workers,
        "weighted": args.weighted,
        "quick": args.quick,
        "seed": args.seed,
        "calls": {},
    }

    def use(name):
        for k in names:
            setattr(home[k], k, variants[name].get(k, saved[k]))

    try:
        for name in variants:
            use(name)
            # Its first call compiles its own programs (not waiting on another's).
            _scheduling._COMPILED.clear()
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
                print(
                    f"{name:>16}: {row['solves_per_s']:7.0f} solves/s "
                    f"({dt:.2f} s), converged {row['fraction_converged']:.4f}, "
                    f"{row['cases_with_continuation']} with continuation"
                    + (
                        f", tips within {row['max_tip_difference_m']:.1e} m of the default's"
                        if "max_tip_difference_m" in row
                        else ""
                    ),
                    flush=True,
                )
    finally:
        for k in names:
            setattr(home[k], k, saved[k])
    med = {k: float(np.median([r["solves_per_s"] for r in v])) for k, v in result["calls"].items()}
    result["median_solves_per_s"] = med
    # How much faster the default is than each variant without one of its choices.
    result["ratio"] = {k: med["default"] / v for k, v in med.items() if k != "default"}
    result["reference"] = compare_reference(args, tips, converged)
    for k, r in result["ratio"].items():
        print(f"median {med['default']:.0f} (default) against {med[k]:.0f} solves/s ({k}): {r:.2f}x")
    ref = result["reference"]
    if ref["commit"] is None:
        print(f"no reference for these cases (results/reference/{REFERENCE}.json): not compared")
    else:
        print(
            f"the default's tips of {ref['num_cases']} cases within {ref['max_tip_difference_m']:.1e} m of "
            f"the reference of {ref['commit'][:12]} ({ref['num_converged_differently']} converged differently)"
        )
    fastest = max(result["calls"]["default"], key=lambda row: row["solves_per_s"])
    slowest = min(result["calls"]["default"], key=lambda row: row["solves_per_s"])
    figures = [
        C.figure(
            f"solve_batch, {args.n} cases, {args.workers} workers, median",
            med["default"],
            "solves/s",
            slowest=f"{slowest['solves_per_s']:.0f} solves/s (fastest {fastest['solves_per_s']:.0f})",
        )
    ]
    figures += [C.figure(f"default against {k}", r, "x", baseline=k, ratio=r) for k, r in result["ratio"].items()]
    figures.append(C.figure("tips against the reference, max", ref["max_tip_difference_m"], "m"))
    C.write_results(
        "bench_resolve",
        result,
        out=args.out,
        quick=args.quick,
        figures=figures,
        argv=argv,
    )
    return result


def write_reference(robot, args):
    """The default's tips of the first `REFERENCE_CASES` cases by this code (no timings)."""
    import jaxcontinuum as jc

    if args.weighted:
        raise SystemExit("--write-reference writes the unweighted robot's reference; drop --weighted")
    sol = jc.solve_batch(robot, C.stack_loads(C.batch_pool(REFERENCE_CASES, args.seed)), workers=args.workers)
    v = C.versions()
    ref = {
        "benchmark": "bench_resolve",
        "what": f"tips of jc.solve_batch's default on batch_pool({REFERENCE_CASES}, seed); no timings",
        "commit": v["git_commit"],
        "git_dirty": v["git_dirty"],
        "date": C.utc_now().isoformat(),
        "seed": args.seed,
        "weighted": False,
        "num_cases": REFERENCE_CASES,
        "converged": np.asarray(sol.converged).tolist(),
        "tips": np.asarray(sol.outputs.tip_position).tolist(),
    }
    path = C.REFERENCE_DIR / f"{REFERENCE}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(C.jsonable(ref), indent=1) + "\n")
    print(f"wrote {path}")


def compare_reference(args, tips, converged) -> dict:
    """The largest tip difference of the first cases (converged in both) from the
    committed reference's; None where it is missing or drew other cases."""
    ref = C.load_reference(REFERENCE)
    if ref is None or ref["seed"] != args.seed or args.weighted:
        return {"commit": None, "num_cases": 0, "max_tip_difference_m": None, "num_converged_differently": None}
    n = min(args.n, ref["num_cases"])
    ref_conv = np.asarray(ref["converged"][:n], bool)
    both = ref_conv & np.asarray(converged[:n], bool)
    diff = np.abs(np.asarray(tips[:n])[both] - np.asarray(ref["tips"][:n])[both])
    return {
        "commit": ref["commit"],
        "date": ref["date"],
        "num_cases": n,
        "num_converged_differently": int(np.sum(ref_conv != np.asarray(converged[:n], bool))),
        "max_tip_difference_m": float(diff.max()) if diff.size else None,
    }


if __name__ == "__main__":
    main()
