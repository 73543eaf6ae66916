"""TakoBot benchmark: forward solve and inverse-kinematics steps for n = 7 ... 100 units.

In one process, float64, on the default JAX device, for each size n (units split
distal / proximal as n - n // 2 / n // 2; n = 7 is the seed's 4 + 3):

1. compile time of the single solve (first call minus a steady call);
2. single-solve time from the straight robot (median over reproducible cases: motor
   angles uniform in [-2, 2] rev, seed 0), Newton iterations, continuation steps,
   convergence; the same solves through the shared solve's default path (forward-mode
   Jacobian, i.e. TakoBot without its `residual_jacobian` hook) in the same run, and
   the time of one Jacobian both ways;
3. batched solves (`eqx.filter_vmap`) per item;
4. one resolved-rate IK step (3 x 4 Jacobian by the implicit function theorem + J^+);
5. a 50-step straight-line IK task (`track_path`, 1 mm steps along -y from motors
   (3, 3, 0, 3) rev, as in the notebook) for n <= 20;
6. the NumPy/SciPy baseline (`benchmarks/takobot_baseline.py`): the same residual,
   Newton with a forward-difference Jacobian (the seed's method), on the same cases;
   ratio baseline / jaxcontinuum, and the tip agreement of the two implementations;
7. memory: the dense Jacobian's size (n^2 growth) and the compiled solve's temporaries.

The dense LU of every Newton step runs in LAPACK through SciPy's OpenBLAS, whose default
thread pool (one thread per core) waits for busy cores: set `OPENBLAS_NUM_THREADS=1`
before Python starts on a shared or loaded machine. The setting, and the load average,
are recorded with the results.

Usage::

    python benchmarks/bench_takobot.py            # full run
    python benchmarks/bench_takobot.py --quick    # smoke run (n = 7, 10; few cases)
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_takobot.py --sizes 10 100
"""

from __future__ import annotations

import argparse
import os
import time

import _common as C
import numpy as np

REV = 2 * np.pi
TARGETS_MS = {10: 2.0, 100: 50.0}  # issue 3: per solve
IK_TASK_TARGET_S = 0.5  # issue 3: a 50-step IK task


def _median_ms(ts):
    return float(np.median(ts) * 1e3)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None, help="JSON output path (default benchmarks/results/; quick: a temp dir)")
    ap.add_argument(
        "--sizes",
        type=int,
        nargs="+",
        default=None,
        help="numbers of units to run (default: 7 10 20 50 100; --quick: 7 10)",
    )
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import equinox as eqx
    import jax.numpy as jnp

    import jaxcontinuum as jc
    from jaxcontinuum import line_targets, resolved_rate_step, track_path
    from jaxcontinuum.presets import takobot

    tb = C.baseline_module("takobot_baseline")

    sizes = args.sizes or ([7, 10] if args.quick else [7, 10, 20, 50, 100])
    num_cases = 3 if args.quick else 10
    batch = 8 if args.quick else 64
    baseline_max_n = 20 if args.quick else 100
    rng = np.random.default_rng(0)

    @eqx.filter_jit
    def solve(model, phi, guess):
        return jc.solve(model, phi, guess=guess)

    # TakoBot without its Jacobian hook: the shared solve's default path.
    ForwardMode = jc.ForwardModeJacobian

    @eqx.filter_jit
    def jac_supplied(model, v, phi):
        return model.residual_jacobian(v, phi)

    @eqx.filter_jit
    def jac_forward(model, v, phi):
        return jax.jacfwd(model.residual)(v, phi)

    def _repeat_ms(f, *a, k=5):
        jax.block_until_ready(f(*a))
        t0 = time.perf_counter()
        for _ in range(k):
            jax.block_until_ready(f(*a))
        return (time.perf_counter() - t0) / k * 1e3

    @eqx.filter_jit
    def solve_many(model, phis, guess):
        return eqx.filter_vmap(lambda p: jc.solve(model, p, guess=guess))(phis)

    def tip(o):
        return o.tip_position

    @eqx.filter_jit
    def ik_step(model, sol, phi, dp):
        return resolved_rate_step(model, sol, phi, dp, tip)

    blas_threads = os.environ.get("OPENBLAS_NUM_THREADS", "default (one per core)")
    results = {
        "machine": C.machine_info() | {"openblas_threads": blas_threads},
        "config": {"quick": args.quick, "sizes": sizes, "cases": num_cases, "batch": batch, "case_range_rev": 2.0},
        "sizes": [],
    }
    print(
        f"device {jax.devices()[0]}, jax {jax.__version__}, float64, OPENBLAS_NUM_THREADS "
        f"{blas_threads}, load average {C.load_average()[0]:.1f} on {os.cpu_count()} cores"
    )
    print(
        f"{'n':>4} {'unk':>4} {'compile s':>9} {'solve ms':>9} {'iters':>5} {'cont':>4} "
        f"{'fwd-mode ms':>11} {'batch ms/item':>13} "
        f"{'IK step ms':>10} {'baseline ms':>11} {'ratio':>7} {'tip diff m':>10}"
    )
    for n in sizes:
        model = takobot(units=(n - n // 2, n // 2))
        phis = rng.uniform(-2 * REV, 2 * REV, (num_cases, 4))
        guess = model.initial_guess(jnp.zeros(4))
        t0 = time.perf_counter()
        jax.block_until_ready(solve(model, jnp.asarray(phis[0]), guess))
        first = time.perf_counter() - t0
        # The default path (forward-mode Jacobian) on the same cases, compiled first so
        # that the two are timed interleaved (3 rounds per case): load bursts from
        # other jobs then hit both alike.
        fwd = ForwardMode(model)
        t0 = time.perf_counter()
        jax.block_until_ready(solve(fwd, jnp.asarray(phis[0]), guess))
        fwd_first = time.perf_counter() - t0
        times, cpu_times, sols, fwd_times, fwd_diff = [], [], [], [], 0.0
        for phi in phis:
            for _ in range(3):
                t0, c0 = time.perf_counter(), time.process_time()
                s = jax.block_until_ready(solve(model, jnp.asarray(phi), guess))
                times.append(time.perf_counter() - t0)
                # CPU time of this process (all threads): unlike the wall time it
                # excludes waiting for a core that other jobs hold, so on a loaded
                # machine it is the better estimate of the idle-machine time.
                cpu_times.append(time.process_time() - c0)
                t0 = time.perf_counter()
                sf = jax.block_until_ready(solve(fwd, jnp.asarray(phi), guess))
                fwd_times.append(time.perf_counter() - t0)
            sols.append(s)
            fwd_diff = max(fwd_diff, float(jnp.max(jnp.abs(sf.outputs.tip_position - s.outputs.tip_position))))
        compile_s = first - times[0]
        conv = float(np.mean([bool(s.converged) for s in sols]))
        iters = float(np.mean([int(s.num_steps) for s in sols]))
        cont = float(np.mean([int(s.num_continuation_steps) for s in sols]))
        v0, p0 = sols[0].value, jnp.asarray(phis[0])
        jac_ms = _repeat_ms(jac_supplied, model, v0, p0)
        jac_fwd_ms = _repeat_ms(jac_forward, model, v0, p0)
        # Batched.
        bphis = jnp.asarray(rng.uniform(-2 * REV, 2 * REV, (batch, 4)))
        jax.block_until_ready(solve_many(model, bphis, guess))
        t0 = time.perf_counter()
        bs = jax.block_until_ready(solve_many(model, bphis, guess))
        batch_ms = (time.perf_counter() - t0) / batch * 1e3
        # One IK step.
        s0 = sols[0]
        dp = jnp.array([1e-3, 0.0, 0.0])
        phi0 = jnp.asarray(phis[0])
        jax.block_until_ready(ik_step(model, s0, phi0, dp))
        t0 = time.perf_counter()
        for _ in range(5):
            jax.block_until_ready(ik_step(model, s0, phi0, dp))
        ik_ms = (time.perf_counter() - t0) / 5 * 1e3
        row = {
            "n": n,
            "unknowns": model.num_unknowns,
            "compile_s": compile_s,
            "solve_median_ms": _median_ms(times),
            "solve_median_cpu_ms": _median_ms(cpu_times),
            "converged": conv,
            "mean_iterations": iters,
            "mean_continuation_steps": cont,
            "forward_mode_solve_median_ms": _median_ms(fwd_times),
            "forward_mode_compile_s": fwd_first - fwd_times[0],
            "speedup_over_forward_mode": _median_ms(fwd_times) / _median_ms(times),
            "forward_mode_tip_max_difference_m": fwd_diff,
            "jacobian_supplied_ms": jac_ms,
            "jacobian_forward_mode_ms": jac_fwd_ms,
            "batch_ms_per_item": batch_ms,
            "batch_converged": float(np.mean(np.asarray(bs.converged))),
            "ik_step_ms": ik_ms,
            "jacobian_bytes": 8 * model.num_unknowns**2,
        }
        # The 50-step IK task (sec. 4.2) on the smaller robots.
        if n <= 20:
            # The notebook's lateral task: from motors (3, 3, 0, 3) rev (bent in the y-z
            # plane), 50 steps of 1 mm along -y (random poses may have no straight path).
            phi_ik = jnp.array([3.0, 3.0, 0.0, 3.0]) * REV
            start = solve(model, phi_ik, guess)
            targets = line_targets(start.outputs.tip_position, jnp.array([0.0, -1.0, 0]), 50e-3, 50)
            jax.block_until_ready(track_path(model, phi_ik, targets, tip, guess=start.value))
            t0 = time.perf_counter()
            path = jax.block_until_ready(track_path(model, phi_ik, targets, tip, guess=start.value))
            row["ik_task_50_steps_s"] = time.perf_counter() - t0
            row["ik_task_max_error_m"] = float(path.error.max())
            row["ik_task_converged"] = bool(path.converged.all())
        # Compiled temporaries of the solve (XLA's own accounting), if available.
        try:
            lowered = jax.jit(lambda f, g: jc.solve(model, f, guess=g)).lower(phi0, guess)
            mem = lowered.compile().memory_analysis()
            row["solve_temp_bytes"] = int(mem.temp_size_in_bytes)
        except Exception as e:  # noqa: BLE001 - best effort, backend dependent
            row["solve_temp_bytes"] = None
            row["memory_note"] = f"unavailable: {type(e).__name__}"
        # Baseline.
        if n <= baseline_max_n:
            p = tb.params_of(model)
            bt, diffs, bconv = [], [], []
            for phi, s in zip(phis[: max(1, num_cases if n <= 20 else 2)], sols):
                t0 = time.perf_counter()
                v, ok, _ = tb.newton_fd(phi, p)
                bt.append(time.perf_counter() - t0)
                bconv.append(ok)
                diffs.append(float(np.max(np.abs(tb.tip_position(v, p) - np.asarray(s.outputs.tip_position)))))
            row["baseline_median_ms"] = _median_ms(bt)
            row["baseline_converged"] = float(np.mean(bconv))
            row["ratio_baseline_over_jax"] = row["baseline_median_ms"] / row["solve_median_ms"]
            row["tip_max_difference_m"] = max(d for d, ok in zip(diffs, bconv) if ok) if any(bconv) else None
        results["sizes"].append(row)
        b = row.get("baseline_median_ms", float("nan"))
        r = row.get("ratio_baseline_over_jax", float("nan"))
        d = row.get("tip_max_difference_m") or float("nan")
        print(
            f"{n:>4} {row['unknowns']:>4} {compile_s:>9.1f} {row['solve_median_ms']:>9.2f} {iters:>5.1f} "
            f"{cont:>4.1f} {row['forward_mode_solve_median_ms']:>11.2f} "
            f"{batch_ms:>13.3f} {ik_ms:>10.2f} {b:>11.1f} {r:>7.1f} {d:>10.1e}"
        )
        print(f"      solve CPU time (excludes waiting for a core): {row['solve_median_cpu_ms']:.2f} ms")
        print(
            f"      Jacobian: supplied {jac_ms:.3f} ms, forward mode {jac_fwd_ms:.3f} ms; "
            f"solve {row['speedup_over_forward_mode']:.1f}x faster than the default path "
            f"(tips agree to {fwd_diff:.1e} m)"
        )
        if "ik_task_50_steps_s" in row:
            print(
                f"      50-step IK task: {row['ik_task_50_steps_s']:.3f} s (target {IK_TASK_TARGET_S} s), "
                f"max error {row['ik_task_max_error_m'] * 1e6:.2f} um"
            )
        if n in TARGETS_MS:
            wall_met = "met" if row["solve_median_ms"] <= TARGETS_MS[n] else "NOT met"
            cpu_met = "met" if row["solve_median_cpu_ms"] <= TARGETS_MS[n] else "NOT met"
            print(f"      target {TARGETS_MS[n]} ms per solve: wall {wall_met}, CPU time {cpu_met}")
    results["targets"] = {"solve_ms": TARGETS_MS, "ik_task_s": IK_TASK_TARGET_S}
    figures = []
    for row in results["sizes"]:
        n = row["n"]
        figures.append(
            C.figure(
                f"solve, n = {n}",
                row["solve_median_ms"],
                "ms",
                baseline="NumPy Newton with FD Jacobian" if "ratio_baseline_over_jax" in row else None,
                ratio=row.get("ratio_baseline_over_jax"),
            )
        )
        figures.append(
            C.figure(
                f"solve against the forward-mode default path, n = {n}",
                row["forward_mode_solve_median_ms"],
                "ms",
                baseline="this run's solve (ratio: its speed-up)",
                ratio=row["speedup_over_forward_mode"],
            )
        )
        if "ik_task_50_steps_s" in row:
            figures.append(
                C.figure(
                    f"50-step IK task, n = {n}",
                    row["ik_task_50_steps_s"],
                    "s",
                    slowest=f"max error {row['ik_task_max_error_m']:.1e} m",
                )
            )
    C.write_results(
        "bench_takobot",
        results,
        out=args.out,
        quick=args.quick,
        figures=figures,
        argv=argv,
    )
    return results


if __name__ == "__main__":
    main()
