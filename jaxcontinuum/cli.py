"""The `jaxcontinuum` command line: solve load cases, sample workspaces, list presets.

Every command works in float64 and SI units (m, N, N m); plots are in mm. Input is
validated in full before anything is compiled or solved, so a bad file fails in a second
with every problem listed, not after a minute of compilation; outputs are written to a
temporary file in the target directory and renamed into place, so a file at the output
path is always complete.

Exit status: 0 on success (including solves that did not converge: they are reported per
case), 2 for invalid arguments, input or output paths (or a failed write), 130 if
interrupted.
"""

import argparse
import json
import os
import sys
import tempfile
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path

import equinox as eqx
import jax
import jax.tree_util as jtu
import numpy as np

from . import __version__, _export_cache, presets
from ._bigsweep import _Sharded
from ._equilibrium import solve
from ._sweep import _check_workers, compiled_chunk_size, host_arrays, iter_solve, solve_batch
from .io import load_robot

_PROG = "jaxcontinuum"
_MAX_ERRORS = 20  # problems listed per invalid input file


class _UsageError(Exception):
    """Bad arguments, input or output path: reported on stderr, exit status 2."""


# ---- helpers -------------------------------------------------------------------------


def _robot(name: str):
    """`(robot, preset, label)` for a preset name or a robot file (.toml / .json)."""
    if name in presets.PRESETS:
        preset = presets.PRESETS[name]
        return preset.build(), preset, name
    path = Path(name)
    if path.suffix.lower() in (".toml", ".json"):
        if not path.is_file():
            raise _UsageError(f"robot file {name!r} does not exist.")
        try:
            robot, kind = load_robot(path)
        except ValueError as e:
            raise _UsageError(str(e)) from None
        if kind not in presets.PRESETS:
            raise _UsageError(
                f"{name!r}: kind = {kind!r} is not a preset; known: {', '.join(sorted(presets.PRESETS))}."
            )
        return robot, presets.PRESETS[kind], path.name
    raise _UsageError(
        f"Unknown preset {name!r}; known presets: {', '.join(sorted(presets.PRESETS))} "
        "(or give a robot file, .toml or .json)."
    )


def _format_seconds(seconds: float) -> str:
    if not np.isfinite(seconds):
        return "--"
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    minutes, seconds = divmod(seconds, 60)
    if minutes < 60:
        return f"{minutes} min {seconds:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


def _json_array(x) -> list:
    """A nested list of floats, with `null` for non-finite entries: strict JSON has no
    NaN or Infinity, and a failed solve may leave some (e.g. an infinite residual)."""
    x = np.asarray(x)
    if x.dtype == bool:
        return x.tolist()  # true / false, not 1.0 / 0.0
    x = x.astype(float)
    obj = x.astype(object)
    obj[~np.isfinite(x)] = None
    return obj.tolist()


def _json_float(x):
    x = float(x)
    return x if np.isfinite(x) else None


class _AtomicFile:
    """A file written in full or not at all: a temporary file next to `path`, renamed
    onto it on success and deleted on failure.

    The temporary file is created on entry, so an unwritable path fails *before* the
    (long) computation of what goes in it.
    """

    def __init__(self, path, mode: str = "w"):
        self.path = Path(path)
        self.mode = mode
        self.file = None

    def __enter__(self):
        path = self.path
        if path.is_dir():
            raise _UsageError(f"cannot write {str(path)!r}: it is a directory.")
        parent = path.parent
        if not parent.is_dir():
            raise _UsageError(f"cannot write {str(path)!r}: directory {str(parent)!r} does not exist.")
        try:
            fd, self._tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
        except OSError as e:
            raise _UsageError(f"cannot write {str(path)!r}: {e.strerror}.") from None
        self.file = os.fdopen(fd, self.mode)
        return self.file

    def __exit__(self, exc_type, exc, tb):
        try:
            if exc_type is None:
                try:
                    self.file.flush()
                    os.fsync(self.file.fileno())
                    self.file.close()
                    # mkstemp makes the file 0600; give it the permissions of a plain open().
                    umask = os.umask(0)
                    os.umask(umask)
                    os.chmod(self._tmp, 0o666 & ~umask)
                    os.replace(self._tmp, self.path)
                except OSError as e:
                    raise _UsageError(f"cannot write {str(self.path)!r}: {e.strerror}.") from None
        finally:
            self.file.close()
            if os.path.exists(self._tmp):
                os.unlink(self._tmp)
        return False


class _Progress:
    """Prints `done/total`, rate and ETA, one line per chunk.

    The first chunk includes the compilation (a minute or so), so once a second chunk is
    done the rate is measured from the end of the first, or the ETA would be far too long.
    """

    def __init__(self, total: int, stream=None):
        self.total = total
        self.stream = sys.stdout if stream is None else stream
        self.start = time.perf_counter()
        self.first = None  # (time, done) at the end of the first chunk

    def __call__(self, done: int, total: int | None = None):
        now = time.perf_counter()
        total = self.total if total is None else total
        if self.first is None:
            # No rate or ETA yet: they would be compilation time, not solving time.
            self.first = (now, done)
            rate = "compiled + solved"
            eta = 0.0 if done >= total else float("nan")
        else:
            t1, d1 = self.first
            speed = (done - d1) / max(now - t1, 1e-9)
            rate = f"{speed:8.1f} solves/s"
            eta = (total - done) / speed
        width = len(str(total))
        print(
            f"  {done:>{width}}/{total} ({100.0 * done / total:5.1f}%)  {rate}  "
            f"elapsed {_format_seconds(now - self.start)}  ETA {_format_seconds(eta)}",
            file=self.stream,
            flush=True,
        )


# ---- solve ---------------------------------------------------------------------------


def _vector(case, key, length, index, errors, what):
    """`case[key]` as a float64 vector of `length`, or `None` after appending errors."""
    where = f"cases[{index}].{key}"
    value = case[key]
    if not isinstance(value, list):
        errors.append(f"{where} must be a list of {length} numbers {what}; got {type(value).__name__}.")
        return None
    if len(value) != length:
        errors.append(f"{where} has {len(value)} entries; expected {length} {what}.")
        return None
    bad = [j for j, x in enumerate(value) if isinstance(x, bool) or not isinstance(x, (int, float))]
    if bad:
        errors.append(f"{where}[{bad[0]}] = {json.dumps(value[bad[0]])} is not a number.")
        return None
    out = np.asarray(value, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(out))
    if bad.size:
        errors.append(f"{where}[{bad[0]}] = {out[bad[0]]} is not finite.")
        return None
    return out


def _read_cases(path, robot, preset, label):
    """The cases of a CASES.json file as `(count, {key: (count, size) float64 array})`,
    checked against the preset's case keys; every problem is listed at once."""
    try:
        text = Path(path).read_text()
    except OSError as e:
        raise _UsageError(f"cannot read {str(path)!r}: {e.strerror}.") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise _UsageError(f"{str(path)!r} is not valid JSON: {e}.") from None
    if not isinstance(doc, dict) or "cases" not in doc:
        raise _UsageError(f'{str(path)!r} must hold a JSON object {{"cases": [...]}}.')
    cases = doc["cases"]
    if not isinstance(cases, list):
        raise _UsageError(f'{str(path)!r}: "cases" must be a list, got {type(cases).__name__}.')

    keys = {k.name: k for k in preset.case_keys}
    names = ", ".join(keys)
    columns = {name: [] for name in keys}
    errors = []
    for i, case in enumerate(cases):
        if not isinstance(case, dict):
            errors.append(f"cases[{i}] must be an object with keys among {names}.")
            continue
        # A misspelt key ("tip_forces") would otherwise silently mean "no tip force".
        unknown = sorted(set(case) - set(keys))
        if unknown:
            errors.append(
                f"cases[{i}] has unknown key(s) {', '.join(map(repr, unknown))}; allowed: {names}."
            )
        for name, key in keys.items():
            size = key.length(robot)
            what = f"({key.help}) [{key.unit}]"
            if name not in case:
                if key.default is None:
                    errors.append(f"cases[{i}] is missing {name!r}: {size} value(s) {what}.")
                    columns[name].append(None)
                else:
                    columns[name].append(np.full(size, key.default, dtype=np.float64))
                continue
            if key.scalar:
                value = case[name]
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
                    errors.append(f"cases[{i}].{name} = {json.dumps(value)} must be a finite number {what}.")
                    columns[name].append(None)
                    continue
                x = np.asarray([value], dtype=np.float64)
            else:
                x = _vector(case, name, size, i, errors, what)
                if x is None:
                    columns[name].append(None)
                    continue
            if key.minimum is not None and np.any(x < key.minimum):
                j = int(np.flatnonzero(x < key.minimum)[0])
                where = f"cases[{i}].{name}" + ("" if key.scalar else f"[{j}]")
                if key.minimum == 0:
                    errors.append(f"{where} = {x[j]} is negative; {name} must be >= 0 {key.unit} {what}.")
                else:
                    errors.append(f"{where} = {x[j]} is below its minimum {key.minimum:g} {key.unit} {what}.")
                columns[name].append(None)
                continue
            columns[name].append(x)

    if errors:
        shown = errors[:_MAX_ERRORS]
        if len(errors) > _MAX_ERRORS:
            shown.append(f"... and {len(errors) - _MAX_ERRORS} more.")
        raise _UsageError(f"invalid cases in {str(path)!r}:\n  " + "\n  ".join(shown))
    arrays = {}
    for name, key in keys.items():
        stacked = np.stack(columns[name]) if cases else np.zeros((0, key.length(robot)))
        arrays[name] = stacked[:, 0] if key.scalar else stacked
    return len(cases), arrays


def _actuation(robot, preset, cases, label):
    try:
        return preset.actuation(robot, cases)
    except ValueError as e:
        raise _UsageError(f"{label}: {e}") from None


def _jacobians(robot, preset, cases, values, chunk_size):
    """d tip position / d (the preset's jacobian key), `(count, 3, size)`, by the implicit
    function theorem at the solved equilibria `values` (so each solve restarts on its
    solution and only the linearisation is new)."""
    key = preset.jacobian_key
    count = values.shape[0]
    size = compiled_chunk_size(count, chunk_size)
    out = []
    for lo in range(0, count, size):
        hi = min(lo + size, count)
        idx = np.minimum(np.arange(lo, lo + size), hi - 1)  # pad with the last case
        chunk = {k: v[idx] for k, v in cases.items()}
        jac = np.asarray(_jacobian_chunk(host_arrays(robot), preset, chunk, values[idx], key))
        out.append(jac[: hi - lo])
    return np.concatenate(out)


def _jacobian_chunk(robot, preset, chunk, values, key):
    return _jacobian_chunk_jit(robot, _Static(preset), chunk, values, key)


class _Static:
    """A hashable wrapper so a `Preset` (with its functions) is a static jit argument."""

    def __init__(self, preset):
        self.preset = preset

    def __hash__(self):
        return hash(self.preset.name)

    def __eq__(self, other):
        return isinstance(other, _Static) and other.preset is self.preset


@eqx.filter_jit
def _jacobian_chunk_jit(robot, static, chunk, values, key):
    preset = static.preset

    def one(case, value):
        def tip(x):
            phi = preset.actuation(robot, {**{k: v[None] for k, v in case.items()}, key: x[None]})
            phi = jtu.tree_map(lambda a: a[0], phi)
            # From the solved equilibrium: Newton is done in a step or two, and no load
            # continuation is compiled in (a smaller program to compile).
            sol = solve(robot, phi, guess=value, max_steps=8, max_continuation_steps=0)
            return preset.tip_position(sol.outputs)

        return jax.jacfwd(tip)(case[key])

    return jax.vmap(one)(chunk, values)


def _cmd_solve(args) -> int:
    robot, preset, label = _robot(args.robot)
    if args.jacobian and (preset.tip_position is None or preset.jacobian_key is None):
        raise _UsageError(f"{label} has no tip position to differentiate; --jacobian is not available.")
    num, cases = _read_cases(args.input, robot, preset, label)
    phi = _actuation(robot, preset, cases, label) if num else None
    start = time.perf_counter()
    with _AtomicFile(args.output) as out:
        results = []
        if num:
            size = compiled_chunk_size(num, args.chunk_size, _check_workers(args.workers))
            print(
                f"Solving {num} case(s) of {label} (batches of {size}; the first "
                "compiles, which takes a while)...",
                flush=True,
            )
            sol = solve_batch(robot, phi, chunk_size=args.chunk_size, workers=args.workers)
            report = {k: np.asarray(v) for k, v in preset.report(robot, sol.outputs).items()}
            converged = np.asarray(sol.converged)
            jac = None
            if args.jacobian:
                print("Differentiating the tip positions (implicit function theorem)...", flush=True)
                jac = _jacobians(robot, preset, cases, np.asarray(sol.value), args.chunk_size)
            for i in range(num):
                entry = {k: _json_array(v[i]) for k, v in report.items()}
                entry["converged"] = bool(converged[i])
                entry["residual"] = _json_float(sol.residual[i])
                entry["iterations"] = int(sol.num_steps[i])
                if jac is not None:
                    # A Jacobian at a point that is not an equilibrium means nothing.
                    entry["jacobian"] = _json_array(jac[i] if converged[i] else np.full_like(jac[i], np.nan))
                results.append(entry)
        json.dump({"robot": label, "results": results}, out, indent=2, allow_nan=False)
        out.write("\n")
    elapsed = time.perf_counter() - start
    if not num:
        print(f"{label}: no cases; wrote {args.output}")
        return 0
    failed = [i for i, r in enumerate(results) if not r["converged"]]
    print(
        f"{label}: {num - len(failed)}/{num} case(s) converged in "
        f"{_format_seconds(elapsed)}; wrote {args.output}"
    )
    if failed:
        listed = ", ".join(map(str, failed[:_MAX_ERRORS])) + (", ..." if len(failed) > _MAX_ERRORS else "")
        print(
            f"{_PROG} solve: warning: {len(failed)} case(s) did not converge (cases {listed}); "
            'they are in the results with "converged": false.',
            file=sys.stderr,
        )
    return 0


# ---- workspace -----------------------------------------------------------------------


def _cmd_workspace(args) -> int:
    from .plot import draw_workspace  # matplotlib only for this command

    robot, preset, label = _robot(args.robot)
    if preset.sample is None:
        raise _UsageError(f"{label} has no actuation sampler; workspace is not available for it.")
    out_dir = Path(args.out)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise _UsageError(f"cannot create output directory {str(out_dir)!r}: {e.strerror}.") from None
    n = args.samples
    try:
        cases = preset.sample(robot, n, args.seed)
    except ValueError as e:
        raise _UsageError(f"{label}: {e}") from None
    phi = _actuation(robot, preset, cases, label)
    main_key = preset.case_keys[0].name

    tips = np.full((n, 3), np.nan)
    converged = np.zeros(n, dtype=bool)
    residual = np.full(n, np.inf)
    iterations = np.zeros(n, dtype=np.int64)
    # Shapes to draw: candidates spread over the (i.i.d.) samples, chosen up front so that
    # only their backbones are kept, not the full outputs of every sample.
    candidates = np.unique(np.linspace(0, n - 1, min(n, 4 * args.shapes)).round().astype(int))
    shapes = {}

    size = compiled_chunk_size(n, args.chunk_size, _check_workers(args.workers))
    print(
        f"Sampling {n} actuations of {label} (seed {args.seed}; {preset.sample_help}), "
        f"batches of {size}; the first batch compiles, which takes a while.",
        flush=True,
    )
    with _AtomicFile(out_dir / "workspace.npz", "wb") as npz, _AtomicFile(out_dir / "workspace.png", "wb") as png:
        start = time.perf_counter()
        progress = _Progress(n)
        # Every chunk is split over all local devices (one on a plain CPU machine).
        place = _Sharded(jax.local_devices())
        for lo, hi, sol in iter_solve(robot, phi, size, pad_to=size, place=place, workers=args.workers):
            tips[lo:hi] = preset.report(robot, sol.outputs)["tip_position"]
            converged[lo:hi] = np.asarray(sol.converged)
            residual[lo:hi] = sol.residual
            iterations[lo:hi] = sol.num_steps
            if preset.shape is not None:
                for i in candidates[(candidates >= lo) & (candidates < hi)]:
                    shapes[int(i)] = preset.shape(sol.outputs, int(i - lo))
            progress(hi)
        elapsed = time.perf_counter() - start

        np.savez(
            npz,
            tip_positions=tips,
            actuations=np.asarray(cases[main_key]),
            actuation_key=np.array(main_key),
            converged=converged,
            residual=residual,
            iterations=iterations,
            robot=np.array(label),
            seed=np.array(args.seed),
        )
        drawn = [shapes[i] for i in sorted(shapes) if converged[i]][: args.shapes]
        count = int(converged.sum())
        draw_workspace(
            tips[converged],
            drawn,
            png,
            title=f"{label}: {count} converged tips of {n} samples (seed {args.seed})",
        )

    print(
        f"{label}: {count}/{n} converged ({100.0 * count / n:.1f}%) in "
        f"{_format_seconds(elapsed)}; wrote {out_dir / 'workspace.npz'} and "
        f"{out_dir / 'workspace.png'}",
        flush=True,
    )
    return 0


# ---- presets -------------------------------------------------------------------------


def _cmd_presets(args) -> int:
    width = max(map(len, presets.PRESETS))
    for name in sorted(presets.PRESETS):
        print(f"{name:<{width}}  {presets.PRESETS[name].summary}")
    return 0


# ---- draw ----------------------------------------------------------------------------


def _cmd_draw(args) -> int:
    from .plot import draw_robots, robot_drawing

    robot, preset, label = _robot(args.robot)
    num, cases = _read_cases(args.input, robot, preset, label)
    if num == 0:
        raise _UsageError(f"{str(args.input)!r} has no cases to draw.")
    if num > 20:
        raise _UsageError(f"{num} cases: draw at most 20 shapes in one picture.")
    if preset.drawing is None and preset.shape is None:
        raise _UsageError(f"{label} cannot be drawn yet.")
    phi = _actuation(robot, preset, cases, label)
    with _AtomicFile(args.output, "wb") as png:
        print(f"Solving {num} case(s) of {label} to draw them (compiles first)...", flush=True)
        sol = solve_batch(robot, phi, chunk_size=8)
        converged = np.asarray(sol.converged)
        shapes = []
        for i in range(num):
            if not converged[i]:
                continue
            if preset.drawing is not None:
                shape = preset.drawing(robot, sol.outputs, i)
            else:
                backbone, _ = preset.shape(sol.outputs, i)
                shape = robot_drawing(backbone)
            shape["label"] = f"case {i}"
            shapes.append(shape)
        if not shapes:
            raise _UsageError("no case converged; nothing to draw.")
        draw_robots(shapes, png, title=args.title or f"{label}: {len(shapes)} of {num} case(s)")
    skipped = num - len(shapes)
    print(f"drew {len(shapes)} shape(s) of {label} to {args.output}" + (f" ({skipped} not converged, left out)" if skipped else ""))
    return 0


# ---- ik / optimise-trajectory --------------------------------------------------------


def _read_targets_json(path):
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as e:
        raise _UsageError(f"cannot read {str(path)!r}: {e.strerror}.") from None
    except json.JSONDecodeError as e:
        raise _UsageError(f"{str(path)!r} is not valid JSON: {e}.") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("targets"), list):
        raise _UsageError(f'{str(path)!r} must hold {{"targets": [[x, y, z], ...]}} [m].')
    try:
        targets = np.asarray(doc["targets"], dtype=np.float64)
    except (TypeError, ValueError):
        raise _UsageError(f"{str(path)!r}: targets must be a list of [x, y, z] (or [x, y]) numbers [m].") from None
    return targets


def _read_targets_csv(path):
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as e:
        raise _UsageError(f"cannot read {str(path)!r}: {e.strerror}.") from None
    if not lines:
        raise _UsageError(f"{str(path)!r} is empty.")
    header = [h.strip() for h in lines[0].split(",")]
    if header not in (["x_m", "y_m"], ["x_m", "y_m", "z_m"]):
        raise _UsageError(f"{str(path)!r}: the header must be x_m,y_m or x_m,y_m,z_m; got {lines[0]!r}.")
    rows = []
    for k, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        try:
            row = [float(x) for x in line.split(",")]
        except ValueError:
            raise _UsageError(f"{str(path)!r} line {k}: not numbers: {line!r}.") from None
        if len(row) != len(header):
            raise _UsageError(f"{str(path)!r} line {k}: {len(row)} values, expected {len(header)}.")
        rows.append(row)
    return np.asarray(rows, dtype=np.float64).reshape(-1, len(header))


class _CaseActuation(eqx.Module):
    """`x -> phi`: the preset's actuation of one case whose key `key` is `x` and whose
    other keys are `others` (each with a batch axis of 1)."""

    preset: str = eqx.field(static=True)
    key: str = eqx.field(static=True)
    robot: object
    others: dict

    def __call__(self, x):
        phi = presets.PRESETS[self.preset].actuation(self.robot, {**self.others, self.key: x[None]})
        return jtu.tree_map(lambda a: a[0], phi)


class _TipOutput(eqx.Module):
    """`outputs -> ` the first `size` components of the preset's tip position."""

    preset: str = eqx.field(static=True)
    size: int = eqx.field(static=True)

    def __call__(self, outputs):
        return presets.PRESETS[self.preset].tip_position(outputs)[: self.size]


def _run_targets(args, targets, what):
    from ._trajectory import optimise_trajectory

    robot, preset, label = _robot(args.robot)
    if preset.ik_bounds is None or preset.jacobian_key is None or preset.tip_position is None:
        known = sorted(n for n, p in presets.PRESETS.items() if p.ik_bounds is not None)
        raise _UsageError(f"{label} does not support {what}; robots that do: {', '.join(known)}.")
    if targets.ndim != 2 or targets.shape[0] == 0 or targets.shape[1] not in (2, 3):
        raise _UsageError(f"targets must be (n, 2) or (n, 3) tip positions [m], n >= 1; got shape {targets.shape}.")
    if not np.all(np.isfinite(targets)):
        bad = int(np.flatnonzero(~np.isfinite(targets).all(axis=1))[0])
        raise _UsageError(f"target {bad} is not finite.")
    keys = {k.name: k for k in preset.case_keys}
    key = keys[preset.jacobian_key]
    size = key.length(robot)
    lower, upper = preset.ik_bounds(robot)
    others = {k.name: np.full((1, k.length(robot)), k.default) for k in preset.case_keys
              if k.name != key.name}
    for name, k in keys.items():
        if name != key.name and k.default is None:
            raise _UsageError(f"{label}: case key {name!r} has no default; {what} cannot fill it.")
        if k.scalar and name in others:
            others[name] = others[name][:, 0]
    m = targets.shape[1]
    # Modules rather than closures: their arrays are traced (not baked into the program)
    # and they pickle, so the cache of exported programs can key on them.
    make_actuation = _CaseActuation(preset.name, key.name, robot, others)
    output = _TipOutput(preset.name, m)

    print(f"{what}: {targets.shape[0]} target(s) for {label} ({key.name}, {size} values "
          f"[{key.unit}]); compiles first...", flush=True)
    with _AtomicFile(args.output) as out:
        res = optimise_trajectory(robot, targets, make_actuation, output, num_actuators=size,
                                  lower=lower, upper=upper, pairs=preset.ik_pairs, tol=args.tol)
        doc = {
            "robot": label,
            "actuation_key": key.name,
            "unit": key.unit,
            "tol_m": args.tol,
            "results": [
                {
                    key.name: _json_array(res.actuation[i]),
                    "target": _json_array(targets[i]),
                    "achieved": _json_array(res.achieved[i]),
                    "error": _json_float(res.error[i]),
                    "reachable": bool(res.reachable[i]),
                    "converged": bool(res.converged[i]),
                }
                for i in range(targets.shape[0])
            ],
        }
        json.dump(doc, out, indent=2, allow_nan=False)
        out.write("\n")
    reached = int(np.sum(res.reachable))
    print(f"{label}: {reached}/{targets.shape[0]} target(s) reached within {args.tol:g} m "
          f"(max error {np.max(res.error):.3g} m); wrote {args.output}")
    if reached < targets.shape[0]:
        print(f"{_PROG} {args.command}: warning: {targets.shape[0] - reached} target(s) not reached; "
              '"achieved" is the closest point found.', file=sys.stderr)
    return 0


def _cmd_ik(args) -> int:
    return _run_targets(args, _read_targets_json(args.targets), "ik")


def _cmd_trajectory(args) -> int:
    return _run_targets(args, _read_targets_csv(args.trajectory), "optimise-trajectory")


# ---- robot files ---------------------------------------------------------------------


def _cmd_robot(args) -> int:
    robot, preset, label = _robot(args.robot)
    path = Path(args.output)
    if path.suffix.lower() not in (".toml", ".json"):
        raise _UsageError(f"cannot tell the format of {args.output!r}: give a .toml or .json file name.")
    from .io import robot_text

    try:
        # Before the output file is touched: e.g. a robot with custom functions fails here.
        text = robot_text(robot, path.suffix.lower().lstrip("."), kind=preset.name)
    except ValueError as e:
        raise _UsageError(f"{label}: {e}") from None
    with _AtomicFile(path) as out:
        out.write(text)
    print(f"wrote {label} to {args.output} (kind {preset.name!r}); edit it and pass it as ROBOT.")
    return 0


# ---- calibration ---------------------------------------------------------------------


def _cmd_calibrate(args) -> int:
    from . import _calibrate_cli
    from ._data import load_motion_csv

    if args.robot not in _calibrate_cli.CALIBRATIONS:
        raise _UsageError(
            f"no calibration description for {args.robot!r}; calibratable robots: "
            f"{', '.join(_calibrate_cli.CALIBRATIONS)}."
        )
    # Every input is read and checked before the (long) fit: a bad file fails in a second.
    num_inputs = _calibrate_cli._calibrations()[args.robot][2]
    mappings = _calibrate_cli.mapping_names(args.robot)
    if args.mapping not in mappings:
        raise _UsageError(
            f"--mapping must be one of {', '.join(mappings)} for {args.robot}, got {args.mapping!r}."
        )
    for path in (args.train, args.val):
        if path is None:
            continue
        try:
            load_motion_csv(path, num_inputs=num_inputs, verbose=False)
        except ValueError as e:
            raise _UsageError(str(e)) from None
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise _UsageError(f"cannot write to {args.out!r}: it is a file, not a directory.")
    parent = out.resolve().parent
    if not parent.is_dir():
        raise _UsageError(f"cannot write to {args.out!r}: directory {str(parent)!r} does not exist.")
    # The results go to a temporary directory beside DIR and are moved into DIR only when
    # all of them are written: an interrupted or failed fit leaves nothing half-written.
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    except OSError as e:
        raise _UsageError(f"cannot write to {args.out!r}: {e.strerror}.") from None
    try:
        try:
            report = _calibrate_cli.calibrate_command(
                args.robot, args.train, tmp, args.val, friction=not args.no_friction,
                gravity=args.gravity, internal_friction=args.internal_friction,
                max_samples=args.samples, select=args.select, max_iterations=args.iterations,
                time_limit=args.time_limit, loss=args.loss, verbose=True, mapping=args.mapping,
            )
        except ValueError as e:
            raise _UsageError(str(e)) from None
        out.mkdir(exist_ok=True)
        for f in sorted(tmp.iterdir()):
            os.replace(f, out / f.name)
    finally:
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()
    val = report.get("val_rmse_mm")
    print(
        f"train RMSE {report['train_rmse_mm']:.2f} mm"
        + ("" if val is None else f", validation RMSE {val:.2f} mm")
        + f" (after removing the mean offset); wrote {', '.join(sorted(p.name for p in out.iterdir()))} to {args.out}"
    )
    return 0


# ---- parser --------------------------------------------------------------------------


def _int_at_least(minimum: int, what: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected {what}, got {value}")
        return value

    return parse


_positive_int = _int_at_least(1, "a positive integer")
_seed = _int_at_least(0, "an integer >= 0")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (value > 0 and np.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


_ROBOT_HELP = (
    "a preset robot (see `jaxcontinuum presets`) or a robot file, .toml or .json (see "
    "`jaxcontinuum robot`)"
)

_UNITS = """\
caches: $JAXCONTINUUM_CACHE_DIR (default ~/.cache/jaxcontinuum; "" = off)

units: SI throughout, in the robot's base frame: lengths and positions in m (plots in mm),
forces in N, moments in N m, angles in rad, masses in kg; residuals are dimensionless.
All computation is float64."""


def _case_lines(preset) -> str:
    lines = []
    width = max(len(k.name) for k in preset.case_keys)
    for k in preset.case_keys:
        size = "" if callable(k.size) else (" 1 number" if k.scalar else f" {k.size} values")
        extra = "required" if k.default is None else f"optional, default {k.default:g}"
        if k.minimum is not None:
            extra += f", >= {k.minimum:g}"
        lines.append(f"    {k.name:<{width}} [{k.unit}]{size}: {k.help} ({extra})")
    return "\n".join(lines)


def _solve_epilog() -> str:
    blocks = []
    for name in sorted(presets.PRESETS):
        p = presets.PRESETS[name]
        report = textwrap.indent(p.report_help, "    ")
        blocks.append(f"  {name}: case keys\n{_case_lines(p)}\n  {name}: result keys\n{report}")
    return (
        'CASES.json:  {"cases": [{KEY: VALUE, ...}, ...]} with the keys of the robot:\n\n'
        + "\n\n".join(blocks)
        + """

  A robot file uses the keys of its `kind`. Every case is checked before solving; any
  error exits with status 2 and writes nothing.

RESULTS.json (cases in input order):
  {"robot": ROBOT,
   "results": [{<the robot's result keys above>,
                "converged":  true/false (false: numbers are the last iterate)
                "residual":   inf-norm of the dimensionless residual (null if not finite)
                "iterations": solver iterations, all attempts
                "jacobian":   with --jacobian: d tip_position / d <the robot's actuation
                              key>, 3 rows [m per unit of the key]; null if not converged},
               ...]}
  Written to a temporary file and renamed, so RESULTS.json is never half-written.

"""
        + _UNITS
    )


def _workspace_epilog() -> str:
    lines = [f"  {name}: {presets.PRESETS[name].sample_help}" for name in sorted(presets.PRESETS)
             if presets.PRESETS[name].sample is not None]
    return (
        "Sampling, per robot:\n" + "\n".join(lines) + """

Writes, in DIR:
  workspace.npz  tip_positions (N, 3) [m], actuations (N, size) [unit of actuation_key],
                 actuation_key, converged (N,), residual (N,) [-], iterations (N,), robot, seed
  workspace.png  converged tip positions [mm] and a few robot shapes

"""
        + _UNITS
    )


def _fill(text: str) -> str:
    # The raw formatter keeps the epilogs' layout but does not wrap descriptions.
    return textwrap.fill(text, width=88)


def _parser() -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(
        prog=_PROG,
        description="Mechanics of continuum robots: equilibrium solves and workspaces.",
        epilog=_fill(
            "Each run compiles the batched solver once before solving (about a minute on "
            "two CPU cores); inputs and output paths are checked before that."
        )
        + "\n\nexit status: 0 on success (cases that did not converge are reported in the "
        "output),\n2 for invalid arguments, input or output paths.\n\n" + _UNITS,
        formatter_class=fmt,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser(
        "solve",
        help="solve the equilibria of load cases from a JSON file",
        description=_fill(
            "Solve the equilibrium of every load case in CASES.json (actuations and "
            "loads, keys per robot below) in batched, compiled solves, and write tip poses "
            "and disk positions [m] to RESULTS.json."
        ),
        epilog=_solve_epilog(),
        formatter_class=fmt,
    )
    p.add_argument("robot", metavar="ROBOT", help=_ROBOT_HELP)
    p.add_argument("--input", "-i", required=True, metavar="CASES.json", help="the load cases")
    p.add_argument("--output", "-o", required=True, metavar="RESULTS.json", help="where to write the results")
    p.add_argument(
        "--chunk-size", type=_positive_int, default=256, metavar="C",
        help="cases per compiled batch (default: %(default)s)",
    )
    p.add_argument(
        "--workers", type=_positive_int, default=None, metavar="W",
        help="batches solved at once, each in a thread (default: 1; 2 uses both cores of a "
        "2-core CPU; the results do not depend on it; experimental: XLA deadlocked once with "
        "2 on the snake model)",
    )
    p.add_argument(
        "--jacobian", action="store_true",
        help="add each case's actuation Jacobian d tip_position / d actuation [m per unit] "
        "(implicit function theorem)",
    )
    p.set_defaults(run=_cmd_solve)

    p = sub.add_parser(
        "workspace",
        help="sample random actuations and map the reachable tip positions",
        description=_fill(
            "Sample N random actuations of the robot, solve them in batches with "
            "progress, and write the tip positions [m] and a picture of the workspace [mm]."
        ),
        epilog=_workspace_epilog(),
        formatter_class=fmt,
    )
    p.add_argument("robot", metavar="ROBOT", help=_ROBOT_HELP)
    p.add_argument("--samples", "-n", type=_positive_int, default=1000, metavar="N",
                   help="number of sampled actuations (default: %(default)s)")
    p.add_argument("--seed", type=_seed, default=0, metavar="S",
                   help="random seed; the same seed gives the same samples (default: %(default)s)")
    p.add_argument("--out", "-o", required=True, metavar="DIR", help="output directory (created if missing)")
    p.add_argument("--chunk-size", type=_positive_int, default=128, metavar="C",
                   help="solves per compiled batch, one progress line each (default: %(default)s)")
    p.add_argument(
        "--workers", type=_positive_int, default=None, metavar="W",
        help="batches solved at once, each in a thread (default: 1; 2 uses both cores of a "
        "2-core CPU; the results do not depend on it; experimental: XLA deadlocked once with "
        "2 on the snake model)",
    )
    p.add_argument("--shapes", type=_positive_int, default=5, metavar="K",
                   help="robot shapes drawn in the picture (default: %(default)s)")
    p.set_defaults(run=_cmd_workspace)

    p = sub.add_parser(
        "draw",
        help="solve a few load cases and draw the robot shapes to a PNG",
        description=_fill(
            "Solve the cases of CASES.json (the keys of `solve`) and draw every converged "
            "shape in one 3D picture: backbone, disks as discs, tendons through their "
            "eyelets; axes in mm, equal scales."
        ),
        epilog=_UNITS,
        formatter_class=fmt,
    )
    p.add_argument("robot", metavar="ROBOT", help=_ROBOT_HELP)
    p.add_argument("--input", "-i", required=True, metavar="CASES.json", help="the cases (at most 20)")
    p.add_argument("--output", "-o", required=True, metavar="PICTURE.png", help="the PNG to write")
    p.add_argument("--title", default=None, help="the picture's title")
    p.set_defaults(run=_cmd_draw)

    targets_help = (
        "Each target is solved by projected Levenberg-Marquardt on the robot's actuation "
        "(within its bounds; antagonistic pairs never pull together) with the Jacobian "
        "through the equilibrium by the implicit function theorem, warm-started from the "
        "previous target and restarted where a target is hard. Targets with 2 components "
        "constrain the tip's x and y only. Unreachable targets are reported with the "
        "closest point found, never silently."
    )
    targets_epilog = """\
OUT.json: {"robot", "actuation_key", "unit", "tol_m",
           "results": [{<actuation_key>: [...] [unit], "target": [m], "achieved": [m],
                        "error": [m], "reachable": bool, "converged": bool}, ...]}

""" + _UNITS
    for name, short, what, flag, metavar, file_help, run in (
        ("ik", "inverse kinematics: tip targets in, actuations out",
         "Find the actuation that puts the tip at each target of TARGETS.json "
         '({"targets": [[x, y, z], ...]} [m], in order). ',
         "--targets", "TARGETS.json", "tip targets [m]", _cmd_ik),
        ("optimise-trajectory", "actuations along a tip trajectory from a CSV file",
         "Optimise the actuation at every point of a tip trajectory (TRAJ.csv with header "
         "x_m,y_m or x_m,y_m,z_m, one point per row, in order) [m]. ",
         "--trajectory", "TRAJ.csv", "tip trajectory [m]", _cmd_trajectory),
    ):
        p = sub.add_parser(name, help=short, description=_fill(what + targets_help),
                           epilog=targets_epilog, formatter_class=fmt)
        p.add_argument("robot", metavar="ROBOT", help=_ROBOT_HELP)
        p.add_argument(flag, "-t", required=True, metavar=metavar, help=file_help)
        p.add_argument("--output", "-o", required=True, metavar="OUT.json", help="where to write the actuations")
        p.add_argument("--tol", type=float, default=1e-6, metavar="M",
                       help="tip error counted as reached [m] (default: %(default)s)")
        p.set_defaults(run=run)

    p = sub.add_parser(
        "calibrate",
        help="fit a robot's parameters to motion-capture data",
        description=_fill(
            "Fit the stiffness, friction, pretension and geometry parameters of ROBOT to a "
            "motion-capture recording (TRAIN.csv) by Levenberg-Marquardt through the "
            "equilibrium (implicit function theorem), evaluate on VAL.csv, and write to DIR: "
            "robot.toml (the fitted robot, usable as ROBOT elsewhere), report.json "
            "(train_rmse_mm, val_rmse_mm after removing the mean offset, fitted values and "
            "their standard errors, unidentifiable parameters, per-pattern errors) and PNG "
            "plots (measured against predicted tip, error histogram)."
        ),
        epilog="""\
ROBOT: a robot with a calibration description (its parameters, priors and bounds):
  ftdcr_v4  the 3-segment, 9-tendon FTDCR v4 of the opencr data set

CSV formats (the format is told by the header):
  opencr:  servo_<id>_mm columns (tendon displacements [mm], in tendon order),
           tip_x, tip_y, tip_z [mm], optional timestamp and pattern_label
  generic: input_0 ... input_<k-1> (displacements [m]), x, y, z [m], optional
           time [s] and pattern
Rows with NaN are skipped and reported; missing or extra columns and positions that look
1000 times off (a unit mistake) are refused.

""" + _UNITS,
        formatter_class=fmt,
    )
    p.add_argument("robot", metavar="ROBOT", help="a calibratable preset (see below)")
    p.add_argument("--train", required=True, metavar="TRAIN.csv", help="the recording to fit")
    p.add_argument("--val", default=None, metavar="VAL.csv", help="a recording to evaluate on (optional)")
    p.add_argument("--out", "-o", required=True, metavar="DIR", help="output directory (created if missing)")
    p.add_argument("--samples", type=_positive_int, default=None, metavar="N",
                   help="fit on at most N training samples, chosen by --select (default: all)")
    p.add_argument("--select", choices=("even", "spread"), default="even",
                   help="which N: evenly spaced along the recording, or half of them evenly "
                        "spaced and half spread over the measured workspace, out to its "
                        "largest deflections (default: %(default)s)")
    p.add_argument("--iterations", type=_positive_int, default=65, metavar="K",
                   help="Levenberg-Marquardt iterations at most (default: %(default)s; a "
                        "96-sample ftdcr_v4 fit takes about 5 min for them on 2 cores, and "
                        "--time-limit stops a longer one)")
    p.add_argument("--time-limit", type=_positive_float, default=540.0, metavar="SECONDS",
                   help="stop the fit after this wall time [s] (default: %(default)s)")
    p.add_argument("--loss", choices=("linear", "huber", "cauchy"), default="linear",
                   help="least-squares loss; huber and cauchy down-weight outliers (default: %(default)s)")
    p.add_argument("--no-friction", action="store_true",
                   help="fit without the tendon friction-hysteresis model (friction 0)")
    p.add_argument("--internal-friction", action="store_true",
                   help="also fit capstan friction at the disks inside the robot, per radian "
                        "of bend (needs the friction model)")
    p.add_argument("--gravity", action="store_true",
                   help="give the backbone its weight (ftdcr_v4: the source's effective density) "
                        "and fit the gravity vector [m/s^2, base frame], starting at 0")
    p.add_argument("--mapping", default="given", metavar="MAPPING",
                   help="how the recording's servo columns drive the model's tendons: 'given' "
                        "(column order as recorded), another numbering of the robot's (for "
                        "ftdcr_v4: 'mirrored', or 'mirrored_0' .. per segment), or 'search' / "
                        "'search_segments' (fit each candidate briefly and keep the best; the "
                        "report's 'mapping' lists their errors) (default: %(default)s)")
    p.set_defaults(run=_cmd_calibrate)

    p = sub.add_parser(
        "robot",
        help="write a robot (a preset or a robot file) to a TOML or JSON robot file",
        description=_fill(
            "Write every parameter of ROBOT to a robot file (TOML or JSON, by the suffix), "
            "which can be edited and passed as ROBOT to any command. Parameters are in SI "
            "units, as documented by each model class; reading the file back gives the same "
            "robot bit for bit."
        ),
        formatter_class=fmt,
    )
    p.add_argument("robot", metavar="ROBOT", help=_ROBOT_HELP)
    p.add_argument("--output", "-o", required=True, metavar="FILE", help="the .toml or .json file to write")
    p.set_defaults(run=_cmd_robot)

    p = sub.add_parser(
        "presets",
        help="list the preset robots",
        description="List the preset robots usable as ROBOT, with a one-line description.",
    )
    p.set_defaults(run=_cmd_presets)
    return parser


def _enable_compilation_cache() -> None:
    """Caches so that a second run of the same command starts in seconds: JAX's
    persistent compilation cache (compiled executables, in `xla/`) and our cache of
    exported, already traced and lowered solver programs (`exported/`, see
    `jaxcontinuum._export_cache`); together they skip tracing and compiling.

    The directory is `$JAXCONTINUUM_CACHE_DIR`, else `$XDG_CACHE_HOME/jaxcontinuum`,
    else `~/.cache/jaxcontinuum`; `JAXCONTINUUM_CACHE_DIR=""` turns both off.
    """
    path = os.environ.get("JAXCONTINUUM_CACHE_DIR")
    if path is None:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        path = os.path.join(base, "jaxcontinuum")
    if not path:
        _export_cache.enable(None)
        return
    xla = os.path.join(path, "xla")
    try:
        os.makedirs(xla, exist_ok=True)
    except OSError:
        return  # an unwritable cache only costs time; never fail a command for it
    # The cache cannot store executables with host callbacks, and equinox's runtime error
    # checks (`eqx.error_if`, inside optimistix and lineax) are host callbacks unless
    # `EQX_ON_ERROR=nan`, which makes a failed check a NaN instead. The command line
    # loses nothing by that: a NaN makes the residual non-finite, so the case is reported
    # as not converged. equinox reads the variable at import (before this runs), so its
    # module setting is changed directly; an explicit EQX_ON_ERROR is respected.
    if "EQX_ON_ERROR" not in os.environ:
        try:
            import equinox._errors as eqx_errors

            if hasattr(eqx_errors, "EQX_ON_ERROR"):
                eqx_errors.EQX_ON_ERROR = "nan"
        except ImportError:
            pass
    jax.config.update("jax_compilation_cache_dir", xla)
    # Cache every compilation, the small ones too: the few dozen eager operations that
    # set up a command (e.g. `ik`'s starting point) compile in 0.1-0.2 s each, which
    # added up to about half of a second run.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    _export_cache.enable(os.path.join(path, "exported"))


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line with `argv` (default: `sys.argv[1:]`); returns the exit status."""
    # Before any array is made: the solver's tolerances (1e-9) need float64.
    jax.config.update("jax_enable_x64", True)
    _enable_compilation_cache()
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version and usage errors; return, don't exit
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    try:
        return args.run(args)
    except _UsageError as e:
        print(f"{_PROG} {args.command}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # e.g. a full disk while writing; the temporary file is gone
        print(f"{_PROG} {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{_PROG} {args.command}: interrupted; nothing written.", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
