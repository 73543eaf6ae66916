"""Time to the first result, per preset: a fresh Python process's first `jc.solve`, first
gradient through one and first `jc.solve_batch`, each split into compilation (XLA's
backend compile, or reading it from the persistent cache, summed over the threads of a
batch), the run (the same call's second time) and the rest (tracing, lowering, exporting
or deserialising, Python).

Each preset runs in three fresh processes, one after another:

- `off`: the caches off (the library's default);
- `fill`: `jc.enable_cache(DIR)` on an empty directory (what a first run with the
  caches on pays: exporting and storing beside compiling);
- `cached`: the same directory again (a second process: the target is <= 1 s each).

The actuation is the first of the command line's reproducible samples of the preset
(`workspace`'s, seed 0); the gradient is of the tip's x coordinate with respect to every
inexact leaf of the actuation; the batch is `--batch` samples. Suite-independent: the
processes run with the default XLA flags unless `XLA_FLAGS` is set.

    python benchmarks/bench_latency.py                     # every preset, batch 256
    python benchmarks/bench_latency.py --presets rao2021   # one
    python benchmarks/bench_latency.py --quick             # smoke: minir2, batch 8

Writes JSON to benchmarks/results/bench_latency-<UTC>.json (or --out; quick: a temp dir).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import _common as C

MODES = ("off", "fill", "cached")
TARGETS = {"off": {"solve": 3.0, "grad": 6.0, "batch": 10.0}, "cached": {"solve": 1.0, "grad": 1.0, "batch": 1.0}}


def child(preset: str, mode: str, cache: str | None, batch: int) -> dict:
    """One fresh process's first solve, gradient and batched solve (run by `main` as
    `bench_latency.py --child ...`); returns the timings as a dict."""
    t_start = time.perf_counter()
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import jax.tree_util as jtu

    jax.config.update("jax_enable_x64", True)
    import jaxcontinuum as jc
    from jaxcontinuum.cli._adapters import ADAPTERS

    import_s = time.perf_counter() - t_start
    compile_s = [0.0]

    def listener(event, seconds, **_):
        if event in ("/jax/core/compile/backend_compile_duration", "/jax/compilation_cache/cache_retrieval_time_sec"):
            compile_s[0] += seconds

    jax.monitoring.register_event_duration_secs_listener(listener)
    if mode != "off":
        jc.enable_cache(cache)
    adapter = ADAPTERS[preset]
    model = adapter.build()
    cases = adapter.sample(model, batch, 0)
    phis = adapter.actuation(model, cases)
    phi = jtu.tree_map(lambda x: x[0], phis)

    def first_and_second(fn):
        c0, t0 = compile_s[0], time.perf_counter()
        jax.block_until_ready(fn())
        first = time.perf_counter() - t0
        compiled = compile_s[0] - c0
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        run = time.perf_counter() - t0
        return {"first_s": first, "compile_s": compiled, "run_s": run, "other_s": max(0.0, first - compiled - run)}

    def tip_x(p):
        return adapter.tip_position(jc.solve(model, p).outputs)[0]

    out = {"preset": preset, "mode": mode, "import_s": import_s}
    out["solve"] = first_and_second(lambda: jc.solve(model, phi))
    out["grad"] = first_and_second(lambda: eqx.filter_grad(tip_x)(phi))
    out["batch"] = first_and_second(lambda: jc.solve_batch(model, phis))
    sol = jc.solve(model, phi)
    out["converged"] = bool(sol.converged)
    out["tip"] = [float(x) for x in jnp.asarray(adapter.tip_position(sol.outputs))]
    out["total_s"] = time.perf_counter() - t_start
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="smoke run: minir2, batch 8")
    p.add_argument("--presets", nargs="*", default=None, help="presets (default: every preset; quick: minir2)")
    p.add_argument("--batch", type=int, default=None, help="batch size of the first solve_batch (256; quick 8)")
    p.add_argument("--out", default=None, help="JSON output path (default benchmarks/results/; quick: a temp dir)")
    p.add_argument("--child", nargs=3, metavar=("PRESET", "MODE", "CACHE"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    batch = args.batch or (8 if args.quick else 256)
    if args.child:
        preset, mode, cache = args.child
        print("RESULT " + json.dumps(child(preset, mode, cache, batch)), flush=True)
        return
    from jaxcontinuum.presets import PRESETS

    presets = args.presets or (["minir2"] if args.quick else list(PRESETS))
    log = lambda m: print(m, flush=True)  # noqa: E731
    load_start = C.load_average()
    runs = []
    for preset in presets:
        with tempfile.TemporaryDirectory() as cache:
            for mode in MODES:
                cmd = [sys.executable, __file__, "--batch", str(batch), "--child", preset, mode, cache]
                proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ))
                lines = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")]
                if proc.returncode != 0 or not lines:
                    raise SystemExit(f"{preset} ({mode}) failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")
                run = json.loads(lines[-1][len("RESULT ") :])
                runs.append(run)
                log(
                    f"{preset:14s} {mode:6s} import {run['import_s']:.1f} s; "
                    + "; ".join(
                        f"{k} {run[k]['first_s']:.2f} s (compile {run[k]['compile_s']:.2f}, "
                        f"run {run[k]['run_s']:.3f}, other {run[k]['other_s']:.2f})"
                        for k in ("solve", "grad", "batch")
                    )
                )
        tips = [r["tip"] for r in runs if r["preset"] == preset]
        if any(t != tips[0] for t in tips):
            raise SystemExit(f"{preset}: the three processes' tips differ: {tips}")
    result = {
        "machine": C.machine_info(),
        "config": {"presets": presets, "batch": batch, "quick": args.quick, "xla_flags": os.environ.get("XLA_FLAGS")},
        "runs": runs,
        "targets_s": TARGETS,
        "load_start": load_start,
        "load_end": C.load_average(),
    }
    figures = []
    for mode in ("off", "cached"):
        for kind in ("solve", "grad", "batch"):
            values = [(r[kind]["first_s"], r["preset"]) for r in runs if r["mode"] == mode]
            worst, name = max(values)
            figures.append(
                C.figure(
                    f"first {kind}, caches {'off' if mode == 'off' else 'on (second process)'}, slowest preset",
                    worst,
                    "s",
                    baseline=f"target {TARGETS[mode][kind]} s",
                    ratio=TARGETS[mode][kind] / worst,
                    slowest=name,
                )
            )
    C.write_results("bench_latency", result, out=args.out, quick=args.quick, figures=figures, argv=argv)


if __name__ == "__main__":
    main()
