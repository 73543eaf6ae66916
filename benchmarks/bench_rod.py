"""Forward-solve benchmark of `jaxcontinuum` on the rao2021 tendon robot.

Measures, in one process and on the default JAX device (float64):

1. a reproducible set of "typical" cases (seed 0): tensions uniform in [0, 5] N, each
   tendon slack with probability 1/2; a third of the cases also carry a tip force of up to
   0.3 N in a uniformly random direction. Plus the hard case (4, 0, 0, 0, 2, 0) N;
2. compile time (first call minus steady-state call) of the single and batched solves;
3. single-solve latency from the straight guess (median / p90 over the cases), fraction
   converged, mean Newton iterations and load-continuation steps. "Straight guess": the
   library's default start, `robot.initial_guess(loads)`, the base wrench that balances
   the loads on the straight, undeformed robot; also from the zero wrench;
4. warm-started latency (guess = the solution of the same case with 0.98 x the tensions);
   also by Broyden's method (`jc.Broyden`, the batched default), from the same guesses;
5. batched throughput (`eqx.filter_vmap` of the default Newton solve) for several batch
   sizes, and of `jc.solve_batch` (chunks of 256, Broyden, continuation for failures);
6. the gradient of sum(tip position) with respect to every parameter of the robot
   (`eqx.filter_grad` on the `TendonRobot`, implicit function theorem through the solve);
7. the NumPy/SciPy shooting baseline (`benchmarks/scipy_baseline.py`) on the same cases,
   a central-difference "gradient" of it, and the tip agreement with its reference mode;
8. the published C++ reference (SvenLilge/tdcr-modeling, quoted, not run) and targets.

Usage::

    python benchmarks/bench_rod.py            # full run: benchmarks/results/bench_rod-<UTC>.json
    python benchmarks/bench_rod.py --quick    # smoke run (JSON to a temporary directory)
    python benchmarks/bench_rod.py --out results.json

Every timing blocks on the result (`jax.block_until_ready`). The single solve is always
called with an explicit `guess` (`robot.initial_guess(loads)`, computed outside the timed
call, unless warm started or zero), so cold and warm solves share one compiled function.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import _common as C
import numpy as np
from _common import HARD_TENSIONS, MAX_TENSION, MAX_TIP_FORCE, NUM_TENDONS

WARM_FACTOR = 0.98

# SvenLilge/tdcr-modeling's C++ Cosserat-rod model on the issue's 40 cases (quoted from
# the issue, not run here).
PUBLISHED = {
    "source": "SvenLilge/tdcr-modeling, C++ Cosserat rod model (quoted from the issue; not run here)",
    "median_solve_ms": 47.0,
    "converged_directly": 31,
    "num_cases": 40,
}
TARGETS = {
    "every_case_converges": True,
    "single_solve_ms_max": 2.0,
    "batched_solves_per_s_min": 2000.0,
    "gradient_over_solve_max": 3.0,
}

# Parameters of the baseline's central-difference gradient: (name, relative step).
FD_PARAMS = ("youngs_modulus", "poisson", "radius", "length_0", "length_1") + tuple(
    f"offset_{i}_{'xy'[k]}" for i in range(NUM_TENDONS) for k in range(2)
)
FD_REL_STEP = 1e-3

# Largest single vmapped call: larger ones deadlocked on a 2-core CPU, in jaxlib's
# parallel batched LAPACK (which runs in parallel from about 926 6x6 matrices).
MAX_VMAP = 512


# ---- JAX measurements ----------------------------------------------------------------


def summarize_solves(per_case) -> dict:
    times = [c["time_ms"] / 1e3 for c in per_case]
    out = C.stats_ms(times)
    out.update(
        {
            "num_cases": len(per_case),
            "num_converged": int(sum(c["converged"] for c in per_case)),
            "fraction_converged": float(np.mean([c["converged"] for c in per_case])),
            "mean_newton_iterations": float(np.mean([c["num_steps"] for c in per_case])),
            "mean_continuation_steps": float(np.mean([c["num_continuation_steps"] for c in per_case])),
            "max_newton_iterations": int(max(c["num_steps"] for c in per_case)),
            "cases_needing_continuation": int(sum(c["num_continuation_steps"] > 0 for c in per_case)),
        }
    )
    return out


def bench_warm(robot, cases, reps):
    """Single solves warm-started from the solution of the same case at 0.98 x tensions."""
    import jaxcontinuum as jc

    per_case = []
    for case in cases:
        near = dict(case, tensions=WARM_FACTOR * case["tensions"])
        near_loads = C.rod_loads(near)
        prev = C.block(jc.solve(robot, near_loads, guess=robot.initial_guess(near_loads)))
        loads = C.rod_loads(case)
        times = []
        for _ in range(reps):
            sol, dt = C.timed(lambda: jc.solve(robot, loads, guess=prev.value))
            times.append(dt)
        per_case.append(
            {
                "time_ms": float(np.median(times) * 1e3),
                "converged": bool(sol.converged),
                "num_steps": int(sol.num_steps),
                "num_continuation_steps": int(sol.num_continuation_steps),
                "guess_converged": bool(prev.converged),
            }
        )
    return per_case


def _calls_for(first_exec_s: float, quick: bool) -> int:
    """Timed calls after the first execution: a few for small batches, none (the first
    execution is then the one timed call) for slow ones or in quick mode."""
    if quick or first_exec_s >= 20.0:
        return 0
    return 5 if first_exec_s < 2.0 else 3


def _batch_row(size, times, sols, compile_s, lower_compile_s, chunk):
    steady = float(np.median(times))
    conv = np.concatenate([np.atleast_1d(np.asarray(s.converged)) for s in sols])[:size]
    steps = np.concatenate([np.atleast_1d(np.asarray(s.num_steps)) for s in sols])[:size]
    cont = np.concatenate([np.atleast_1d(np.asarray(s.num_continuation_steps)) for s in sols])[:size]
    return {
        "batch_size": size,
        "skipped": False,
        "vmap_size": chunk,
        "num_calls_per_batch": -(-size // chunk),
        "calls_timed": len(times),
        "time_per_call_s": steady,
        "solves_per_s": size / steady,
        "time_per_solve_ms": 1e3 * steady / size,
        "compile_s": compile_s,
        "lower_and_compile_s": lower_compile_s,
        "fraction_converged": float(conv.mean()),
        # Under vmap the while loops run until the slowest element of the call is done:
        # every element pays for the call's max_newton_iterations, not its own.
        "mean_newton_iterations": float(steps.mean()),
        "max_newton_iterations": int(steps.max()),
        "max_continuation_steps": int(cont.max()),
        "cases_needing_continuation": int(np.sum(cont > 0)),
    }


def bench_batched(robot, pool, sizes, log, quick, max_call_s, max_vmap):
    """Throughput of `filter_jit(filter_vmap(solve))`, compiled ahead of time per size, so
    that the compile time (lower + compile + first run - steady run) needs no extra run.

    Batches larger than `max_vmap` run as consecutive calls of the largest compiled size
    <= `max_vmap` (the last call padded by repeating its last case): a single vmapped call
    larger than `MAX_VMAP` deadlocked (see there)."""
    import equinox as eqx

    import jaxcontinuum as jc

    batched = eqx.filter_jit(eqx.filter_vmap(lambda loads: jc.solve(robot, loads)))
    compiled_by_size = {}
    rows = []
    for size in sizes:
        done = [r for r in rows if not r["skipped"]]
        if done:
            # Lower bound: under vmap every element pays for the slowest one, so the cost
            # per solve only grows with the batch.
            projected = size * max(r["time_per_solve_ms"] for r in done) / 1e3
            if projected > max_call_s:
                log(
                    f"  batch {size:>6}: skipped, projected >= {projected:.0f} s per batch "
                    f"(--max-call-s {max_call_s:.0f})"
                )
                rows.append({"batch_size": size, "skipped": True, "projected_call_s_lower_bound": projected})
                continue
        cases = pool[:size]
        if size <= max_vmap:
            loads = C.stack_loads(cases)
            t0 = time.perf_counter()
            compiled = batched.lower(loads).compile()
            lower_compile = time.perf_counter() - t0
            compiled_by_size[size] = compiled
            sol, first_exec = C.timed(compiled, loads)
            calls = _calls_for(first_exec, quick)
            times = [first_exec] if calls == 0 else [C.timed(compiled, loads)[1] for _ in range(calls)]
            compile_s = lower_compile + first_exec - float(np.median(times))
            row = _batch_row(size, times, [sol], compile_s, lower_compile, size)
        else:
            usable = [k for k in compiled_by_size if k <= max_vmap]
            chunk = max(usable) if usable else max_vmap
            lower_compile = 0.0
            if chunk not in compiled_by_size:
                t0 = time.perf_counter()
                compiled_by_size[chunk] = batched.lower(C.stack_loads(pool[:chunk])).compile()
                lower_compile = time.perf_counter() - t0
            compiled = compiled_by_size[chunk]
            chunks = []
            for i in range(0, size, chunk):
                part = cases[i : i + chunk]
                chunks.append(C.stack_loads(part + [part[-1]] * (chunk - len(part))))
            t0 = time.perf_counter()
            sols = [C.timed(compiled, c)[0] for c in chunks]
            total = time.perf_counter() - t0
            row = _batch_row(size, [total], sols, lower_compile, lower_compile, chunk)
        log(
            f"  batch {size:>6}: {row['solves_per_s']:9.1f} solves/s "
            f"({row['time_per_call_s']:.3f} s per batch, {row['num_calls_per_batch']} call(s) of "
            f"{row['vmap_size']}, {row['calls_timed']} timed), compile {row['compile_s']:.1f} s, "
            f"converged {row['fraction_converged']:.3f}, Newton its mean "
            f"{row['mean_newton_iterations']:.1f} / max {row['max_newton_iterations']}"
        )
        rows.append(row)
    return rows


def bench_solve_batch(robot, pool, sizes, log, calls=5):
    """Throughput of `jc.solve_batch`, the library's batched entry point: chunks of 256
    (one compiled shape), a direct pass by Broyden's method (`solver="auto"` for a model
    without a Jacobian hook) and re-solves of its failures (from the tendon-only shape,
    then by load continuation; on a CPU one at a time in the matrix form: other
    programs), one chunk at a time (`workers=1`) and with the default number of chunks
    at once (`jc.cpu_workers()`, one per CPU core), alternating in this process. A first call on
    the largest batch compiles the direct pass and the re-solves it reaches (timed as
    the compile, minus its solving time at the steady rate)."""
    import jaxcontinuum as jc

    rows = []
    first_size = max(sizes)
    loads = C.stack_loads(pool[:first_size])
    t0 = time.perf_counter()
    C.block(jc.solve_batch(robot, loads, workers=1))
    first = time.perf_counter() - t0
    counts = sorted({1, jc.cpu_workers()})
    compiled = {jc.compiled_chunk_size(first_size, 256, 1)}
    for size in sizes:
        loads = C.stack_loads(pool[:size])
        for workers in counts:
            shape = jc.compiled_chunk_size(size, 256, workers)
            if shape not in compiled:
                # A batch of at most `workers` chunks is split into smaller ones: another
                # compiled shape, compiled here, outside the timed calls.
                C.block(jc.solve_batch(robot, loads, workers=workers))
                compiled.add(shape)
        # The median of a few calls, alternating the worker counts: a shared machine's
        # speed moves by tens of per cent within minutes.
        times = {workers: [] for workers in counts}
        sols = {}
        for _ in range(calls):
            for workers in counts:
                t0 = time.perf_counter()
                sols[workers] = jc.solve_batch(robot, loads, workers=workers)
                times[workers].append(time.perf_counter() - t0)
        for workers in counts:
            dt = float(np.median(times[workers]))
            sol = sols[workers]
            steps = np.asarray(sol.num_steps)
            cont = np.asarray(sol.num_continuation_steps)
            row = {
                "batch_size": size,
                "workers": workers,
                "solver": "auto (Broyden for rao2021)",
                "time_s": dt,
                "calls_s": times[workers],
                "solves_per_s": size / dt,
                "time_per_solve_ms": 1e3 * dt / size,
                "fraction_converged": float(np.mean(sol.converged)),
                "mean_iterations": float(steps.mean()),
                "max_iterations": int(steps.max()),
                "cases_needing_continuation": int(np.sum(cont > 0)),
            }
            if size == first_size and workers == 1:
                row["first_call_s"] = first
                row["compile_s"] = first - dt
            log(
                f"  solve_batch {size:>6}, workers {workers}: {row['solves_per_s']:8.1f} solves/s "
                f"({dt:.2f} s), converged {row['fraction_converged']:.4f}, iterations mean "
                f"{row['mean_iterations']:.2f} / max {row['max_iterations']}, "
                f"{row['cases_needing_continuation']} continued"
            )
            rows.append(row)
    return rows


def _largest_batch_again(model, pool, rows):
    """`solve_batch` of `bench_solve_batch`'s largest batch, with as many chunks at once
    as there, for `model`: its programs compile in a first call, outside the timed one.
    Returns `(row of the reference, seconds, solution)`."""
    import jaxcontinuum as jc

    ref = max(rows, key=lambda row: (row["batch_size"], row["workers"]))
    loads = C.stack_loads(pool[: ref["batch_size"]])
    C.block(jc.solve_batch(model, loads, workers=ref["workers"]))
    t0 = time.perf_counter()
    sol = jc.solve_batch(model, loads, workers=ref["workers"])
    return ref, time.perf_counter() - t0, sol


def bench_matrix_form(robot, pool, rows, log):
    """The largest batch of `bench_solve_batch` again, one core per chunk as there, with
    the rod's matrix-form vector field (`vector_field="matrix"`, the form of single
    solves) instead of the component form `solve_batch` takes by default: the ratio of
    the two."""
    import dataclasses

    ref, dt, sol = _largest_batch_again(dataclasses.replace(robot, vector_field="matrix"), pool, rows)
    size, workers = ref["batch_size"], ref["workers"]
    row = {
        "batch_size": size,
        "workers": workers,
        "vector_field": "matrix",
        "time_s": dt,
        "solves_per_s": size / dt,
        "fraction_converged": float(np.mean(sol.converged)),
        "component_form_solves_per_s": ref["solves_per_s"],
        "speedup_of_component_form": ref["solves_per_s"] / (size / dt),
    }
    log(
        f"  solve_batch {size:>6}, workers {workers}, matrix form: {row['solves_per_s']:8.1f} solves/s "
        f"({dt:.2f} s); the component form {row['speedup_of_component_form']:.2f}x that"
    )
    return row


def bench_without_start_resolve(robot, pool, rows, log):
    """The largest batch of `bench_solve_batch` again with the re-solve from the model's
    start actuation switched off (the rod's `continuation_start` hook, the tendon-only
    shape, hidden from `solve_batch`), so that the direct pass's failures go straight to
    the load continuation from the unloaded robot, as before that re-solve existed: the
    ratio of the two."""
    from jaxcontinuum import _batch

    supplies = _batch.supplies
    _batch.supplies = lambda model, hook: hook != "continuation_start" and supplies(model, hook)
    try:
        ref, dt, sol = _largest_batch_again(robot, pool, rows)
    finally:
        _batch.supplies = supplies
    size, workers = ref["batch_size"], ref["workers"]
    row = {
        "batch_size": size,
        "workers": workers,
        "resolve_from_start": False,
        "time_s": dt,
        "solves_per_s": size / dt,
        "fraction_converged": float(np.mean(sol.converged)),
        "cases_needing_continuation": int(np.sum(np.asarray(sol.num_continuation_steps) > 0)),
        "with_resolve_solves_per_s": ref["solves_per_s"],
        "speedup_of_resolve_from_start": ref["solves_per_s"] / (size / dt),
    }
    log(
        f"  solve_batch {size:>6}, workers {workers}, no re-solve from the start: "
        f"{row['solves_per_s']:8.1f} solves/s ({dt:.2f} s, {row['cases_needing_continuation']} "
        f"continued); with it {row['speedup_of_resolve_from_start']:.2f}x that"
    )
    return row


def gradient_by_solve_kind(solves, gradient_ms) -> dict:
    """Median solve and gradient times, and their ratio, for each of `solve_kinds` (the
    gradient of an exact-guess solve still needs the Jacobian at the solution and a
    reverse pass)."""
    out = {}
    for kind, idx in C.solve_kinds(solves).items():
        solve_ms = float(np.median([solves[i]["time_ms"] for i in idx]))
        grad_ms = float(np.median([gradient_ms[i] for i in idx]))
        out[kind] = {
            "num_cases": len(idx),
            "median_solve_ms": solve_ms,
            "median_gradient_ms": grad_ms,
            "ratio": grad_ms / solve_ms,
        }
    return out


def jax_grad_in_baseline_params(g, robot) -> np.ndarray:
    """Map the JAX gradient (per segment E, G, radius, length, offsets) onto the baseline's
    parameters `FD_PARAMS` (one E with G = E / (2 (1 + nu)), one nu, one radius, the two
    lengths, the tendons' xy offsets shared by both segments), by the chain rule."""
    segs, gsegs = robot.segments, g.segments
    E = float(segs[0].youngs_modulus)
    nu = E / (2.0 * float(segs[0].shear_modulus)) - 1.0
    dE = sum(float(gs.youngs_modulus) + float(gs.shear_modulus) / (2.0 * (1.0 + nu)) for gs in gsegs)
    dnu = sum(float(gs.shear_modulus) * (-E / (2.0 * (1.0 + nu) ** 2)) for gs in gsegs)
    dr = sum(float(gs.outer_radius) for gs in gsegs)
    dlen = [float(gs.length) for gs in gsegs]
    doff = sum(np.asarray(gs.routing.offsets_)[:, :2] for gs in gsegs)
    return np.concatenate([[dE, dnu, dr], dlen, doff.ravel()])


# ---- baseline ------------------------------------------------------------------------


def bench_baseline(cases, log):
    sb = C.baseline_module("scipy_baseline")
    spec = sb.rao2021_spec()
    sb.solve(spec, np.array(HARD_TENSIONS) * 0.5)  # warm-up (imports, caches)
    per_case = []
    for case in cases:
        t0 = time.perf_counter()
        out = sb.solve(spec, case["tensions"], tip_force=case["tip_force"], tip_moment=case["tip_moment"])
        dt = time.perf_counter() - t0
        per_case.append(
            {
                "time_ms": 1e3 * dt,
                "success": bool(out["success"]),
                "nfev": int(out["nfev"]),
                "tip_position": np.asarray(out["tip_position"]),
                "base_strains": np.asarray(out["base_strains"]),
            }
        )
    return per_case


def _fd_spec(sb, theta):
    spec = sb.rao2021_spec()
    spec.youngs_modulus = theta[0]
    spec.poisson = theta[1]
    spec.radius = theta[2]
    spec.lengths = [theta[3], theta[4]]
    off = np.zeros((NUM_TENDONS, 3))
    off[:, :2] = np.asarray(theta[5:]).reshape(NUM_TENDONS, 2)
    spec.offsets = off
    return spec


def bench_fd_gradient(cases):
    """Central differences of sum(tip) over `FD_PARAMS`, each perturbed solve warm-started
    from the unperturbed one; step `FD_REL_STEP` x the parameter (x the pitch radius for
    offsets)."""
    sb = C.baseline_module("scipy_baseline")
    spec = sb.rao2021_spec()
    theta0 = np.concatenate(
        [
            [spec.youngs_modulus, spec.poisson, spec.radius],
            spec.lengths,
            np.asarray(spec.offsets)[:, :2].ravel(),
        ]
    )
    pitch = float(np.max(np.linalg.norm(spec.offsets, axis=1)))
    steps = np.where(np.arange(theta0.size) >= 5, FD_REL_STEP * pitch, FD_REL_STEP * np.abs(theta0))
    rows = []
    for case in cases:
        kw = dict(tip_force=case["tip_force"], tip_moment=case["tip_moment"])
        t0 = time.perf_counter()
        base = sb.solve(_fd_spec(sb, theta0), case["tensions"], **kw)
        grad = np.zeros(theta0.size)
        ok = [base["success"]]
        for k in range(theta0.size):
            vals = []
            for sign in (1.0, -1.0):
                th = theta0.copy()
                th[k] += sign * steps[k]
                out = sb.solve(_fd_spec(sb, th), case["tensions"], guess=base["base_strains"], **kw)
                ok.append(out["success"])
                vals.append(float(np.sum(out["tip_position"])))
            grad[k] = (vals[0] - vals[1]) / (2.0 * steps[k])
        rows.append(
            {
                "time_ms": 1e3 * (time.perf_counter() - t0),
                "gradient": grad,
                "num_solves": len(ok),
                "num_success": int(sum(ok)),
            }
        )
    return rows


def tip_agreement(cases, labels, jax_tips):
    """Baseline in reference mode (DOP853, tight tolerances) against the JAX tips, with the
    reference's own whole-robot force balance error (it omits, by design, the kink force of
    tendons passing a segment boundary; see scipy_baseline's docstring)."""
    sb = C.baseline_module("scipy_baseline")
    spec = sb.rao2021_spec()
    offsets = np.asarray(spec.offsets, float)
    rows = []
    for case, label, tip in zip(cases, labels, jax_tips):
        out = sb.solve(
            spec,
            case["tensions"],
            tip_force=case["tip_force"],
            tip_moment=case["tip_moment"],
            reference=True,
        )
        x = out["base_strains"]
        t = x[:3] + np.cross(x[3:], offsets)
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        rows.append(
            {
                "case": label,
                "has_tip_force": bool(np.any(np.asarray(case["tip_force"]) != 0)),
                "reference_success": bool(out["success"]),
                "distance_um": 1e6 * float(np.linalg.norm(out["tip_position"] - tip)),
                "reference_base_balance_N": C.base_balance_error(case, np.asarray(out["base_force"]), t),
            }
        )
    return rows


def _max_or_none(xs):
    xs = [x for x in xs if x is not None and np.isfinite(x)]
    return max(xs) if xs else None


# ---- report --------------------------------------------------------------------------


def _fmt(x, spec=".2f"):
    return "n/a" if x is None else format(x, spec)


def _slowest(per_case, key="time_ms"):
    i = int(np.argmax([c[key] for c in per_case]))
    return f"case {i}: {per_case[i][key]:.2f} ms"


def figures(r) -> list[dict]:
    """The headline figures of a run, for `RESULTS.md`."""
    s, b, g = r["single"], r["baseline"], r["gradient"]
    base_ms = b.get("median_ms")
    out = [
        C.figure(
            "single solve, median",
            s["median_ms"],
            "ms",
            baseline="SciPy shooting baseline (median)",
            ratio=None if base_ms is None else base_ms / s["median_ms"],
            slowest=_slowest(s["per_case"]),
        ),
        C.figure("single solve, converged", s["fraction_converged"], "fraction"),
        C.figure("warm-started solve, median", r["warm"]["median_ms"], "ms", slowest=_slowest(r["warm"]["per_case"])),
        C.figure(
            "single solve, median, against the published C++",
            s["median_ms"],
            "ms",
            baseline=f"tdcr-modeling C++, quoted median {PUBLISHED['median_solve_ms']:g} ms (another machine)",
            ratio=1.0 / r["published_reference"]["jax_median_over_published"],
        ),
    ]
    rows = [row for row in r["batched"] if not row["skipped"]]
    rows += r["solve_batch"] if isinstance(r["solve_batch"], list) else []
    if rows:
        best = max(rows, key=lambda row: row["solves_per_s"])
        how = f"batch {best['batch_size']}"
        how += f", {best['workers']} workers (solve_batch)" if "workers" in best else ""
        out.append(
            C.figure(
                f"batched throughput, best ({how})",
                best["solves_per_s"],
                "solves/s",
                baseline="SciPy shooting baseline, one at a time",
                ratio=None if base_ms is None else best["solves_per_s"] * base_ms / 1e3,
            )
        )
    if g.get("ok"):
        fd = b.get("fd_gradient")
        out.append(
            C.figure(
                f"gradient ({g['num_parameters']} parameters), median",
                g["median_ms"],
                "ms",
                baseline="SciPy central differences" if fd else None,
                ratio=fd["ratio_to_jax_gradient"] if fd else None,
                slowest=f"{g['max_ms']:.2f} ms",
            )
        )
        out.append(C.figure("gradient / single solve", g["ratio_to_single_solve"], "x"))
    out.append(C.figure("compile, single solve", r["compile"]["single_s"], "s"))
    a = r["agreement"]
    if a.get("reference_max_um_no_tip_force") is not None:
        out.append(
            C.figure(
                "tips against the SciPy reference mode, no tip force, max", a["reference_max_um_no_tip_force"], "um"
            )
        )
    return out


def print_report(r):
    s, w, b, g = r["single"], r["warm"], r["baseline"], r["gradient"]
    h = r["hard_case"]
    rows = [
        (
            "device",
            r["machine"]["jax_device"] + f" ({r['machine']['cpu_count']} CPUs), load avg "
            f"{_fmt((r['machine']['load_average_at_start'] or [None])[0])} at start, "
            f"{_fmt((r['machine'].get('load_average_at_end') or [None])[0])} at end",
        ),
        ("cases", f"{s['num_cases']} typical (seed {r['config']['seed']}) + hard {HARD_TENSIONS}"),
        ("compile: single solve", f"{_fmt(r['compile']['single_s'], '.1f')} s"),
        (
            f"compile: batched solve (batch {r['compile']['batched_reference_size']})",
            f"{_fmt(r['compile']['batched_s'], '.1f')} s",
        ),
        ("compile: gradient", f"{_fmt(r['compile']['gradient_s'], '.1f')} s"),
        ("single solve median / p90", f"{_fmt(s['median_ms'])} / {_fmt(s['p90_ms'])} ms"),
        ("single solve converged", f"{s['num_converged']}/{s['num_cases']}"),
        (
            "mean Newton its / continuation steps",
            f"{s['mean_newton_iterations']:.2f} / {s['mean_continuation_steps']:.2f}",
        ),
        (
            "zero-guess solve median, converged, its",
            f"{_fmt(r['single_zero_guess']['median_ms'])} ms, {r['single_zero_guess']['num_converged']}/"
            f"{r['single_zero_guess']['num_cases']}, {r['single_zero_guess']['mean_newton_iterations']:.2f}",
        ),
        ("warm start median / p90", f"{_fmt(w['median_ms'])} / {_fmt(w['p90_ms'])} ms"),
        (
            "warm start converged, mean Newton its",
            f"{w['num_converged']}/{w['num_cases']}, {w['mean_newton_iterations']:.2f}",
        ),
        (
            "hard case: time, converged, its, cont.",
            f"{h['jax']['time_ms']:.2f} ms, {h['jax']['converged']}, {h['jax']['num_steps']}, "
            f"{h['jax']['num_continuation_steps']}",
        ),
    ]
    for row in r["batched"]:
        if row["skipped"]:
            rows.append(
                (
                    f"batched {row['batch_size']:>5}",
                    f"skipped (projected >= {row['projected_call_s_lower_bound']:.0f} s per batch)",
                )
            )
            continue
        how = (
            "" if row["num_calls_per_batch"] == 1 else (f" ({row['num_calls_per_batch']} calls of {row['vmap_size']})")
        )
        rows.append(
            (
                f"batched {row['batch_size']:>5}{how}",
                f"{row['solves_per_s']:.1f} solves/s, {row['time_per_solve_ms']:.2f} ms/solve, "
                f"conv {row['fraction_converged']:.3f}, Newton its mean {row['mean_newton_iterations']:.1f}"
                f" / max {row['max_newton_iterations']}, {row['cases_needing_continuation']} continued",
            )
        )
    sb = r.get("single_broyden", {})
    if "median_ms" in sb:
        rows.append(
            (
                "single solve, Broyden: median / p90",
                f"{_fmt(sb['median_ms'])} / {_fmt(sb['p90_ms'])} ms, converged "
                f"{sb['num_converged']}/{sb['num_cases']}, its {sb['mean_newton_iterations']:.2f}, "
                f"hard case {sb['hard_case']['time_ms']:.2f} ms",
            )
        )
    for row in r.get("solve_batch") if isinstance(r.get("solve_batch"), list) else []:
        rows.append(
            (
                f"solve_batch {row['batch_size']:>5}, workers {row.get('workers', 1)}",
                f"{row['solves_per_s']:.1f} solves/s, conv {row['fraction_converged']:.4f}, its mean "
                f"{row['mean_iterations']:.2f}, {row['cases_needing_continuation']} continued"
                + (f", compile {row['compile_s']:.1f} s" if "compile_s" in row else ""),
            )
        )
    mf = r.get("solve_batch_matrix_form")
    if isinstance(mf, dict) and "solves_per_s" in mf:
        rows.append(
            (
                f"solve_batch {mf['batch_size']:>5}, workers {mf['workers']}, matrix form",
                f"{mf['solves_per_s']:.1f} solves/s: the component form is "
                f"{mf['speedup_of_component_form']:.2f}x faster",
            )
        )
    ns = r.get("solve_batch_without_start_resolve")
    if isinstance(ns, dict) and "solves_per_s" in ns:
        rows.append(
            (
                f"solve_batch {ns['batch_size']:>5}, workers {ns['workers']}, no start re-solve",
                f"{ns['solves_per_s']:.1f} solves/s ({ns['cases_needing_continuation']} continued): "
                f"the re-solve from the start is {ns['speedup_of_resolve_from_start']:.2f}x faster",
            )
        )
    if g.get("ok"):
        rows.append(
            (
                f"gradient median ({g['num_parameters']} params)",
                f"{_fmt(g['median_ms'])} ms = {g['ratio_to_single_solve']:.2f} x solve",
            )
        )
        for kind, row in g.get("by_solve_kind", {}).items():
            rows.append(
                (
                    f"  gradient, solves {kind.replace('_', ' ')} ({row['num_cases']})",
                    f"{_fmt(row['median_gradient_ms'])} ms against {_fmt(row['median_solve_ms'])} ms: "
                    f"{row['ratio']:.2f} x",
                )
            )
    else:
        rows.append(("gradient", f"FAILED: {g.get('error', 'non-finite')}"))
    rows += [
        ("baseline (scipy) median", f"{_fmt(b['median_ms'], '.1f')} ms, converged {b['num_success']}/{b['num_cases']}"),
        ("baseline / jax single solve", f"{_fmt(b['ratio_to_jax_single'], '.1f')} x"),
        ("baseline hard case", f"{h['baseline']['time_ms']:.1f} ms, success {h['baseline']['success']}"),
    ]
    fd = b.get("fd_gradient")
    if fd:
        rows.append(
            (
                f"baseline FD gradient ({len(FD_PARAMS)} params)",
                f"{fd['median_ms']:.0f} ms = {_fmt(fd['ratio_to_jax_gradient'], '.1f')} x jax gradient, "
                f"rel. diff {_fmt(fd['max_relative_difference_to_jax'], '.1e')}, "
                f"{fd['num_success']}/{fd['num_solves']} solves success",
            )
        )
        rows.append(("  FD parameters", "E, nu, backbone radius, 2 segment lengths, 12 xy tendon offsets"))
    a = r["agreement"]
    rows += [
        (
            f"tip agreement vs reference ({a['num_reference_cases']} cases)",
            f"max {_fmt(a['reference_max_um_no_tip_force'], '.3f')} um without tip force, "
            f"{_fmt(a['reference_max_um_tip_force'], '.1f')} um with ({a.get('num_reference_cases_tip_force', 0)} cases)",
        ),
        (
            "  whole-robot force balance error",
            f"jax max {_fmt(a.get('jax_max_base_balance_N'), '.1e')} N, reference max "
            f"{_fmt(a.get('reference_max_base_balance_N'), '.1e')} N (omits boundary kink forces)",
        ),
        (
            f"tip agreement vs baseline ({a['num_baseline_cases']} cases)",
            f"max {_fmt(a.get('baseline_max_um_no_tip_force'), '.3f')} um without tip force, "
            f"{_fmt(a['baseline_max_um'], '.1f')} um overall",
        ),
        (
            "published C++ (tdcr-modeling)",
            f"{PUBLISHED['median_solve_ms']:.0f} ms median, {PUBLISHED['converged_directly']}/"
            f"{PUBLISHED['num_cases']} converged directly (quoted, not run)",
        ),
    ]
    width = max(len(k) for k, _ in rows)
    print("\n" + "=" * (width + 50))
    for k, v in rows:
        print(f"{k:<{width}}  {v}")
    print("-" * (width + 50))
    for name, t in r["targets"].items():
        print(f"target {name:<{width - 7}}  {'met' if t['met'] else 'NOT met'}  ({t['detail']})")
    print("=" * (width + 50))


# ---- main ----------------------------------------------------------------------------


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="smoke run: fewer cases, reps, sizes")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="JSON output path (default benchmarks/results/bench_rod-<UTC>.json; quick: a temp dir)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the typical cases")
    p.add_argument("--cases", type=int, default=None, help="number of typical cases (40; quick 8)")
    p.add_argument("--reps", type=int, default=None, help="timed repeats per single case (3; quick 1)")
    p.add_argument(
        "--batch-sizes",
        type=int,
        nargs="+",
        default=None,
        help="batch sizes (1 10 100 1000 10000; quick 10: one vmapped compilation)",
    )
    p.add_argument(
        "--max-call-s",
        type=float,
        default=None,
        help="skip batch sizes projected to take longer per call (400; quick 60)",
    )
    p.add_argument(
        "--max-vmap",
        type=int,
        default=MAX_VMAP,
        help=f"largest single vmapped call; larger batches are chunked ({MAX_VMAP})",
    )
    p.add_argument("--no-baseline", action="store_true", help="skip the SciPy baseline")
    p.add_argument("--quiet", action="store_true", help="print only the final table")
    return p.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxcontinuum as jc

    quick = args.quick
    n_cases = args.cases or (8 if quick else 40)
    reps = args.reps or (1 if quick else 3)
    # Quick: one batch size, so one vmapped compilation (each size is its own program);
    # the full run keeps every size.
    sizes = args.batch_sizes or ([10] if quick else [1, 10, 100, 1000, 10000])
    n_grad = 2 if quick else n_cases
    n_fd = 0 if quick else 3
    n_ref = 2 if quick else None  # None: every converged case
    log = lambda m: C.log(m, args.quiet)  # noqa: E731
    wall0 = time.perf_counter()

    # The issue's cases are the first 40 of seed 0; quick mode uses the first few of them.
    cases = C.make_cases(40 if n_cases <= 40 else n_cases, args.seed)[:n_cases]
    hard = C.hard_case()
    robot = jc.presets.rao2021()
    result = {
        "benchmark": "bench_rod",
        "machine": C.machine_info(),
        "config": {
            "quick": quick,
            "robot": "jaxcontinuum.presets.rao2021()",
            "seed": args.seed,
            "num_cases": n_cases,
            "reps_per_case": reps,
            "batch_sizes": sizes,
            "batch_pool": f"blocks of 100 typical cases, block k drawn with seed [{args.seed + 1}, k]",
            "case_distribution": (
                f"tensions uniform in [0, {MAX_TENSION}] N, each tendon slack with probability "
                f"1/2; round(n/3) cases with a tip force uniform in [0, {MAX_TIP_FORCE}] N in magnitude, "
                "uniform direction"
            ),
            "hard_case_tensions": list(HARD_TENSIONS),
            "warm_start": f"guess = solution of the same case with {WARM_FACTOR} x tensions",
            "gradient": "eqx.filter_grad of sum(tip_position) w.r.t. the TendonRobot (all inexact arrays)",
            "single_solve_call": "jc.solve(robot, loads, guess=g), g = robot.initial_guess(loads) computed "
            "outside the timed call (the library's default start: the base wrench "
            "balancing the loads on the straight, undeformed robot); also g = 0",
        },
        "cases": cases,
    }
    log(
        f"bench_rod: {n_cases} cases, device {result['machine']['jax_device']}, "
        f"load average {result['machine']['load_average_at_start']}"
    )

    # 2-3. Single solves.
    log("single solves (cold: the library's default guess, then the zero wrench)...")
    all_cases = cases + [hard]
    single = C.measure_single(
        robot, all_cases, C.default_guesses(robot, all_cases), reps, log, "default guess (trace + compile + run)"
    )
    per_case, hard_jax = single["per_case"][:-1], single["per_case"][-1]
    result["single"] = {**summarize_solves(per_case), "per_case": per_case}
    zero = C.measure_single(robot, all_cases, C.zero_guesses(robot, all_cases), reps, log, "zero guess")
    result["single_zero_guess"] = {
        **summarize_solves(zero["per_case"][:-1]),
        "hard_case": zero["per_case"][-1],
        "note": "guess = zeros (base wrench of the straight, unloaded rod)",
    }
    log(f"  median {result['single']['median_ms']:.2f} ms, converged {result['single']['num_converged']}/{n_cases}")
    if quick:
        result["single_broyden"] = {"skipped": "quick mode (one more compilation)"}
    else:
        from jaxcontinuum._solve import batch_solver

        log("single solves by Broyden's method (default guess)...")
        broyden = C.measure_single(
            robot,
            all_cases,
            C.default_guesses(robot, all_cases),
            reps,
            log,
            "Broyden (trace + compile + run)",
            solver=batch_solver("broyden"),
        )
        result["single_broyden"] = {
            **summarize_solves(broyden["per_case"][:-1]),
            "hard_case": broyden["per_case"][-1],
            "compile_s": broyden["compile_s"],
            "max_tip_difference_to_newton_m": float(
                max(
                    np.max(np.abs(a["tip_position"] - b["tip_position"]))
                    for a, b in zip(broyden["per_case"], single["per_case"])
                )
            ),
            "note": "jc.solve(..., solver=batch_solver('broyden')): jc.Broyden(atol=1e-12, refresh=None, "
            "initial_jacobian='forward_difference'), the batched default",
        }
        sb = result["single_broyden"]
        log(
            f"  median {sb['median_ms']:.2f} ms, p90 {sb['p90_ms']:.2f} ms, converged "
            f"{sb['num_converged']}/{n_cases}, tips within {sb['max_tip_difference_to_newton_m']:.1e} m of Newton's"
        )

    # 4. Warm start.
    log("warm-started single solves...")
    warm = bench_warm(robot, cases, reps)
    result["warm"] = {**summarize_solves(warm), "per_case": warm}
    log(f"  median {result['warm']['median_ms']:.2f} ms")

    # 5. Batched.
    log("batched solves...")
    pool = C.batch_pool(max(sizes), args.seed + 1)
    max_call_s = args.max_call_s or (60.0 if quick else 400.0)
    result["config"]["max_call_s"] = max_call_s
    result["config"]["max_vmap"] = args.max_vmap
    result["batched"] = bench_batched(robot, pool, sizes, log, quick, max_call_s, args.max_vmap)
    if quick:
        result["solve_batch"] = {"skipped": "quick mode (two more compilations)"}
    else:
        log("jc.solve_batch (chunks of 256, Broyden direct pass, re-solves of its failures)...")
        sb_sizes = [n for n in (256, 1000, 10000) if n <= len(pool)] or [len(pool)]
        result["solve_batch"] = bench_solve_batch(robot, pool, sb_sizes, log)
        result["solve_batch_matrix_form"] = bench_matrix_form(robot, pool, result["solve_batch"], log)
        result["solve_batch_without_start_resolve"] = bench_without_start_resolve(
            robot, pool, result["solve_batch"], log
        )

    # 6. Gradient.
    log("gradient w.r.t. all robot parameters...")
    grad_info, grads = C.measure_gradient(robot, cases[:n_grad], reps, log)
    if grad_info.get("ok"):
        grad_info["ratio_to_single_solve"] = grad_info["median_ms"] / float(
            np.median([c["time_ms"] for c in per_case[:n_grad]])
        )
        grad_info["by_solve_kind"] = gradient_by_solve_kind(per_case[:n_grad], grad_info["per_case_ms"])
    result["gradient"] = grad_info

    # 7. Baseline.
    base = {"num_cases": 0, "num_success": 0, "median_ms": None, "ratio_to_jax_single": None}
    agreement = {
        "num_reference_cases": 0,
        "reference_max_um": None,
        "reference_max_um_no_tip_force": None,
        "reference_max_um_tip_force": None,
        "num_baseline_cases": 0,
        "baseline_max_um": None,
    }
    hard_base = {"time_ms": float("nan"), "success": None}
    if not args.no_baseline:
        log("SciPy baseline...")
        bl = bench_baseline(cases + [hard], log)
        bl_cases, hard_base = bl[:-1], bl[-1]
        base = {
            "mode": "scipy_baseline.solve(spec, tensions, tip_force, tip_moment) (RK45 rtol 1e-6, "
            "LM with FD Jacobian), straight guess",
            "num_cases": len(bl_cases),
            "num_success": int(sum(c["success"] for c in bl_cases)),
            "fraction_success": float(np.mean([c["success"] for c in bl_cases])),
            **C.stats_ms([c["time_ms"] / 1e3 for c in bl_cases]),
            "mean_nfev": float(np.mean([c["nfev"] for c in bl_cases])),
            "per_case": bl_cases,
        }
        base["ratio_to_jax_single"] = base["median_ms"] / result["single"]["median_ms"]
        both = [i for i, c in enumerate(bl_cases) if c["success"] and per_case[i]["converged"]]
        d_bl = [1e6 * float(np.linalg.norm(bl_cases[i]["tip_position"] - per_case[i]["tip_position"])) for i in both]
        no_force = [d for i, d in zip(both, d_bl) if not np.any(cases[i]["tip_force"] != 0)]
        agreement.update(
            {
                "num_baseline_cases": len(both),
                "baseline_max_um": max(d_bl) if d_bl else None,
                "baseline_median_um": float(np.median(d_bl)) if d_bl else None,
                "baseline_max_um_no_tip_force": _max_or_none(no_force),
            }
        )
        if n_fd and grads is not None:
            log("baseline central-difference gradient...")
            fd = bench_fd_gradient(cases[:n_fd])
            jax_g = [jax_grad_in_baseline_params(g, robot) for g in grads[:n_fd]]
            rel = [float(np.linalg.norm(f["gradient"] - j) / np.linalg.norm(j)) for f, j in zip(fd, jax_g)]
            base["fd_gradient"] = {
                "parameters": list(FD_PARAMS),
                "relative_step": FD_REL_STEP,
                "note": "central differences of sum(tip) over E, nu (G = E / (2 (1 + nu))), backbone "
                "radius, the two segment lengths and the 12 xy tendon offsets; perturbed solves "
                "warm-started from the unperturbed one; compared with the JAX gradient mapped "
                "onto these parameters by the chain rule",
                "num_cases": len(fd),
                "median_ms": float(np.median([f["time_ms"] for f in fd])),
                "num_solves": int(sum(f["num_solves"] for f in fd)),
                "num_success": int(sum(f["num_success"] for f in fd)),
                "ratio_to_jax_gradient": float(np.median([f["time_ms"] for f in fd]))
                / float(np.median(grad_info["per_case_ms"][:n_fd])),
                "relative_difference_to_jax": rel,
                "max_relative_difference_to_jax": max(rel),
                "gradients": [f["gradient"] for f in fd],
                "jax_gradients": jax_g,
            }
        log("tip agreement with the reference baseline...")
        conv_idx = [i for i, c in enumerate(per_case) if c["converged"]]
        ref_idx = conv_idx if n_ref is None else conv_idx[: n_ref - 1]
        labels = ref_idx + (["hard"] if hard_jax["converged"] else [])
        ref_cases = [cases[i] for i in ref_idx] + ([hard] if hard_jax["converged"] else [])
        ref_tips = [per_case[i]["tip_position"] for i in ref_idx] + (
            [hard_jax["tip_position"]] if hard_jax["converged"] else []
        )
        ref_rows = [r for r in tip_agreement(ref_cases, labels, ref_tips) if r["reference_success"]]
        agreement.update(
            {
                "num_reference_cases": len(ref_rows),
                "reference": ref_rows,
                "reference_max_um": _max_or_none([r["distance_um"] for r in ref_rows]),
                "reference_max_um_no_tip_force": _max_or_none(
                    [r["distance_um"] for r in ref_rows if not r["has_tip_force"]]
                ),
                "reference_max_um_tip_force": _max_or_none([r["distance_um"] for r in ref_rows if r["has_tip_force"]]),
                "num_reference_cases_tip_force": int(sum(r["has_tip_force"] for r in ref_rows)),
                "reference_max_base_balance_N": _max_or_none([r["reference_base_balance_N"] for r in ref_rows]),
                "jax_max_base_balance_N": _max_or_none([c["base_balance_N"] for c in per_case]),
                "note": "the reference omits the kink force of tendons that pass the segment "
                "boundary (scipy_baseline docstring); its whole-robot force balance is off "
                "by that force, which is largest when a tip force is combined with tendons "
                "of both segments; compare reference_max_base_balance_N with "
                "jax_max_base_balance_N",
            }
        )
    result["baseline"] = base
    result["agreement"] = agreement
    result["hard_case"] = {"tensions": list(HARD_TENSIONS), "jax": hard_jax, "baseline": hard_base}

    ran = [row for row in result["batched"] if not row["skipped"]]
    direct = [row for row in ran if row["num_calls_per_batch"] == 1] or ran
    ref_b = next((row for row in direct if row["batch_size"] == 100), direct[-1])
    result["compile"] = {
        "single_s": single["compile_s"],
        "batched_s": ref_b["compile_s"],
        "batched_reference_size": ref_b["batch_size"],
        "batched_per_size_s": {row["batch_size"]: row["compile_s"] for row in direct},
        "gradient_s": grad_info.get("compile_s"),
    }

    # 8. Published reference and targets.
    s = result["single"]
    all_conv = s["num_converged"] == s["num_cases"] and bool(hard_jax["converged"])
    # Throughput is judged on batches of at least 256 of the typical mix (batches of 1 and
    # 10 measure latency: one case without a tip force solves at its guess); a quick run
    # has none, and falls back to what it ran.
    rows = ran + (result["solve_batch"] if isinstance(result["solve_batch"], list) else [])
    best = max([row for row in rows if row["batch_size"] >= 256] or rows, key=lambda row: row["solves_per_s"])
    ratio = grad_info.get("ratio_to_single_solve")
    result["published_reference"] = {
        **PUBLISHED,
        "jax_median_over_published": s["median_ms"] / PUBLISHED["median_solve_ms"],
        "jax_converged": s["num_converged"],
    }
    result["targets"] = {
        "every_case_converges": {
            "met": all_conv,
            "detail": f"{s['num_converged']}/{s['num_cases']} typical + hard case "
            f"{'converged' if hard_jax['converged'] else 'FAILED'}",
        },
        "single_solve_le_2ms": {
            "met": s["median_ms"] <= TARGETS["single_solve_ms_max"],
            "detail": f"median {s['median_ms']:.2f} ms vs {TARGETS['single_solve_ms_max']} ms",
        },
        "batched_ge_2000_per_s": {
            "met": best["solves_per_s"] >= TARGETS["batched_solves_per_s_min"],
            "detail": f"best {best['solves_per_s']:.1f} solves/s at batch {best['batch_size']}"
            + (f" ({best['workers']} workers)" if "workers" in best else "")
            + f" vs {TARGETS['batched_solves_per_s_min']:.0f}",
        },
        "gradient_le_3x_solve": {
            "met": ratio is not None and ratio <= TARGETS["gradient_over_solve_max"],
            "detail": (
                "gradient failed" if ratio is None else f"{ratio:.2f} x vs {TARGETS['gradient_over_solve_max']} x"
            ),
        },
    }
    result["total_wall_s"] = time.perf_counter() - wall0

    # Drop the bulky solution vectors from the JSON, keep the tips.
    for c in result["baseline"].get("per_case", []):
        c.pop("base_strains", None)
    if isinstance(hard_base, dict):
        hard_base.pop("base_strains", None)

    print_report(result)
    C.write_results(
        "bench_rod",
        result,
        out=args.out,
        quick=quick,
        figures=figures(result),
        argv=argv,
    )
    print(f"({result['total_wall_s']:.0f} s)")
    return result


if __name__ == "__main__":
    main()
