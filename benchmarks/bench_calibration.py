"""Calibration benchmark on the real FTDCR v4 data (opencr-mujoco sysid recording).

In one process (float64, default JAX device):

1. Levenberg-Marquardt through the implicit function theorem (`jaxcontinuum._calibrate.
   calibrate`, vmapped warm-started solves) of `ftdcr_v4_calibration()` (39 parameter
   entries: tendon stiffness and zero offsets, friction, pattern twists, base pose,
   marker) on `--samples` training samples evenly spaced along the recording; the time to
   the first iteration includes compilation, reported separately;
2. the gradient-free baseline the way opencr-mujoco calibrates: SciPy Powell on the same
   model and the same loss (our compiled batched prediction, so the model evaluation is
   identical), restarted from several starts (the prior, then priors perturbed by 20 %),
   given the LM fit's wall time after its first iteration (both exclude compilation;
   `--powell-time` overrides);
3. both evaluated with the source's metric (tip RMSE after removing the mean offset, mm
   and % of 186.5 mm) on the training subset and on the whole validation file.

Usage::

    python benchmarks/bench_calibration.py            # full (tens of minutes on 2 cores)
    python benchmarks/bench_calibration.py --quick    # smoke run (small subset)

Writes JSON to benchmarks/results/bench_calibration.json (or --out).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE / "results" / "bench_calibration.json"
DATA = HERE.parent.parent / "shared" / "data" / "opencr-ftdcr-v4"
PREFIX = "tdcr_sysid_20260511-183002_"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--samples", type=int, default=None)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--time-limit", type=float, default=None, help="seconds for the LM fit")
    ap.add_argument("--no-friction", action="store_true")
    ap.add_argument("--powell-time", type=float, default=None,
                    help="seconds for Powell (default: the LM fit's time after its first "
                         "iteration, i.e. without compilation; 30 s with --quick)")
    ap.add_argument("--out", default=str(DEFAULT_OUT))
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import scipy.optimize

    from jaxcontinuum._calibrate import (
        _make_params, _residuals, aligned_rmse, calibrate, predict_chunked,
    )
    from jaxcontinuum._data import load_motion_csv, pattern_family
    from jaxcontinuum.presets._ftdcr_v4 import LENGTH, ftdcr_v4_calibration, ftdcr_v4_loads

    quick = args.quick
    n = args.samples or (16 if quick else 96)
    iters = args.iterations or (2 if quick else 25)
    limit = args.time_limit or (60.0 if quick else 540.0)
    friction = not args.no_friction
    tr = load_motion_csv(DATA / (PREFIX + "train.csv"), num_inputs=9)
    va = load_motion_csv(DATA / (PREFIX + "val.csv"), num_inputs=9)
    if quick:
        va = va.subset(np.linspace(0, len(va) - 1, n).astype(int))
    idx = np.linspace(0, len(tr) - 1, n).astype(int)
    take = lambda phi, i: jax.tree_util.tree_map(lambda x: jnp.asarray(x)[i], phi)
    phi_tr = take(ftdcr_v4_loads(tr, friction), idx)
    meas_tr = tr.points[idx]
    phi_va = ftdcr_v4_loads(va, friction)
    system, params, bounds, scales = ftdcr_v4_calibration(friction=friction)

    t0 = time.perf_counter()
    res = calibrate(system, phi_tr, meas_tr, params, bounds=bounds, scales=scales,
                    val=(phi_va, va.points), patterns=[pattern_family(p) for p in tr.patterns[idx]],
                    val_patterns=[pattern_family(p) for p in va.patterns],
                    max_iterations=iters, time_limit=limit, verbose=True)
    lm_seconds = time.perf_counter() - t0
    hist = res.history
    per_iter = (hist[-1][3] - hist[0][3]) / max(len(hist) - 1, 1) if len(hist) > 1 else None
    first = hist[0][3] if hist else None

    # ---- SciPy Powell on the same model and loss, the same wall time --------------------
    plist = _make_params(system, params, bounds, scales)
    keep = tuple((True,) * int(np.prod(p.shape)) for p in plist)
    steps = (16, 8)
    guess = jax.vmap(system.model.initial_guess)(phi_tr)
    w = np.ones(n)
    z0 = np.concatenate([p.z0() for p in plist])
    evals = [0]

    def loss(z):
        evals[0] += 1
        r, _, _, ok = _residuals(system, plist, keep, jnp.asarray(z), phi_tr, guess, meas_tr, w, steps)
        if not np.all(np.asarray(ok)):
            return 1e3
        return float(np.sum(np.asarray(r) ** 2))

    loss(z0)  # compile outside the budget
    _, pred0, _, _ = _residuals(system, plist, keep, jnp.asarray(z0), phi_tr, guess, meas_tr, w, steps)
    prior_train = 1e3 * aligned_rmse(np.asarray(pred0), meas_tr)
    rng = np.random.default_rng(0)
    best = (loss(z0), z0)
    start_t = time.perf_counter()
    starts = 0
    if args.powell_time is not None:
        budget = args.powell_time
    elif quick:
        budget = 30.0
    else:
        budget = max(lm_seconds - (first or 0.0), 30.0)
    while time.perf_counter() - start_t < budget:
        zs = z0 if starts == 0 else z0 + 0.2 * rng.standard_normal(z0.shape)
        starts += 1
        remaining = budget - (time.perf_counter() - start_t)

        def cb(xk):
            if time.perf_counter() - start_t > budget:
                raise StopIteration

        try:
            out = scipy.optimize.minimize(loss, zs, method="Powell", callback=cb,
                                          options={"maxfev": 100000, "xtol": 1e-4, "ftol": 1e-8})
            z_end, f_end = out.x, out.fun
        except StopIteration:
            z_end, f_end = None, None
        if f_end is not None and f_end < best[0]:
            best = (f_end, z_end)
        if remaining <= 0:
            break
    powell_seconds = time.perf_counter() - start_t
    _, pred_p, _, _ = _residuals(system, plist, keep, jnp.asarray(best[1]), phi_tr, guess, meas_tr, w, steps)
    pred_pv, ok_pv = predict_chunked(system, plist, keep, best[1], phi_va, n, steps)
    lm = 1e3 * LENGTH
    powell_train = 1e3 * aligned_rmse(np.asarray(pred_p), meas_tr)
    powell_val = 1e3 * aligned_rmse(pred_pv[ok_pv], va.points[ok_pv])
    result = {
        "config": {"quick": quick, "samples": n, "iterations": iters, "time_limit_s": limit,
                   "friction": friction, "device": str(jax.devices()[0]), "python": sys.version.split()[0],
                   "jax": jax.__version__, "machine": platform.machine(),
                   "note": "2 shared CPU cores under heavy load from other sessions"},
        "prior": {"train_rmse_mm": prior_train},
        "lm": {"seconds_total": lm_seconds, "first_iteration_s_incl_compile": first,
               "seconds_per_iteration": per_iter, "iterations": res.num_iterations,
               "train_rmse_mm": res.train_rmse_mm, "val_rmse_mm": res.val_rmse_mm,
               "val_rmse_percent_length": 100 * res.val_rmse_mm / lm,
               "converged_val": int(np.sum(res.converged_val)), "num_val": len(va),
               "unidentifiable": res.unidentifiable, "per_pattern_mm": res.per_pattern_mm,
               "values": {k: np.asarray(v).tolist() for k, v in res.values.items()},
               "std_errors": {k: np.asarray(v).tolist() for k, v in res.std_errors.items()}},
        "powell": {"seconds": powell_seconds, "starts": starts, "evaluations": evals[0],
                   "train_rmse_mm": powell_train, "val_rmse_mm": powell_val,
                   "val_rmse_percent_length": 100 * powell_val / lm},
    }
    result["ratio_powell_val_over_lm_val"] = powell_val / res.val_rmse_mm
    print(json.dumps({k: result[k] for k in ("lm", "powell")}, indent=1, default=float)[:3000])
    print(f"LM: val {res.val_rmse_mm:.2f} mm ({100 * res.val_rmse_mm / lm:.2f} %), "
          f"Powell (same time, {starts} starts, {evals[0]} evaluations): val {powell_val:.2f} mm")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1, default=float))
    return result


if __name__ == "__main__":
    main()
