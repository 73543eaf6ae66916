"""What the benchmarks share: the rao2021 case sets, timing helpers, the machine and
version record, and the one JSON schema every run writes (read by `results_table.py`).

A run's JSON holds, beside the benchmark's own keys: `benchmark`, `schema`, `date` (UTC),
`command`, `quick`, `machine` (CPU model, cores, memory, JAX device), `versions` (python,
the numerical stack, jaxcontinuum and the git commit) and `figures`, the headline numbers
that `RESULTS.md` tabulates (`figure`). A full run writes
`benchmarks/results/<bench>-<UTC date-time>.json`; a `--quick` run writes to the system's
temporary directory unless `--out` says otherwise, so smoke runs leave the record alone.
"""

from __future__ import annotations

import datetime
import importlib
import importlib.metadata
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS_DIR = HERE / "results"
REFERENCE_DIR = RESULTS_DIR / "reference"
SCHEMA = 1
PACKAGES = ("jax", "jaxlib", "equinox", "diffrax", "optimistix", "lineax", "numpy", "scipy", "jaxcontinuum")

# ---- rao2021 case sets -----------------------------------------------------------------

NUM_TENDONS = 6
MAX_TENSION = 5.0  # N
MAX_TIP_FORCE = 0.3  # N
HARD_TENSIONS = (4.0, 0.0, 0.0, 0.0, 2.0, 0.0)


def make_cases(n: int, seed) -> list[dict]:
    """`n` typical rao2021 cases, reproducible for a given `seed`: tensions uniform in
    [0, 5] N, each tendon slack with probability 1/2; round(n/3) cases also carry a tip
    force uniform in [0, 0.3] N in magnitude, uniform in direction."""
    rng = np.random.default_rng(seed)
    tensions = rng.uniform(0.0, MAX_TENSION, size=(n, NUM_TENDONS))
    slack = rng.random((n, NUM_TENDONS)) < 0.5
    tensions = np.where(slack, 0.0, tensions)
    forces = np.zeros((n, 3))
    with_force = rng.permutation(n)[: int(round(n / 3))]
    direction = rng.normal(size=(len(with_force), 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    magnitude = rng.uniform(0.0, MAX_TIP_FORCE, size=len(with_force))
    forces[with_force] = magnitude[:, None] * direction
    return [{"tensions": tensions[i], "tip_force": forces[i], "tip_moment": np.zeros(3)} for i in range(n)]


def batch_pool(n: int, seed: int, block: int = 100) -> list[dict]:
    """Cases for batched solves: blocks of `block` typical cases, block k drawn with seed
    `[seed, k]`, so that the first B cases do not depend on `n`."""
    pool = []
    for k in range(-(-n // block)):
        pool += make_cases(block, [seed, k])
    return pool[:n]


def hard_case() -> dict:
    """Two tendons of different segments pulling: a strongly bent S-shape."""
    return {"tensions": np.array(HARD_TENSIONS), "tip_force": np.zeros(3), "tip_moment": np.zeros(3)}


def rod_loads(case):
    """`jc.RodLoads` of one case."""
    import jax.numpy as jnp

    import jaxcontinuum as jc

    return jc.RodLoads(jnp.asarray(case["tensions"]), jnp.asarray(case["tip_force"]), jnp.asarray(case["tip_moment"]))


def stack_loads(cases):
    """`jc.RodLoads` of a batch of cases, the batch as the leading axis."""
    import jax.numpy as jnp

    import jaxcontinuum as jc

    return jc.RodLoads(
        jnp.asarray(np.stack([c["tensions"] for c in cases])),
        jnp.asarray(np.stack([c["tip_force"] for c in cases])),
        jnp.asarray(np.stack([c["tip_moment"] for c in cases])),
    )


def default_guesses(robot, cases):
    """The library's default start for each case, `robot.initial_guess(loads)` (what
    `jc.solve` uses when no `guess` is given), computed outside the timed calls."""
    import jax

    return [jax.block_until_ready(robot.initial_guess(rod_loads(c))) for c in cases]


def zero_guesses(robot, cases):
    """The zero base wrench: the straight, unloaded rod's internal force and moment."""
    import jax.numpy as jnp

    return [jnp.zeros_like(robot.initial_guess(rod_loads(c))) for c in cases]


def base_balance_error(case, base_force, tangents) -> float:
    """|n(0) - (F_tip - sum_i tau_i t_i(0))| [N]: the force balance of the whole robot
    (backbone + tendons), which every exact equilibrium satisfies."""
    tau = np.asarray(case["tensions"])
    expected = np.asarray(case["tip_force"]) - (tau[:, None] * tangents).sum(0)
    return float(np.linalg.norm(base_force - expected))


# ---- timing ----------------------------------------------------------------------------


def block(x):
    import jax

    return jax.block_until_ready(x)


def timed(fn, *args):
    """`(fn(*args), seconds)`, blocking on the result."""
    import jax

    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return out, time.perf_counter() - t0


def stats_ms(times_s) -> dict:
    """Median, 90th percentile, min and max of `times_s` in milliseconds."""
    t = np.asarray(times_s, float) * 1e3
    if t.size == 0:
        return {"median_ms": None, "p90_ms": None, "min_ms": None, "max_ms": None}
    return {
        "median_ms": float(np.median(t)),
        "p90_ms": float(np.percentile(t, 90)),
        "min_ms": float(t.min()),
        "max_ms": float(t.max()),
    }


def log(msg, quiet=False):
    if not quiet:
        print(msg, flush=True)


def load_average():
    try:
        return list(os.getloadavg())
    except OSError:
        return None


# ---- shared rod measurements -----------------------------------------------------------


def measure_single(robot, cases, guesses, reps, log, label, solver=None):
    """Single solves (`jc.solve`) from the given guesses: compile time (first call minus
    steady state, meaningful for the first use of the compiled function only), latency
    and convergence per case. `solver`: `jc.solve`'s (None: its default Newton)."""
    import jaxcontinuum as jc

    def solve(loads, guess):
        return jc.solve(robot, loads, guess=guess, solver=solver)

    all_loads = [rod_loads(c) for c in cases]
    _, first = timed(solve, all_loads[0], guesses[0])
    log(f"  {label}: first call: {first:.2f} s")
    per_case = []
    for case, loads, guess in zip(cases, all_loads, guesses):
        times = []
        for _ in range(reps):
            sol, dt = timed(solve, loads, guess)
            times.append(dt)
        out = sol.outputs
        per_case.append(
            {
                "time_ms": float(np.median(times) * 1e3),
                "converged": bool(sol.converged),
                "num_steps": int(sol.num_steps),
                "num_continuation_steps": int(sol.num_continuation_steps),
                "residual": float(sol.residual),
                "tip_position": np.asarray(out.tip_position),
                "base_balance_N": base_balance_error(
                    case, np.asarray(out.base_force), np.asarray(out.base_tendon_tangents)
                ),
            }
        )
    steady0 = [timed(solve, all_loads[0], guesses[0])[1] for _ in range(max(reps, 3))]
    compile_s = first - float(np.median(steady0))
    return {"compile_s": compile_s, "first_call_s": first, "per_case": per_case}


def param_count(tree) -> int:
    import equinox as eqx
    import jax

    return int(sum(x.size for x in jax.tree_util.tree_leaves(eqx.filter(tree, eqx.is_inexact_array))))


def measure_gradient(robot, cases, reps, log):
    """d sum(tip) / d(every inexact array of the robot) by `eqx.filter_grad` through
    `jc.solve` (implicit function theorem): `(info, gradients)`, gradients None on failure."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import jaxcontinuum as jc

    @eqx.filter_jit
    @eqx.filter_grad
    def grad_fn(r, loads, guess):
        return jnp.sum(jc.solve(r, loads, guess=guess).outputs.tip_position)

    all_loads = [rod_loads(c) for c in cases]
    guesses = default_guesses(robot, cases)
    info = {"num_parameters": param_count(robot)}
    try:
        _, first = timed(grad_fn, robot, all_loads[0], guesses[0])
    except Exception as e:  # noqa: BLE001 - reported, not hidden
        msg = f"{type(e).__name__}: {str(e).strip().splitlines()[0] if str(e).strip() else ''}"
        log(f"  gradient FAILED: {msg}")
        info.update({"ok": False, "error": msg})
        return info, None
    log(f"  gradient, first call (trace + compile + run): {first:.1f} s")
    times, grads, finite = [], [], True
    for loads, guess in zip(all_loads, guesses):
        ts = []
        for _ in range(reps):
            g, dt = timed(grad_fn, robot, loads, guess)
            ts.append(dt)
        times.append(float(np.median(ts)))
        leaves = [np.asarray(x) for x in jax.tree_util.tree_leaves(eqx.filter(g, eqx.is_inexact_array))]
        finite = finite and all(np.all(np.isfinite(x)) for x in leaves)
        grads.append(g)
    steady0 = [timed(grad_fn, robot, all_loads[0], guesses[0])[1] for _ in range(max(reps, 3))]
    info.update(
        {
            "ok": bool(finite),
            "all_finite": bool(finite),
            "compile_s": first - float(np.median(steady0)),
            "first_call_s": first,
            "num_cases": len(cases),
            **stats_ms(times),
            "per_case_ms": [1e3 * t for t in times],
        }
    )
    return info, grads


def solve_kinds(solves) -> dict:
    """`{kind: case indices}`: "iterated" (the solve took Newton steps) and "exact_guess"
    (the default guess already met the tolerance); kinds without a case are left out."""
    kinds = {
        "iterated": [i for i, c in enumerate(solves) if c["num_steps"] > 0],
        "exact_guess": [i for i, c in enumerate(solves) if c["num_steps"] == 0],
    }
    return {kind: idx for kind, idx in kinds.items() if idx}


def part_functions() -> dict:
    """The parts of a one-pass gradient, each a compiled function of `(robot, v, loads)`:
    one joint evaluation of residual and outputs (one integration); the forward-mode
    `dw/dv` and `dp/dv` (6 tangents); one reverse pass through the joint evaluation
    w.r.t. every parameter (the adjoint's cotangent `lambda` set to ones)."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    def joint(r, v, loads):
        w, out = r.residual_and_outputs(v, loads)
        return w, out.tip_position

    def adjoint_objective(r, v, loads):
        w, p = joint(r, v, loads)  # one integration
        return jnp.sum(p) - jnp.sum(w)

    return {
        "joint_evaluation": eqx.filter_jit(joint),
        "forward_mode_J_and_P": eqx.filter_jit(lambda r, v, loads: jax.jacfwd(lambda v: joint(r, v, loads))(v)),
        "reverse_pass": eqx.filter_jit(eqx.filter_grad(adjoint_objective)),
    }


def relative_difference(a, b) -> float:
    """Largest absolute difference of two pytrees' inexact leaves over `b`'s largest entry."""
    import equinox as eqx
    import jax

    la = jax.tree_util.tree_leaves(eqx.filter(a, eqx.is_inexact_array))
    lb = jax.tree_util.tree_leaves(eqx.filter(b, eqx.is_inexact_array))
    scale = max(float(np.max(np.abs(np.asarray(y)))) for y in lb if np.size(y))
    diffs = [float(np.max(np.abs(np.asarray(x) - np.asarray(y)))) for x, y in zip(la, lb) if np.size(y)]
    return max(diffs) / scale


def gradient_leaves(g) -> list:
    """A gradient pytree's inexact leaves as nested lists (for a reference JSON)."""
    import equinox as eqx
    import jax

    return [np.asarray(x).tolist() for x in jax.tree_util.tree_leaves(eqx.filter(g, eqx.is_inexact_array))]


def leaves_relative_difference(a: list, b: list) -> float:
    """`relative_difference` of two lists of arrays (e.g. `gradient_leaves` and a reference's)."""
    la, lb = [np.asarray(x, float) for x in a], [np.asarray(y, float) for y in b]
    if len(la) != len(lb) or any(x.shape != y.shape for x, y in zip(la, lb)):
        raise ValueError(f"gradient leaves differ in structure: {[x.shape for x in la]} vs {[y.shape for y in lb]}")
    scale = max(float(np.max(np.abs(y))) for y in lb if y.size)
    return max(float(np.max(np.abs(x - y))) for x, y in zip(la, lb) if y.size) / scale


# ---- baselines -------------------------------------------------------------------------


def baseline_module(name: str):
    """One of the NumPy/SciPy baselines beside this file (`scipy_baseline`,
    `dong2025_baseline`, `takobot_baseline`, `snake_scipy_baseline`), imported by name."""
    if str(HERE) not in sys.path:
        sys.path.insert(0, str(HERE))
    return importlib.import_module(name)


# ---- the record ------------------------------------------------------------------------


def versions() -> dict:
    """Python, the numerical stack, jaxcontinuum, and the git commit of this checkout
    (`git_dirty`: uncommitted changes to the library's tracked files, `jaxcontinuum/`)."""
    out = {"python": sys.version.split()[0]}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    out["git_commit"] = out["git_dirty"] = None
    try:
        git = ["git", "-C", str(HERE.parent)]
        out["git_commit"] = subprocess.run(
            [*git, "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        out["git_dirty"] = bool(
            subprocess.run(
                [*git, "status", "--porcelain", "--untracked-files=no", "--", "jaxcontinuum"],
                capture_output=True,
                text=True,
                check=True,
            ).stdout.strip()
        )
    except (OSError, subprocess.CalledProcessError):
        pass
    return out


def _cpu_model():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _memory_bytes():
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return None


def machine_info() -> dict:
    """The machine the run measured: CPU model, cores, memory, load, the JAX device."""
    import jax

    dev = jax.devices()[0]
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "memory_bytes": _memory_bytes(),
        "python": sys.version.split()[0],
        "load_average_at_start": load_average(),
        "jax_backend": jax.default_backend(),
        "jax_device": str(dev),
        "jax_device_kind": getattr(dev, "device_kind", None),
        "x64": bool(jax.config.jax_enable_x64),
        "xla_flags": os.environ.get("XLA_FLAGS"),
    }


def jsonable(x):
    """`x` with NumPy scalars and arrays as Python numbers and lists, non-finite as None."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if hasattr(x, "shape") and hasattr(x, "dtype"):  # a JAX array
        return jsonable(np.asarray(x))
    return x


def figure(name, value, unit, *, baseline=None, ratio=None, slowest=None) -> dict:
    """One headline figure of a run: `ratio` is the baseline's value over this one's where
    larger is better for this code (times), or as stated in `baseline`; `slowest` names
    the slowest case and its value."""
    return {"name": name, "value": value, "unit": unit, "baseline": baseline, "ratio": ratio, "slowest": slowest}


def utc_now() -> datetime.datetime:
    return datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0)


def output_path(bench: str, out, quick: bool, now: datetime.datetime | None = None) -> Path:
    """Where a run writes: `out` if given; a quick run elsewhere the temporary directory;
    a full run `benchmarks/results/<bench>-<UTC date-time>.json`."""
    if out is not None:
        return Path(out)
    stamp = (now or utc_now()).strftime("%Y%m%dT%H%M%SZ")
    folder = Path(tempfile.gettempdir()) / "jaxcontinuum-bench" if quick else RESULTS_DIR
    return folder / f"{bench}-{stamp}.json"


def write_results(bench: str, result: dict, *, out=None, quick: bool, figures=(), argv=None) -> Path:
    """Writes `result` with the record's common keys (see the module docstring) and
    returns the path. `result["machine"]` (from `machine_info`) is kept and completed;
    `argv` is the argument list the benchmark's `main` was given (None: the command line's)."""
    now = utc_now()
    machine = dict(result.get("machine") or machine_info())
    machine.setdefault("load_average_at_end", load_average())
    record = {
        "benchmark": bench,
        "schema": SCHEMA,
        "date": now.isoformat().replace("+00:00", "Z"),
        "command": shlex.join([sys.executable, *(sys.argv if argv is None else [sys.argv[0], *argv])]),
        "quick": bool(quick),
        "machine": machine,
        "versions": versions(),
        "figures": list(figures),
    }
    record.update({k: v for k, v in result.items() if k not in record})
    path = output_path(bench, out, quick, now)
    path.parent.mkdir(parents=True, exist_ok=True)
    from jaxcontinuum._files import write_atomic  # never half-written

    write_atomic(path, json.dumps(jsonable(record), indent=1) + "\n")
    print(f"wrote {path}")
    return path


def load_reference(name: str) -> dict | None:
    """The committed reference `benchmarks/results/reference/<name>.json`, or None."""
    path = REFERENCE_DIR / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None
