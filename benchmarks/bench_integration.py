"""The rod's integration loop against a previous release's, in one process.

This release writes the Runge-Kutta stages of `TendonRobot._integrate` as a `lax.scan`
with one `jax.checkpoint`-ed field evaluation in its body (before: the stages written
out, no checkpoint), and differentiates the interface balances by the implicit function
theorem (`interface_derivative="implicit"`; before: through their Newton steps). This
script loads `_integrate` from a previous revision of `jaxcontinuum/rod/_robot.py`
(`git show REV:...`, default 571b37b, the last release) into a subclass of
`TendonRobot` with `interface_derivative="iterations"`, which is that release's rod, and
times on rao2021, after a first call of each (reported: trace + compile + run), calls of
the two alternating, case by case, for the cases whose default guess is exact and for
those whose solve iterates (a tip force):

- the single solve (`jc.solve`, Newton);
- the gradient of sum(tip position) w.r.t. every parameter (`eqx.filter_grad`);
- its two parts at the solution: the forward-mode `dw/dv` and `dp/dv` (6 tangents) and
  one reverse pass through residual and outputs;

with the largest relative differences of the gradients and tips. Needs `git` and the
repository's history (a clone).

Usage::

    python benchmarks/bench_integration.py               # 20 cases, 15 rounds
    python benchmarks/bench_integration.py --rev <commit>
    python benchmarks/bench_integration.py --quick       # smoke run: 4 cases, 1 round
"""

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np

import bench_gradient
import bench_rod

HERE = Path(__file__).resolve().parent


def previous_robot_class(rev: str):
    """`TendonRobot` with `_integrate` as revision `rev` wrote it."""
    from jaxcontinuum.rod import _robot

    integrate = bench_rod.function_at(rev, "jaxcontinuum/rod/_robot.py", _robot, "TendonRobot", "_integrate")
    return type("PreviousTendonRobot", (_robot.TendonRobot,), {"_integrate": integrate})


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default="571b37b", help="the revision to compare with (default 571b37b)")
    ap.add_argument("--cases", type=int, default=20, help="typical cases drawn (default 20)")
    ap.add_argument("--per-kind", type=int, default=3, help="cases timed per kind (default 3)")
    ap.add_argument("--rounds", type=int, default=15, help="timed rounds (default 15)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="smoke run: 4 cases, 1 per kind, 1 round")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "bench_integration.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.cases, args.per_kind, args.rounds = 4, 1, 1

    import equinox as eqx
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    import jaxcontinuum as jc

    t_start = time.perf_counter()
    load_start = os.getloadavg()
    robot = jc.presets.rao2021()
    previous = previous_robot_class(args.rev)(
        **{f.name: getattr(robot, f.name) for f in dataclasses.fields(robot) if f.init},
    )
    previous = dataclasses.replace(previous, interface_derivative="iterations")
    models = {"this": robot, "previous": previous}
    cases = bench_rod.make_cases(args.cases, args.seed)
    guesses = bench_rod.default_guesses(robot, cases)
    loads = [bench_rod._loads(c) for c in cases]

    parts = bench_gradient.part_functions()
    fns = {
        "solve": eqx.filter_jit(lambda r, v, ld: jc.solve(r, ld, guess=v)),
        "gradient": eqx.filter_jit(
            eqx.filter_grad(lambda r, v, ld: jnp.sum(jc.solve(r, ld, guess=v).outputs.tip_position))
        ),
        "forward_mode_J_and_P": parts["forward_mode_J_and_P"],
        "reverse_pass": parts["reverse_pass"],
    }
    from_guess = {"solve", "gradient"}  # the others run at the solution
    first_call = {name: {} for name in models}
    v0 = None  # the first case's solution, for the parts (solved once, untimed)
    for name, model in models.items():
        for key, fn in fns.items():
            if key not in from_guess and v0 is None:
                v0 = fns["solve"](robot, guesses[0], loads[0]).value
            t0 = time.perf_counter()
            jax.block_until_ready(fn(model, guesses[0] if key in from_guess else v0, loads[0]))
            first_call[name][key] = time.perf_counter() - t0
            print(f"{name:8s} {key:22s} first call {first_call[name][key]:6.1f} s", flush=True)
    sols = [fns["solve"](robot, g, ld) for g, ld in zip(guesses, loads)]
    steps = [int(s.num_steps) for s in sols]
    kinds = {
        "exact_guess": [i for i, s in enumerate(steps) if s == 0][: args.per_kind],
        "iterated": [i for i, s in enumerate(steps) if s > 0][: args.per_kind],
    }
    times = {(n, k, kind): [] for n in models for k in fns for kind in kinds}
    for _ in range(args.rounds):
        for key, fn in fns.items():
            for kind, idx in kinds.items():
                for name, model in models.items():
                    for i in idx:
                        arg = guesses[i] if key in from_guess else sols[i].value
                        _, dt = bench_rod._timed(fn, model, arg, loads[i])
                        times[(name, key, kind)].append(dt)
    result = {
        "machine": bench_rod.machine_info(),
        "config": vars(args) | {"out": str(args.out)},
        "kinds": {k: {"cases": idx, "steps": [steps[i] for i in idx]} for k, idx in kinds.items()},
        "first_call_s": first_call,
        "ms": {},
    }
    rows = []
    for key in fns:
        for kind, idx in kinds.items():
            if not idx:
                continue
            this = 1e3 * np.asarray(times[("this", key, kind)])
            prev = 1e3 * np.asarray(times[("previous", key, kind)])
            entry = {
                "this_median": float(np.median(this)), "this_min": float(this.min()),
                "previous_median": float(np.median(prev)), "previous_min": float(prev.min()),
            }
            entry["speedup_median"] = entry["previous_median"] / entry["this_median"]
            result["ms"][f"{key}/{kind}"] = entry
            rows.append(
                f"{key:22s} {kind:11s} this {entry['this_median']:7.2f} (min {entry['this_min']:6.2f}) ms | "
                f"previous {entry['previous_median']:7.2f} (min {entry['previous_min']:6.2f}) ms | "
                f"{entry['speedup_median']:.2f} x"
            )
    result["gradient_over_solve"] = {
        kind: result["ms"][f"gradient/{kind}"]["this_median"] / result["ms"][f"solve/{kind}"]["this_median"]
        if f"gradient/{kind}" in result["ms"] else None
        for kind in kinds
    }
    worst_grad = worst_tip = 0.0
    for i in [i for idx in kinds.values() for i in idx]:
        ga, gb = (fns["gradient"](m, guesses[i], loads[i]) for m in models.values())
        worst_grad = max(worst_grad, bench_gradient._relative_difference(ga, gb))
        ta, tb = (fns["solve"](m, guesses[i], loads[i]).outputs.tip_position for m in models.values())
        worst_tip = max(worst_tip, float(jnp.max(jnp.abs(ta - tb))))
    result["max_relative_difference_gradients"] = worst_grad
    result["max_tip_difference_m"] = worst_tip
    result["load_start"], result["load_end"] = load_start, os.getloadavg()
    result["total_s"] = time.perf_counter() - t_start
    print("\n".join(rows))
    print("gradient / solve, this release (medians): " + ", ".join(
        f"{k} {v:.1f} x" for k, v in result["gradient_over_solve"].items() if v is not None))
    print(f"largest relative difference of the gradients {worst_grad:.1e}; of the tips {worst_tip:.1e} m")
    print(f"load average start / end {load_start[0]:.2f} / {result['load_end'][0]:.2f}; {result['total_s']:.0f} s")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(bench_rod._jsonable(result), indent=1))
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
