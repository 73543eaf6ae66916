"""Batched constant-curvature inverse kinematics (`jaxcontinuum.arc.cc_inverse_kinematics`).

Target set ("reachable CC targets", reproducible): a two-segment CC robot, segments of
0.1 m; for each target and each segment a bend `|x_k| = kappa_k L_k` uniform in
[0, pi/2] rad and a bending direction uniform in [0, 2 pi), seed 0; the target is the tip
of that configuration. The IK must reach the tip within 1 um with every segment bent at
most pi/2 (the same limits the targets were drawn within, so every target is reachable).

Measured in one process (float64, default JAX device):

1. `jaxcontinuum`: compile time (first call minus a steady call), steady batched time,
   solves per second, success rate, tip errors; a single-target call (padded to the
   smallest compiled batch, 64).
2. Baseline, per target, the way the MATLAB toolboxes do it: Newton-Raphson with a
   finite-difference Jacobian and its pseudo-inverse, NumPy kinematics, the same starts
   in the same order (next start only on failure); and `scipy.optimize.least_squares`
   (trust-region reflective, finite differences, the bend limits as a penalty residual
   like ours). On a subset of the targets (timing is per target).
3. CRVisToolkit (ContinuumRoboticsLab), quoted, not run: Newton-Raphson CC IK, 42.7 ms
   mean per solve, 62 % success.

Usage::

    python benchmarks/bench_arc.py            # full: 10,000 targets, 300 baseline targets
    python benchmarks/bench_arc.py --quick    # smoke run
"""

from __future__ import annotations

import argparse
import time

import _common as C
import numpy as np

LENGTHS = np.array([0.1, 0.1])  # m
MAX_BEND = np.pi / 2  # rad per segment
TOL = 1e-6  # m
PUBLISHED = {
    "source": "CRVisToolkit (ContinuumRoboticsLab), Newton-Raphson CC IK (quoted from the issue; not run here)",
    "mean_solve_ms": 42.7,
    "success_rate": 0.62,
}


def make_targets(n: int, seed: int = 0):
    """The target set (module docstring): `(targets (n, 3) [m], configurations (n, 4))`."""
    rng = np.random.default_rng(seed)
    th = rng.uniform(0.0, MAX_BEND, (n, 2))
    ph = rng.uniform(0.0, 2 * np.pi, (n, 2))
    x = np.stack([th * np.cos(ph), th * np.sin(ph)], -1).reshape(n, 4)
    return np.stack([np_tip(xi) for xi in x]), x


# ---- NumPy kinematics (the baseline's, and the independent check of the targets) -------


def np_arc(ux, uy, L):
    k = np.hypot(ux, uy)
    t = k * L
    if t < 1e-8:
        return np.eye(3), np.array([0.0, 0.0, L])
    phi = np.arctan2(-ux, uy)
    c, s = np.cos(phi), np.sin(phi)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    ry = np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])
    p = np.array([c * (1 - np.cos(t)) / k, s * (1 - np.cos(t)) / k, np.sin(t) / k])
    return rz @ ry @ rz.T, p


def np_tip(x):
    R, p = np.eye(3), np.zeros(3)
    for k in range(2):
        Rk, pk = np_arc(x[2 * k] / LENGTHS[k], x[2 * k + 1] / LENGTHS[k], LENGTHS[k])
        p = p + R @ pk
        R = R @ Rk
    return p


def _excess(x):
    return np.maximum(np.hypot(x[0::2], x[1::2]) - MAX_BEND, 0.0)


def newton_fd(target, starts, max_iter=100, h=1e-7):
    """Newton-Raphson with a forward-difference Jacobian and its pseudo-inverse."""
    best, best_err = None, np.inf
    for x0 in starts:
        x = x0.copy()
        for _ in range(max_iter):
            r = np_tip(x) - target
            if np.linalg.norm(r) <= TOL:
                break
            J = np.empty((3, 4))
            for i in range(4):
                e = np.zeros(4)
                e[i] = h
                J[:, i] = (np_tip(x + e) - np_tip(x)) / h
            x = x - np.linalg.pinv(J) @ r
        err = np.linalg.norm(np_tip(x) - target)
        if err < best_err and not np.any(_excess(x) > 1e-9):
            best, best_err = x, err
        if best_err <= TOL:
            break
    return best, best_err


def scipy_lsq(target, starts):
    from scipy.optimize import least_squares

    scale = LENGTHS.sum()
    best, best_err = None, np.inf
    for x0 in starts:
        res = least_squares(
            lambda x: np.concatenate([(np_tip(x) - target) / scale, _excess(x)]),
            x0,
            method="trf",
            xtol=1e-14,
            ftol=1e-14,
            gtol=1e-14,
            max_nfev=400,
        )
        err = np.linalg.norm(np_tip(res.x) - target)
        if err < best_err and not np.any(_excess(res.x) > 1e-7):
            best, best_err = res.x, err
        if best_err <= TOL:
            break
    return best, best_err


def run_baseline(fn, targets, starts):
    times, ok = [], []
    for t in targets:
        t0 = time.perf_counter()
        _, err = fn(t, starts)
        times.append(time.perf_counter() - t0)
        ok.append(err <= TOL)
    times = np.asarray(times)
    return {
        "num_targets": int(len(targets)),
        "mean_ms": float(times.mean() * 1e3),
        "median_ms": float(np.median(times) * 1e3),
        "success_rate": float(np.mean(ok)),
        "solves_per_s": float(len(targets) / times.sum()),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small smoke run")
    ap.add_argument("--out", default=None, help="JSON output path (default benchmarks/results/; quick: a temp dir)")
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxcontinuum import arc

    t_start = time.perf_counter()
    n = 1000 if args.quick else 10000
    n_base = 30 if args.quick else 300
    targets, _ = make_targets(n)
    starts = arc.default_starts(2)

    # 1. jaxcontinuum, batched.
    t0 = time.perf_counter()
    sol = arc.cc_inverse_kinematics(targets, LENGTHS, MAX_BEND, tol=TOL)
    first = time.perf_counter() - t0
    reps = 2 if args.quick else 3
    steady = []
    for _ in range(reps):
        t0 = time.perf_counter()
        sol = arc.cc_inverse_kinematics(targets, LENGTHS, MAX_BEND, tol=TOL)
        steady.append(time.perf_counter() - t0)
    best = min(steady)
    # Independent check of the returned configurations with the NumPy kinematics.
    check = np.array([np.linalg.norm(np_tip(x) - t) for x, t in zip(sol.x, targets)])
    jax_row = {
        "num_targets": n,
        "first_call_s": first,
        "compile_s_estimate": first - best,
        "steady_s": steady,
        "solves_per_s": n / best,
        "success_rate": float(sol.success.mean()),
        "num_failed": int((~sol.success).sum()),
        "max_error_m": float(sol.error.max()),
        "median_error_m": float(np.median(sol.error)),
        "max_error_numpy_check_m": float(check.max()),
        "max_bend_rad": float(np.hypot(sol.x[:, 0::2], sol.x[:, 1::2]).max()),
    }
    one = targets[:1]
    arc.cc_inverse_kinematics(one, LENGTHS, MAX_BEND, tol=TOL)
    lat = []
    for _ in range(5):
        t0 = time.perf_counter()
        arc.cc_inverse_kinematics(one, LENGTHS, MAX_BEND, tol=TOL)
        lat.append(time.perf_counter() - t0)
    jax_row["single_target_call_ms"] = float(np.median(lat) * 1e3)

    # 2. Baselines on the first n_base targets.
    sub = targets[:n_base]
    newton = run_baseline(newton_fd, sub, starts)
    lsq = run_baseline(scipy_lsq, sub, starts)
    jax_sub = float(sol.success[:n_base].mean())
    result = {
        "machine": C.machine_info(),
        "target_set": {
            "robot": "two CC segments of 0.1 m",
            "sampling": "per segment bend uniform in [0, pi/2] rad, direction uniform in [0, 2 pi), seed 0",
            "tolerance_m": TOL,
            "limits": "each segment bend <= pi/2 rad",
            "num_targets": n,
        },
        "jax": jax_row,
        "baseline_newton_fd": newton,
        "baseline_scipy_least_squares": lsq,
        "jax_success_on_baseline_subset": jax_sub,
        "ratios": {
            "jax_throughput_over_newton_fd": jax_row["solves_per_s"] / newton["solves_per_s"],
            "jax_throughput_over_scipy": jax_row["solves_per_s"] / lsq["solves_per_s"],
            "crvistoolkit_mean_ms_over_jax_per_solve_ms": PUBLISHED["mean_solve_ms"] / (1e3 / jax_row["solves_per_s"]),
        },
        "published_reference": PUBLISHED,
        "targets": {
            "success_ge_99_9_percent": {"value": jax_row["success_rate"], "met": jax_row["success_rate"] >= 0.999},
            "batched_ge_10000_per_s": {"value": jax_row["solves_per_s"], "met": jax_row["solves_per_s"] >= 1e4},
        },
        "total_wall_s": time.perf_counter() - t_start,
    }
    print(f"device {result['machine']['jax_device']}, load {result['machine']['load_average_at_start']}")
    print(f"targets: {n} ({result['target_set']['sampling']})")
    print(
        f"jaxcontinuum: {jax_row['solves_per_s']:.0f} solves/s batched, "
        f"success {100 * jax_row['success_rate']:.2f} %, "
        f"max error {jax_row['max_error_m']:.1e} m, compile ~{jax_row['compile_s_estimate']:.1f} s, "
        f"single-target call {jax_row['single_target_call_ms']:.1f} ms"
    )
    for name, row in (("Newton + FD Jacobian (NumPy)", newton), ("scipy least_squares", lsq)):
        print(
            f"{name}: {row['mean_ms']:.2f} ms/solve, success {100 * row['success_rate']:.1f} % "
            f"on {row['num_targets']} targets; jax throughput ratio "
            f"{jax_row['solves_per_s'] / row['solves_per_s']:.0f}x"
        )
    print(
        f"CRVisToolkit (quoted): {PUBLISHED['mean_solve_ms']} ms/solve, {100 * PUBLISHED['success_rate']:.0f} % success"
    )
    ratios = result["ratios"]
    figures = [
        C.figure(
            f"batched IK, {n} targets",
            jax_row["solves_per_s"],
            "solves/s",
            baseline="NumPy Newton with FD Jacobian",
            ratio=ratios["jax_throughput_over_newton_fd"],
            slowest=f"max error {jax_row['max_error_m']:.1e} m",
        ),
        C.figure(
            "batched IK against scipy least_squares",
            jax_row["solves_per_s"],
            "solves/s",
            baseline="scipy.optimize.least_squares",
            ratio=ratios["jax_throughput_over_scipy"],
        ),
        C.figure("success rate", jax_row["success_rate"], "fraction"),
        C.figure(
            "single-target call",
            jax_row["single_target_call_ms"],
            "ms",
            baseline="CRVisToolkit (quoted), mean",
            ratio=PUBLISHED["mean_solve_ms"] / jax_row["single_target_call_ms"],
        ),
        C.figure("compile (estimate)", jax_row["compile_s_estimate"], "s"),
    ]
    C.write_results(
        "bench_arc",
        result,
        out=args.out,
        quick=args.quick,
        figures=figures,
        argv=argv,
    )
    return result


if __name__ == "__main__":
    main()
