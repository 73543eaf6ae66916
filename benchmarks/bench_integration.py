"""The rod's interface derivative, and its tips and gradients against a committed reference.

On rao2021, in one process, after a first call of each (reported: trace + compile + run),
calls alternating case by case between the default rod (`interface_derivative="implicit"`:
the disk and segment interface balances differentiated by the implicit function theorem)
and the same rod with `interface_derivative="iterations"` (through their Newton steps), for
the cases whose default guess is exact and for those whose solve iterates (a tip force):

- the single solve (`jc.solve`, Newton);
- the gradient of sum(tip position) w.r.t. every parameter (`eqx.filter_grad`);
- its two parts at the solution: the forward-mode `dw/dv` and `dp/dv` (6 tangents) and
  one reverse pass through residual and outputs;

with the largest relative difference of the two options' gradients, and the largest
differences of the tips and gradients from `results/reference/bench_integration.json`
(the values of a named earlier commit; `--write-reference` writes it from this code,
untimed).

Usage::

    python benchmarks/bench_integration.py               # 20 cases, 3 per kind, 15 rounds
    python benchmarks/bench_integration.py --quick       # smoke run: 1 per kind, 1 round
    python benchmarks/bench_integration.py --write-reference
"""

import argparse
import dataclasses
import json
import time

import _common as C
import numpy as np

REFERENCE = "bench_integration"


def write_reference(cases, seed, robot, fns, guesses, loads):
    """Tips and gradients of every case by this code (no timings), as the reference."""
    v = C.versions()
    ref = {
        "benchmark": "bench_integration",
        "what": "tips and gradients of sum(tip) of make_cases(num_cases, seed) by the default rod; no timings",
        "commit": v["git_commit"],
        "git_dirty": v["git_dirty"],
        "date": C.utc_now().isoformat(),
        "seed": seed,
        "num_cases": len(cases),
        "tips": [np.asarray(fns["solve"](robot, g, ld).outputs.tip_position).tolist() for g, ld in zip(guesses, loads)],
        "gradients": [C.gradient_leaves(fns["gradient"](robot, g, ld)) for g, ld in zip(guesses, loads)],
    }
    path = C.REFERENCE_DIR / f"{REFERENCE}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(C.jsonable(ref), indent=1) + "\n")
    print(f"wrote {path}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=20, help="typical cases drawn (default 20)")
    ap.add_argument("--per-kind", type=int, default=3, help="cases timed per kind (default 3)")
    ap.add_argument("--rounds", type=int, default=15, help="timed rounds (default 15)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="smoke run: 1 case per kind, 1 round")
    ap.add_argument("--out", default=None, help="JSON output path (default benchmarks/results/; quick: a temp dir)")
    ap.add_argument(
        "--write-reference",
        action="store_true",
        help=f"write results/reference/{REFERENCE}.json (tips and gradients, untimed) and stop",
    )
    args = ap.parse_args(argv)
    if args.quick:
        args.per_kind, args.rounds = 1, 1

    import equinox as eqx
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    import jaxcontinuum as jc

    t_start = time.perf_counter()
    machine = C.machine_info()
    load_start = machine["load_average_at_start"]
    robot = jc.presets.rao2021()
    models = {"this": robot, "iterations": dataclasses.replace(robot, interface_derivative="iterations")}
    cases = C.make_cases(args.cases, args.seed)
    guesses = C.default_guesses(robot, cases)
    loads = [C.rod_loads(c) for c in cases]

    parts = C.part_functions()
    fns = {
        "solve": eqx.filter_jit(lambda r, v, ld: jc.solve(r, ld, guess=v)),
        "gradient": eqx.filter_jit(
            eqx.filter_grad(lambda r, v, ld: jnp.sum(jc.solve(r, ld, guess=v).outputs.tip_position))
        ),
        "forward_mode_J_and_P": parts["forward_mode_J_and_P"],
        "reverse_pass": parts["reverse_pass"],
    }
    if args.write_reference:
        write_reference(cases, args.seed, robot, fns, guesses, loads)
        return None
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
                        _, dt = C.timed(fn, model, arg, loads[i])
                        times[(name, key, kind)].append(dt)
    result = {
        "machine": machine,
        "config": vars(args) | {"out": None if args.out is None else str(args.out)},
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
            other = 1e3 * np.asarray(times[("iterations", key, kind)])
            entry = {
                "this_median": float(np.median(this)),
                "this_min": float(this.min()),
                "iterations_median": float(np.median(other)),
                "iterations_min": float(other.min()),
            }
            entry["speedup_median"] = entry["iterations_median"] / entry["this_median"]
            result["ms"][f"{key}/{kind}"] = entry
            rows.append(
                f"{key:22s} {kind:11s} this {entry['this_median']:7.2f} (min {entry['this_min']:6.2f}) ms | "
                f"iterations {entry['iterations_median']:7.2f} (min {entry['iterations_min']:6.2f}) ms | "
                f"{entry['speedup_median']:.2f} x"
            )
    result["gradient_over_solve"] = {
        kind: result["ms"][f"gradient/{kind}"]["this_median"] / result["ms"][f"solve/{kind}"]["this_median"]
        if f"gradient/{kind}" in result["ms"]
        else None
        for kind in kinds
    }
    timed_cases = [i for idx in kinds.values() for i in idx]
    worst_grad = worst_tip = 0.0
    grads = {}
    for i in timed_cases:
        ga, gb = (fns["gradient"](m, guesses[i], loads[i]) for m in models.values())
        grads[i] = ga
        worst_grad = max(worst_grad, C.relative_difference(ga, gb))
        ta, tb = (fns["solve"](m, guesses[i], loads[i]).outputs.tip_position for m in models.values())
        worst_tip = max(worst_tip, float(jnp.max(jnp.abs(ta - tb))))
    result["max_relative_difference_gradients_iterations"] = worst_grad
    result["max_tip_difference_iterations_m"] = worst_tip
    result["reference"] = compare_reference(args, robot, fns, guesses, loads, timed_cases, grads)
    result["max_tip_difference_m"] = result["reference"]["max_tip_difference_m"]
    result["max_relative_difference_gradients"] = result["reference"]["max_relative_difference_gradients"]
    result["load_start"], result["load_end"] = load_start, C.load_average()
    result["total_s"] = time.perf_counter() - t_start
    print("\n".join(rows))
    print(
        "gradient / solve, default rod (medians): "
        + ", ".join(f"{k} {v:.1f} x" for k, v in result["gradient_over_solve"].items() if v is not None)
    )
    ref = result["reference"]
    print(
        f"the two interface derivatives: largest relative difference of the gradients {worst_grad:.1e}; "
        f"of the tips {worst_tip:.1e} m"
    )
    if ref["commit"] is None:
        print("no reference for these cases (results/reference/bench_integration.json): not compared")
    else:
        print(
            f"against the reference of {ref['commit'][:12]}: largest relative difference of the gradients "
            f"{ref['max_relative_difference_gradients']:.1e}; of the tips {ref['max_tip_difference_m']:.1e} m"
        )
    print(f"load average start / end {load_start[0]:.2f} / {result['load_end'][0]:.2f}; {result['total_s']:.0f} s")
    figures = []
    for key in ("solve", "gradient"):
        for kind in kinds:
            entry = result["ms"].get(f"{key}/{kind}")
            if entry:
                figures.append(
                    C.figure(
                        f"{key}, {kind.replace('_', ' ')}, median",
                        entry["this_median"],
                        "ms",
                        baseline='interface_derivative="iterations"',
                        ratio=entry["speedup_median"],
                    )
                )
    figures.append(C.figure("tips against the reference, max", ref["max_tip_difference_m"], "m"))
    figures.append(
        C.figure("gradients against the reference, max relative", ref["max_relative_difference_gradients"], "")
    )
    C.write_results(
        "bench_integration",
        result,
        out=args.out,
        quick=args.quick,
        figures=figures,
        argv=argv,
    )
    return result


def compare_reference(args, robot, fns, guesses, loads, timed_cases, grads) -> dict:
    """The largest differences of the timed cases' tips and gradients from the committed
    reference's; None where the reference is missing or drew other cases."""
    ref = C.load_reference(REFERENCE)
    if ref is None or ref["seed"] != args.seed or ref["num_cases"] != args.cases:
        return {"commit": None, "max_tip_difference_m": None, "max_relative_difference_gradients": None}
    tips = [np.asarray(fns["solve"](robot, guesses[i], loads[i]).outputs.tip_position) for i in timed_cases]
    return {
        "commit": ref["commit"],
        "date": ref["date"],
        "cases": timed_cases,
        "max_tip_difference_m": max(
            float(np.max(np.abs(t - np.asarray(ref["tips"][i])))) for t, i in zip(tips, timed_cases)
        ),
        "max_relative_difference_gradients": max(
            C.leaves_relative_difference(C.gradient_leaves(grads[i]), ref["gradients"][i]) for i in timed_cases
        ),
    }


if __name__ == "__main__":
    main()
