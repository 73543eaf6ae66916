"""Gradient benchmark of `jaxcontinuum` on the rao2021 tendon robot: one reverse pass
against two.

In one process (float64, default JAX device), on the typical rao2021 cases of `_common`:

1. single solves (`jc.solve`, Newton, from the default guess): the median they are
   compared with;
2. the gradient of sum(tip position) with respect to every parameter of the robot
   (`eqx.filter_grad`, implicit function theorem through the solve) on the rod itself,
   whose `residual_and_outputs` hook lets `solve` differentiate the solve and its
   outputs under one tangent rule (one reverse pass through one integration);
3. the same gradient on `jc.ForwardModeJacobian(robot)`, which hides the hook: the
   two-pass path (the implicit rule with forward-mode `dw/dv` for the solve, a second reverse pass for the
   outputs), as the baseline; and the largest relative difference between the two
   gradients, case by case (the same derivative, in another order of operations);
4. the one-pass gradient with `interface_derivative="iterations"` (every disk and
   segment interface differentiated through its Newton steps) against the default
   `"implicit"` (the implicit function theorem at each interface), and the largest
   relative difference of those gradients;
5. the parts of the one-pass gradient, each compiled and timed on its own at the
   solutions (`gradient_parts`), for the cases whose solve iterated and for those whose
   guess was already exact, for both kinds of interface derivative.

Usage::

    python benchmarks/bench_gradient.py            # 40 cases, 3 repeats
    python benchmarks/bench_gradient.py --quick    # smoke run (2 cases, 1 repeat)

Writes JSON to benchmarks/results/bench_gradient-<UTC>.json (or --out; quick: a temp dir).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import _common as C
import numpy as np


def gradient_parts(robot, cases, solutions, reps) -> dict:
    """What one gradient is made of, each part compiled and timed on its own at every
    case's solution `v` (medians over the cases whose solve iterated, and over those
    whose guess was exact): one joint evaluation of residual and outputs (one
    integration); the forward-mode `dw/dv` and `dp/dv` (6 tangents), which the implicit
    function theorem needs at the solution; one reverse pass through the joint
    evaluation w.r.t. every parameter (the adjoint's cotangent `lambda` set to ones)."""
    parts = C.part_functions()
    times = {name: [] for name in parts}
    for name, fn in parts.items():
        C.timed(fn, robot, solutions[0], C.rod_loads(cases[0]))  # compile
        for case, v in zip(cases, solutions):
            loads = C.rod_loads(case)
            times[name].append(float(np.median([C.timed(fn, robot, v, loads)[1] for _ in range(max(reps, 3))])))
    return times


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="smoke run: 2 cases, 1 repeat")
    p.add_argument("--cases", type=int, default=None, help="typical cases (40; quick 2)")
    p.add_argument("--reps", type=int, default=None, help="timed repeats per case (3; quick 1)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="JSON output path (default benchmarks/results/; quick: a temp dir)")
    args = p.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxcontinuum as jc

    n = args.cases or (2 if args.quick else 40)
    reps = args.reps or (1 if args.quick else 3)
    log = lambda m: print(m, flush=True)  # noqa: E731
    t_start = time.perf_counter()
    load_start = C.load_average()
    robot = jc.presets.rao2021()
    cases = C.make_cases(n, args.seed)
    guesses = C.default_guesses(robot, cases)
    log(f"rao2021, {n} typical cases, {reps} repeats; load {load_start[0]:.2f}")
    single = C.measure_single(robot, cases, guesses, reps, log, "single solve (Newton)")
    solve_ms = float(np.median([c["time_ms"] for c in single["per_case"]]))
    result = {
        "machine": C.machine_info(),
        "config": {"cases": n, "reps": reps, "seed": args.seed, "quick": args.quick},
        "solve_median_ms": solve_ms,
        "solve_compile_s": single["compile_s"],
    }
    grads = {}
    iterated = dataclasses.replace(robot, interface_derivative="iterations")
    models = (("one_pass", robot), ("two_pass", jc.ForwardModeJacobian(robot)), ("iterated_interfaces", iterated))
    for name, model in models:
        log(f"gradient, {name.replace('_', ' ')}...")
        info, g = C.measure_gradient(model, cases, reps, log)
        if not info.get("ok"):
            raise SystemExit(f"gradient ({name}) failed: {info.get('error', 'non-finite')}")
        info["ratio_to_single_solve"] = info["median_ms"] / solve_ms
        result[name] = info
        grads[name] = g
    log("the parts of a gradient, each on its own...")
    solutions = [jc.solve(robot, C.rod_loads(c), guess=g).value for c, g in zip(cases, guesses)]
    for key, model, grad_name in (
        ("parts_ms", robot, "one_pass"),
        ("parts_iterated_interfaces_ms", iterated, "iterated_interfaces"),
    ):
        part_s = gradient_parts(model, cases, solutions, reps)
        result[key] = {}
        for kind, idx in C.solve_kinds(single["per_case"]).items():
            med = lambda xs: float(np.median([xs[i] for i in idx]))  # noqa: E731
            result[key][kind] = {
                "num_cases": len(idx),
                "solve": med([c["time_ms"] for c in single["per_case"]]),
                "gradient_one_pass": med(result[grad_name]["per_case_ms"]),
                **{name: 1e3 * med(xs) for name, xs in part_s.items()},
            }
    diffs = [C.relative_difference(a, b) for a, b in zip(grads["one_pass"], grads["two_pass"])]
    result["max_relative_difference"] = float(max(diffs))
    diffs = [C.relative_difference(a, b) for a, b in zip(grads["one_pass"], grads["iterated_interfaces"])]
    result["max_relative_difference_iterated_interfaces"] = float(max(diffs))
    result["speedup_median"] = result["two_pass"]["median_ms"] / result["one_pass"]["median_ms"]
    result["speedup_median_iterated_interfaces"] = (
        result["iterated_interfaces"]["median_ms"] / result["one_pass"]["median_ms"]
    )
    result["load_start"], result["load_end"] = load_start, C.load_average()
    result["total_s"] = time.perf_counter() - t_start

    one, two, it = result["one_pass"], result["two_pass"], result["iterated_interfaces"]
    rows = [
        ("single solve median", f"{solve_ms:.2f} ms"),
        (
            "gradient, one reverse pass: median / p90",
            f"{one['median_ms']:.2f} / {one['p90_ms']:.2f} ms "
            f"= {one['ratio_to_single_solve']:.1f} x solve; compile {one['compile_s']:.0f} s",
        ),
        (
            "gradient, two passes (baseline): median / p90",
            f"{two['median_ms']:.2f} / {two['p90_ms']:.2f} ms "
            f"= {two['ratio_to_single_solve']:.1f} x solve; compile {two['compile_s']:.0f} s",
        ),
        ("speed-up of the median", f"{result['speedup_median']:.2f} x"),
        (
            "gradient, interfaces through their iterations",
            f"{it['median_ms']:.2f} / {it['p90_ms']:.2f} ms "
            f"= {it['ratio_to_single_solve']:.1f} x solve; compile {it['compile_s']:.0f} s; "
            f"the implicit interfaces {result['speedup_median_iterated_interfaces']:.2f} x",
        ),
        *[
            (
                f"parts{label}, solves {kind.replace('_', ' ')} ({p['num_cases']} cases)",
                f"solve {p['solve']:.2f}, gradient {p['gradient_one_pass']:.2f} = "
                f"{p['gradient_one_pass'] / p['solve']:.1f} x; "
                f"joint evaluation {p['joint_evaluation']:.2f}, forward-mode J and P {p['forward_mode_J_and_P']:.2f}, "
                f"reverse pass {p['reverse_pass']:.2f} ms",
            )
            for key, label in (("parts_ms", ""), ("parts_iterated_interfaces_ms", " (iterated interfaces)"))
            for kind, p in result[key].items()
        ],
        ("largest relative difference of the gradients", f"{result['max_relative_difference']:.1e}"),
        (
            "the same, implicit against iterated interfaces",
            f"{result['max_relative_difference_iterated_interfaces']:.1e}",
        ),
        ("load average start / end", f"{load_start[0]:.2f} / {result['load_end'][0]:.2f}"),
    ]
    width = max(len(r[0]) for r in rows)
    print("\n".join(f"{a:<{width}}  {b}" for a, b in rows))
    one_ms, two_ms = one["median_ms"], two["median_ms"]
    figures = [
        C.figure("single solve, median", solve_ms, "ms"),
        C.figure(
            "gradient, one reverse pass, median",
            one_ms,
            "ms",
            baseline="two passes (ForwardModeJacobian)",
            ratio=result["speedup_median"],
            slowest=f"{one['max_ms']:.2f} ms",
        ),
        C.figure("gradient, two passes, median", two_ms, "ms"),
        C.figure("gradient, interfaces through their iterations, median", it["median_ms"], "ms"),
        C.figure("speed-up of implicit over iterated interfaces", result["speedup_median_iterated_interfaces"], "x"),
        C.figure("gradient / single solve", one["ratio_to_single_solve"], "x"),
        C.figure("largest relative difference, one against two passes", result["max_relative_difference"], ""),
    ]
    C.write_results(
        "bench_gradient",
        result,
        out=args.out,
        quick=args.quick,
        figures=figures,
        argv=argv,
    )
    return result


if __name__ == "__main__":
    main()
