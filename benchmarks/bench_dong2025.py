"""Benchmark of the dong2025 robot (seed 001) against a SciPy model of the same robot.

Measures, in one process (float64, default JAX device):

1. the section-4.4 drive cases of the seed and tip loads (motor forces through the guide
   tubes), with averaged disk gravity, which is what the SciPy baseline integrates;
2. compile time (first call minus a steady call) of the single solve, the batched solve
   and the parameter gradient;
3. single-solve latency (median over the cases; each called with the model's initial
   guess), and batched throughput (`eqx.filter_vmap` of the solve);
4. the gradient of the flexible tip's height with respect to every friction parameter (12) and
   the two segments' stiffness (`eqx.filter_grad` through the solve, implicit function
   theorem), against central differences of the SciPy model for the same 14 parameters;
5. the SciPy baseline (`benchmarks/dong2025_baseline.py`: RK45 shooting + Levenberg-Marquardt
   with a finite-difference Jacobian, as the seed's MATLAB ode45 + fsolve) on the same
   cases, and the tip agreement between the two.

Usage::

    python benchmarks/bench_dong2025.py            # full run
    python benchmarks/bench_dong2025.py --quick    # smoke run (fewer cases, batch 8)
"""

from __future__ import annotations

import argparse
import time

import _common as C
import numpy as np

CASES = [
    # (shaft forces at the motors [N], payload [kg], pitch [rad])
    ((0.0,) * 6, 0.0, 0.0),
    ((0.0, 15.0, 0.0, 0.0, 26.0, 0.0), 0.0, 0.0),  # in-plane 5/2
    ((7.5, 0.0, 0.0, 0.0, 0.0, 13.0), 0.0, 0.0),  # in-plane 6/1
    ((0.0, 0.0, 8.0, 16.0, 0.0, 5.0), 0.0, 0.0),  # out-of-plane 4/3/6
    ((5.0, 0.0, 8.0, 16.0, 0.0, 0.0), 0.0, 0.0),  # out-of-plane 4/3/1
    ((5.0, 0.0, 8.0, 16.0, 0.0, 0.0), 0.02, 0.5),  # 4/3/1, 20 g, pitched
    ((0.0, 15.0, 0.0, 0.0, 26.0, 0.0), 0.01, 0.0),  # 5/2, 10 g
]


def _timeit(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None, help="JSON output path (default benchmarks/results/; quick: a temp dir)")
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import equinox as eqx
    import jax.numpy as jnp

    import jaxcontinuum as jc
    from jaxcontinuum.rod import ShaftLoads

    DongBaseline = C.baseline_module("dong2025_baseline").DongBaseline
    dong2025 = jc.presets.dong2025

    t_start = time.perf_counter()
    cases = CASES[:3] if args.quick else CASES
    robot = dong2025("averaged")
    base = DongBaseline.from_preset_constants()

    def phi_of(case):
        f, m, p = case
        return ShaftLoads(jnp.asarray(f, float), jnp.asarray([0.0, 0.0, p]), jnp.asarray(m))

    solve = eqx.filter_jit(lambda model, phi, guess: jc.solve(model, phi, guess=guess))
    guesses = [robot.initial_guess(phi_of(c)) for c in cases]

    # ---- single solves ----
    t0 = time.perf_counter()
    jax.block_until_ready(solve(robot, phi_of(cases[0]), guesses[0]))
    first = time.perf_counter() - t0
    per_case, tips, conv = [], [], []
    for c, g in zip(cases, guesses):
        phi = phi_of(c)
        sol = jax.block_until_ready(solve(robot, phi, g))
        ts = _timeit(lambda: jax.block_until_ready(solve(robot, phi, g)), 3)
        per_case.append(float(np.median(ts)))
        tips.append(np.asarray(sol.outputs.rod.tip_position))
        conv.append(bool(sol.converged))
    steady0 = per_case[0]
    single = {
        "median_ms": 1e3 * float(np.median(per_case)),
        "per_case_ms": [1e3 * t for t in per_case],
        "converged": conv,
    }

    # ---- batched ----
    batch_sizes = [8] if args.quick else [8, 64]
    vsolve = eqx.filter_jit(eqx.filter_vmap(lambda phi, g: jc.solve(robot, phi, guess=g)))
    batched = []
    rng = np.random.default_rng(0)
    compile_batched = None
    for n in batch_sizes:
        idx = rng.integers(0, len(cases), n)
        phis = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *[phi_of(cases[i]) for i in idx])
        gs = jnp.stack([guesses[i] for i in idx])
        t0 = time.perf_counter()
        out = jax.block_until_ready(vsolve(phis, gs))
        t_first = time.perf_counter() - t0
        ts = _timeit(lambda: jax.block_until_ready(vsolve(phis, gs)), 2)
        if compile_batched is None:
            compile_batched = t_first - float(np.median(ts))
        batched.append(
            {
                "batch": n,
                "per_solve_ms": 1e3 * float(np.median(ts)) / n,
                "solves_per_s": n / float(np.median(ts)),
                "converged": int(np.sum(np.asarray(out.converged))),
            }
        )

    # ---- gradient wrt friction and stiffness ----
    grad_case = cases[1]
    phi_g = phi_of(grad_case)
    sol_g = solve(robot, phi_g, guesses[1])

    def height(model):
        return jc.solve(model, phi_g, guess=sol_g.value).outputs.rod.tip_position[1]

    grad_fn = eqx.filter_jit(eqx.filter_grad(height))
    t0 = time.perf_counter()
    g = jax.block_until_ready(grad_fn(robot))
    g_first = time.perf_counter() - t0
    g_time = float(np.median(_timeit(lambda: jax.block_until_ready(grad_fn(robot)), 3)))
    grad_vec = np.concatenate(
        [
            np.asarray(g.tubes.static_friction),
            np.asarray(g.tubes.friction_coefficient),
            [float(g.rod.segments[0].youngs_modulus), float(g.rod.segments[2].youngs_modulus)],
        ]
    )

    # ---- SciPy baseline ----
    b_times, b_tips, b_ok, b_nfev = [], [], [], []
    for c in cases:
        t0 = time.perf_counter()
        r = base.solve(*c)
        b_times.append(time.perf_counter() - t0)
        b_tips.append(r["tip_position"])
        b_ok.append(r["success"])
        b_nfev.append(r["nfev"])
    agreement = [float(np.linalg.norm(a - b)) for a, b, ok in zip(tips, b_tips, b_ok) if ok]

    # Central-difference gradient of the baseline, w.r.t. the friction parameters (quick: 2).
    fd_params = (
        [("friction_coefficient", 4), ("static_friction", 4)]
        if args.quick
        else [(k, i) for k in ("static_friction", "friction_coefficient") for i in range(6)]
    )
    from jaxcontinuum.presets import _dong2025 as d

    fd = []
    base_arrays = {
        "static_friction": np.array(d.STATIC_FRICTION),
        "friction_coefficient": np.array(d.FRICTION_COEFFICIENT),
    }
    for k, i in fd_params:
        vals = []
        h = 1e-4
        for sgn in (1, -1):
            arr = base_arrays[k].copy()
            arr[i] += sgn * h
            # Tight tolerances so that the differences resolve the derivative (the timing
            # estimate below uses the baseline's default tolerances instead).
            r = DongBaseline.from_preset_constants(**{k: arr}).solve(*grad_case, rtol=1e-9, atol=1e-12)
            vals.append(r["tip_position"][1])
        fd.append((vals[0] - vals[1]) / (2 * h))
    # A central-difference gradient in 14 parameters costs 28 baseline solves.
    fd_time_full = 28 * float(np.median(b_times))

    jax_single = single["median_ms"] / 1e3
    result = {
        "machine": C.machine_info(),
        "config": {"quick": args.quick, "disk_gravity": "averaged", "steps_per_disk": 4, "num_cases": len(cases)},
        "compile": {"single_s": first - steady0, "batched_s": compile_batched, "gradient_s": g_first - g_time},
        "single": single,
        "batched": batched,
        "gradient": {
            "ms": 1e3 * g_time,
            "over_solve": g_time / per_case[1],
            "d_height_d_static_friction": grad_vec[:6].tolist(),
            "d_height_d_friction_coefficient": grad_vec[6:12].tolist(),
            "d_height_d_youngs": grad_vec[12:].tolist(),
        },
        "baseline": {
            "median_ms": 1e3 * float(np.median(b_times)),
            "converged": b_ok,
            "nfev": b_nfev,
            "fd_gradient_s_for_14_params_est (28 median solves)": fd_time_full,
            "fd_gradient_flexible_tip_height": dict(zip([f"{k}[{i}]" for k, i in fd_params], fd)),
            "ift_gradient_same_params": [
                float(grad_vec[(0 if k == "static_friction" else 6) + i]) for k, i in fd_params
            ],
        },
        "agreement": {"max_tip_distance_m": max(agreement) if agreement else None},
        "ratios": {
            "single_solve_speedup": float(np.median(b_times)) / jax_single,
            "batched_speedup": float(np.median(b_times)) / (batched[-1]["per_solve_ms"] / 1e3),
            "gradient_speedup_vs_fd": fd_time_full / g_time,
        },
        "total_wall_s": time.perf_counter() - t_start,
    }
    print(
        f"device {result['machine']['jax_device']}, jax {jax.__version__}, "
        f"load average {result['machine']['load_average_at_start']}"
    )
    print(
        f"compile: single {result['compile']['single_s']:.1f} s, batched {compile_batched:.1f} s, "
        f"gradient {result['compile']['gradient_s']:.1f} s"
    )
    print(
        f"single solve: median {single['median_ms']:.1f} ms (JAX) vs {result['baseline']['median_ms']:.0f} ms "
        f"(SciPy): x{result['ratios']['single_solve_speedup']:.1f}"
    )
    for b in batched:
        print(
            f"batch {b['batch']}: {b['per_solve_ms']:.2f} ms/solve, {b['solves_per_s']:.0f}/s, "
            f"{b['converged']}/{b['batch']} converged"
        )
    print(
        f"gradient (14 params, IFT): {1e3 * g_time:.1f} ms = {result['gradient']['over_solve']:.1f} solves; "
        f"SciPy central differences ~{fd_time_full:.1f} s: x{result['ratios']['gradient_speedup_vs_fd']:.0f}"
    )
    print(f"tip agreement JAX vs SciPy (converged cases): {result['agreement']['max_tip_distance_m']:.2e} m")
    ratios = result["ratios"]
    slowest = int(np.argmax(per_case))
    figures = [
        C.figure(
            "single solve, median",
            single["median_ms"],
            "ms",
            baseline="SciPy RK45 + LM baseline",
            ratio=ratios["single_solve_speedup"],
            slowest=f"case {slowest}: {1e3 * per_case[slowest]:.1f} ms",
        ),
        C.figure(
            f"batched solve, batch {batched[-1]['batch']}",
            batched[-1]["per_solve_ms"],
            "ms/solve",
            baseline="SciPy baseline, one at a time",
            ratio=ratios["batched_speedup"],
        ),
        C.figure(
            "gradient, 14 parameters",
            1e3 * g_time,
            "ms",
            baseline="SciPy central differences (estimate)",
            ratio=ratios["gradient_speedup_vs_fd"],
        ),
        C.figure("compile, single solve", result["compile"]["single_s"], "s"),
        C.figure("tips against the SciPy model, max", result["agreement"]["max_tip_distance_m"], "m"),
    ]
    C.write_results(
        "bench_dong2025",
        result,
        out=args.out,
        quick=args.quick,
        figures=figures,
        argv=argv,
    )
    return result


if __name__ == "__main__":
    main()
