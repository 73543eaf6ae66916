"""Trajectory-optimisation benchmark of the seed-003 snake head-neck robot.

Measures, in one process (float64, default JAX device):

1. compile time of the trajectory optimiser (first call on a 2-point problem minus a
   second call), reported separately;
2. the 241-point 3D head trajectory (`head_trajectory_3d`): wall time, maximum tip error
   (x0, y0, the seed's criterion eqs. 46-48) over the reachable points, number reachable;
   in air (vertical) and with buoyancy (horizontal in water, Table I N 3). The seed:
   50 h and 90 h with a genetic algorithm in MATLAB; our target: <= 60 s, <= 1 mm;
3. the 2-position problem (lateral extrema, Table I N 1; seed: 30 h): SciPy
   `differential_evolution` on a NumPy/fsolve model written like the seed's MATLAB code
   (`snake_scipy_baseline.py`, frictionless as the seed's gait generation) with a fixed
   budget, then our optimiser run to the error DE reached; the ratio of times at equal
   error. Both use the frictionless preset so that they solve the same model (checked:
   the two models' tips agree).

Usage::

    python benchmarks/bench_snake.py           # full run
    python benchmarks/bench_snake.py --quick   # smoke run
"""

from __future__ import annotations

import argparse
import time

import _common as C
import numpy as np

SEED_HOURS = {"2 positions (N 1)": 30.0, "241 positions (N 2)": 50.0, "241 positions, buoyancy (N 3)": 90.0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run (small DE budget)")
    ap.add_argument("--out", default=None, help="JSON output path (default benchmarks/results/; quick: a temp dir)")
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxcontinuum as jc
    from jaxcontinuum.presets._snake import PAIRS
    from jaxcontinuum.vertebra import head_trajectory_3d, lateral_undulation, tip_xy, VertebraLoads

    sb = C.baseline_module("snake_scipy_baseline")

    def optimise(robot, goals, tol=1e-6):
        return jc.optimise_trajectory(
            robot, goals, VertebraLoads, tip_xy, num_actuators=4, upper=2.5, pairs=PAIRS, tol=tol
        )

    out = {"machine": C.machine_info()}
    two = lateral_undulation(0.05)
    air = jc.presets.snake("air")
    t0 = time.perf_counter()
    optimise(air, two)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    res2 = optimise(air, two)
    second = time.perf_counter() - t0
    out["compile_s"] = first - second
    out["two_positions_s"] = second
    out["two_positions_max_error_m"] = float(res2.error.max())
    print(f"compile: {first - second:.1f} s; 2 positions: {second:.3f} s, max error {res2.error.max() * 1e3:.2e} mm")

    goals = head_trajectory_3d(241)
    rows = {}
    for name, env in (("air (vertical)", "air"), ("water, horizontal (buoyancy)", "water_horizontal")):
        robot = jc.presets.snake(env)
        t0 = time.perf_counter()
        res = optimise(robot, goals)
        dt = time.perf_counter() - t0
        reach = res.reachable
        rows[name] = {
            "points": 241,
            "time_s": dt,
            "reachable": int(reach.sum()),
            "max_error_m": float(res.error[reach].max()) if reach.any() else None,
            "restarts": int(res.restarts.sum()),
            "iterations": int(res.iterations.sum()),
        }
        print(
            f"241 points, {name}: {dt:.2f} s, {reach.sum()}/241 reachable, max error "
            f"{res.error[reach].max() * 1e3:.2e} mm, {res.restarts.sum()} restarts"
        )
    out["trajectory_241"] = rows

    # SciPy differential evolution on the 2-position problem, same (frictionless) model.
    free = jc.presets.snake("air", friction=False)
    p = sb.robot_arrays(free)
    check = np.array([0.6, 0.3, 0.0, 0.0])
    ours = np.asarray(jc.solve(free, VertebraLoads(check)).outputs.tip_position)
    _, base_tip, _ = sb.solve(p, check)
    out["baseline_tip_agreement_m"] = float(np.max(np.abs(ours - base_tip)))
    maxiter, popsize = (1, 3) if args.quick else (10, 10)
    t0 = time.perf_counter()
    de = [sb.de_point(p, g, maxiter, popsize) for g in two]
    t_de = time.perf_counter() - t0
    err_de = max(d[2] for d in de)
    evals = sum(d[3] for d in de)
    optimise(free, two, tol=err_de)  # compile for this model instance's first call
    t0 = time.perf_counter()
    res_eq = optimise(free, two, tol=err_de)
    t_eq = time.perf_counter() - t0
    t0 = time.perf_counter()
    res_fine = optimise(free, two)
    t_fine = time.perf_counter() - t0
    out["differential_evolution"] = {
        "maxiter": maxiter,
        "popsize": popsize,
        "evaluations": evals,
        "time_s": t_de,
        "max_error_m": err_de,
        "ours_to_equal_error_s": t_eq,
        "ours_equal_error_max_m": float(res_eq.error.max()),
        "ratio_time_equal_error": t_de / t_eq,
        "ours_to_1e-6_m_s": t_fine,
        "ours_1e-6_max_error_m": float(res_fine.error.max()),
    }
    print(f"baseline/ours tip agreement: {out['baseline_tip_agreement_m']:.1e} m")
    print(
        f"differential_evolution ({evals} model solves): {t_de:.1f} s, max error "
        f"{err_de * 1e3:.2f} mm; ours to that error: {t_eq:.3f} s "
        f"(ratio {t_de / t_eq:.0f}x); ours to 1 um: {t_fine:.3f} s"
    )
    out["seed_hours"] = SEED_HOURS
    figures = [
        C.figure(
            "2 positions (N 1)",
            second,
            "s",
            baseline="seed's genetic algorithm (30 h)",
            ratio=3600 * SEED_HOURS["2 positions (N 1)"] / second,
        )
    ]
    for (name, row), seed_key in zip(rows.items(), ("241 positions (N 2)", "241 positions, buoyancy (N 3)")):
        figures.append(
            C.figure(
                f"241 positions, {name}",
                row["time_s"],
                "s",
                baseline=f"seed's genetic algorithm ({SEED_HOURS[seed_key]:.0f} h)",
                ratio=3600 * SEED_HOURS[seed_key] / row["time_s"],
                slowest=f"max error {row['max_error_m']} m",
            )
        )
    figures.append(
        C.figure(
            "2 positions to differential evolution's error",
            t_eq,
            "s",
            baseline="SciPy differential_evolution",
            ratio=t_de / t_eq,
        )
    )
    figures.append(C.figure("compile, trajectory optimiser", out["compile_s"], "s"))
    C.write_results(
        "bench_snake",
        out,
        out=args.out,
        quick=args.quick,
        figures=figures,
        argv=argv,
    )
    return out


if __name__ == "__main__":
    main()
