"""Calibration benchmark on the real FTDCR v4 data (opencr-mujoco sysid recording).

In one process (float64, default JAX device):

1. Levenberg-Marquardt through the implicit function theorem (`jc.calibrate`, vmapped
   warm-started solves) of `ftdcr_v4_calibration()` (39 parameter
   entries: tendon stiffness and zero offsets, friction, pattern twists, base pose,
   marker) on `--samples` training samples (`--select`: evenly spaced along the
   recording, or half of them spread over the measured workspace); the time to
   the first iteration includes compilation, reported separately;
2. the gradient-free baseline the way opencr-mujoco calibrates: SciPy Powell on the same
   model and the same loss (our compiled batched prediction, so the model evaluation is
   identical, over the samples LM fits), from `--powell-starts` starts (the prior, then
   the prior perturbed by 0.2 of each coordinate's scale) sharing a budget equal to the
   LM fit's time without compilation (its fit time minus its first iteration plus one
   average iteration; `--powell-time` overrides). The budget is enforced per loss
   evaluation (one Powell sweep over 39 directions is hundreds of evaluations) and the
   best point evaluated by any start is kept;
3. both evaluated with the source's metric (tip RMSE after removing the mean offset, mm
   and % of 186.5 mm) on the training subset and on the whole validation file (an
   evenly spaced subset of it with `--quick`).

Usage::

    python benchmarks/bench_calibration.py            # full run
    python benchmarks/bench_calibration.py --quick    # smoke run (small subset)

Writes JSON to benchmarks/results/bench_calibration-<UTC>.json (or --out; quick: a temp dir).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time

import _common as C
import numpy as np

DATA = C.HERE.parent.parent / "shared" / "data" / "opencr-ftdcr-v4"
PREFIX = "tdcr_sysid_20260511-183002_"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--samples", type=int, default=None)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument(
        "--select",
        choices=("even", "spread"),
        default="even",
        help="which training rows: evenly spaced, or half evenly spaced and half "
        "spread over the measured workspace (jaxcontinuum.select_samples)",
    )
    ap.add_argument("--time-limit", type=float, default=None, help="seconds for the LM fit")
    ap.add_argument("--no-friction", action="store_true")
    ap.add_argument(
        "--friction-memory",
        action="store_true",
        help="friction direction with memory (motion_direction(memory=True)): "
        "an actuator that holds still keeps its friction state",
    )
    ap.add_argument(
        "--internal-friction",
        action="store_true",
        help="also fit friction at the disks inside the robot (per radian of bend)",
    )
    ap.add_argument(
        "--gravity",
        action="store_true",
        help="backbone weight (the source's effective density) and a fitted gravity vector",
    )
    ap.add_argument(
        "--powell-time",
        type=float,
        default=None,
        help="seconds for Powell (default: the LM fit's time after its first "
        "iteration, i.e. without compilation; 10 s with --quick)",
    )
    ap.add_argument(
        "--powell-starts",
        type=int,
        default=3,
        help="number of Powell starts sharing the budget (the prior, then perturbed)",
    )
    ap.add_argument("--out", default=None, help="JSON output path (default benchmarks/results/; quick: a temp dir)")
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import scipy.optimize

    import jaxcontinuum as jc
    from jaxcontinuum._calibrate import _make_params, _residuals, predict_chunked
    from jaxcontinuum._data import pattern_family
    from jaxcontinuum.presets._ftdcr_v4 import ftdcr_v4_loads, LENGTH

    machine = C.machine_info()

    quick = args.quick
    load_start = C.load_average()
    n = args.samples or (16 if quick else 96)
    iters = args.iterations or (2 if quick else 25)
    limit = args.time_limit or (60.0 if quick else 540.0)
    friction = not args.no_friction
    tr = jc.load_motion_csv(DATA / (PREFIX + "train.csv"), num_inputs=9)
    va = jc.load_motion_csv(DATA / (PREFIX + "val.csv"), num_inputs=9)
    idx = jc.select_samples(tr.points, n, args.select)
    take = lambda phi, i: jax.tree_util.tree_map(lambda x: jnp.asarray(x)[i], phi)
    # Friction directions come from the whole recordings (previous row), then subsets.
    phi_tr = take(ftdcr_v4_loads(tr, friction, memory=args.friction_memory), idx)
    meas_tr = tr.points[idx]
    phi_va = ftdcr_v4_loads(va, friction, memory=args.friction_memory)
    if quick:
        iva = np.linspace(0, len(va) - 1, n).astype(int)
        va = va.subset(iva)
        phi_va = take(phi_va, iva)
    system, params, bounds, scales = jc.presets.ftdcr_v4_calibration(
        friction=friction, gravity=args.gravity, internal_friction=args.internal_friction
    )

    t0 = time.perf_counter()
    res = jc.calibrate(
        system,
        phi_tr,
        meas_tr,
        params,
        bounds=bounds,
        scales=scales,
        val=(phi_va, va.points),
        patterns=[pattern_family(p) for p in tr.patterns[idx]],
        val_patterns=[pattern_family(p) for p in va.patterns],
        max_iterations=iters,
        time_limit=limit,
        verbose=True,
    )
    lm_seconds = time.perf_counter() - t0
    hist = res.history
    per_iter = (hist[-1][3] - hist[0][3]) / max(len(hist) - 1, 1) if len(hist) > 1 else None
    first = hist[0][3] if hist else None

    # ---- SciPy Powell on the same model and loss, the same wall time --------------------
    plist = _make_params(system, params, bounds, scales)
    keep = tuple((True,) * int(np.prod(p.shape)) for p in plist)
    steps = (16, 8)
    z0 = np.concatenate([p.z0() for p in plist])
    guess = jax.vmap(system.model.initial_guess)(phi_tr)
    # The samples LM fits (those whose solve converges at the prior, as in calibrate).
    _, pred0, guess, ok0 = _residuals(system, plist, keep, jnp.asarray(z0), phi_tr, guess, meas_tr, np.ones(n), steps)
    w = np.asarray(ok0, float)
    prior_train = 1e3 * jc.aligned_rmse(np.asarray(pred0)[w > 0], meas_tr[w > 0])
    evals = [0]
    best = [np.inf, z0]
    clock = {"start": None, "budget": None}

    class _OutOfTime(Exception):
        pass

    def loss(z):
        # The budget is enforced per evaluation (a Powell iteration over 39 directions
        # takes hundreds of evaluations, far longer than a callback interval).
        if clock["start"] is not None and time.perf_counter() - clock["start"] > clock["budget"]:
            raise _OutOfTime
        evals[0] += 1
        r, _, _, ok = _residuals(system, plist, keep, jnp.asarray(z), phi_tr, guess, meas_tr, w, steps)
        if not np.all(np.asarray(ok) | (w == 0)):
            return 1e3  # a fitted sample's solve failed: reject (LM rejects such steps too)
        f = float(np.sum(np.asarray(r) ** 2))
        if f < best[0]:
            best[0], best[1] = f, np.array(z, copy=True)
        return f

    loss(z0)  # already compiled by the LM fit; not timed
    if args.powell_time is not None:
        budget = args.powell_time
    elif quick:
        budget = 10.0  # quick: a smoke run of the Powell loop, not a comparison
    else:
        # LM's fit time without compilation: its first iteration holds the compiles.
        fit_s = hist[-1][3] if hist else lm_seconds
        budget = max(fit_s - (first or 0.0) + (per_iter or 0.0), 30.0)
    num_starts = max(args.powell_starts, 1)
    rng = np.random.default_rng(0)
    starts = []
    clock["start"], clock["budget"] = time.perf_counter(), budget
    for k in range(num_starts):
        # Several starts the way opencr-mujoco calibrates: the prior, then the prior
        # perturbed by 0.2 of each coordinate's scale (20 % for the log-parametrised
        # stiffness, 0.2 mm for offsets, 0.02 rad for twists); each start gets an equal
        # share of the remaining budget.
        zs = z0 if k == 0 else z0 + 0.2 * rng.standard_normal(z0.shape)
        t_k = time.perf_counter()
        share = (budget - (t_k - clock["start"])) / (num_starts - k)
        if share <= 0:
            break
        clock["budget"] = (t_k - clock["start"]) + share
        best_before, e0 = best[0], evals[0]
        try:
            out = scipy.optimize.minimize(
                loss, zs, method="Powell", options={"maxfev": 100000, "xtol": 1e-4, "ftol": 1e-8}
            )
            status = "converged" if out.success else str(out.message)
            f_end = float(out.fun)
        except _OutOfTime:
            status, f_end = "out of time", None
        starts.append(
            {
                "start": k,
                "status": status,
                "evaluations": evals[0] - e0,
                "seconds": time.perf_counter() - t_k,
                "final_ssr_m2": f_end,
                "improved_best": bool(best[0] < best_before),
            }
        )
        print(
            f"Powell start {k}: {status}, {evals[0] - e0} evaluations, "
            f"{time.perf_counter() - t_k:.1f} s, best SSR so far {best[0]:.4e} m^2"
        )
    powell_seconds = time.perf_counter() - clock["start"]
    z_best = best[1]
    _, pred_p, _, _ = _residuals(system, plist, keep, jnp.asarray(z_best), phi_tr, guess, meas_tr, w, steps)
    pred_pv, ok_pv = predict_chunked(system, plist, keep, z_best, phi_va, n, steps)
    lm = 1e3 * LENGTH
    powell_train = 1e3 * jc.aligned_rmse(np.asarray(pred_p)[w > 0], meas_tr[w > 0])
    powell_val = 1e3 * jc.aligned_rmse(pred_pv[ok_pv], va.points[ok_pv])
    result = {
        "machine": machine,
        "config": {
            "quick": quick,
            "samples": n,
            "select": args.select,
            "iterations": iters,
            "time_limit_s": limit,
            "friction": friction,
            "internal_friction": args.internal_friction,
            "friction_memory": args.friction_memory,
            "gravity": args.gravity,
            "device": str(jax.devices()[0]),
            "python": sys.version.split()[0],
            "jax": jax.__version__,
            "machine": platform.machine(),
            "load_average_start": load_start,
            "load_average_end": C.load_average(),
            "note": "2 CPU cores shared with other sessions (see the load averages)",
        },
        "prior": {"train_rmse_mm": prior_train},
        "lm": {
            "seconds_total": lm_seconds,
            "first_iteration_s_incl_compile": first,
            "seconds_per_iteration": per_iter,
            "seconds_fit": hist[-1][3] if hist else None,
            "iterations": res.num_iterations,
            "train_rmse_mm": res.train_rmse_mm,
            "val_rmse_mm": res.val_rmse_mm,
            "val_rmse_percent_length": 100 * res.val_rmse_mm / lm,
            "converged_val": int(np.sum(res.converged_val)),
            "num_val": len(va),
            "unidentifiable": res.unidentifiable,
            "per_pattern_mm": res.per_pattern_mm,
            "values": {k: np.asarray(v).tolist() for k, v in res.values.items()},
            "std_errors": {k: np.asarray(v).tolist() for k, v in res.std_errors.items()},
        },
        "powell": {
            "seconds": powell_seconds,
            "budget_s": budget,
            "starts": starts,
            "evaluations": evals[0],
            "converged_val": int(np.sum(ok_pv)),
            "train_rmse_mm": powell_train,
            "val_rmse_mm": powell_val,
            "val_rmse_percent_length": 100 * powell_val / lm,
        },
    }
    result["ratio_powell_val_over_lm_val"] = powell_val / res.val_rmse_mm
    print(json.dumps({k: result[k] for k in ("lm", "powell")}, indent=1, default=float)[:3000])
    print(
        f"LM: val {res.val_rmse_mm:.2f} mm ({100 * res.val_rmse_mm / lm:.2f} %), "
        f"Powell (same time, {len(starts)} starts, {evals[0]} evaluations): val {powell_val:.2f} mm"
    )
    figures = [
        C.figure(
            "LM fit, validation RMSE",
            res.val_rmse_mm,
            "mm",
            baseline="SciPy Powell in the same time",
            ratio=result["ratio_powell_val_over_lm_val"],
        ),
        C.figure("LM fit, training RMSE", res.train_rmse_mm, "mm"),
        C.figure("LM fit, seconds per iteration", per_iter, "s"),
        C.figure("LM fit, first iteration (compilation included)", first, "s"),
        C.figure("Powell, validation RMSE", powell_val, "mm"),
    ]
    C.write_results(
        "bench_calibration",
        result,
        out=args.out,
        quick=quick,
        figures=figures,
        argv=argv,
    )
    return result


if __name__ == "__main__":
    main()
