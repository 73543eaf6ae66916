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

import jax
import numpy as np

from . import __version__, presets
from ._sweep import compiled_chunk_size, iter_solve, sample_tensions, solve_batch
from .rod import RodLoads

_PROG = "jaxcontinuum"
_CASE_KEYS = ("tensions", "tip_force", "tip_moment")
_MAX_ERRORS = 20  # problems listed per invalid input file


class _UsageError(Exception):
    """Bad arguments, input or output path: reported on stderr, exit status 2."""


# ---- helpers -------------------------------------------------------------------------


def _robot(name: str):
    try:
        return presets.get(name)
    except ValueError as e:
        msg = str(e)
        if os.sep in name or "/" in name or Path(name).suffix:
            msg += " Robot description files are not supported yet; pass a preset name."
        raise _UsageError(msg) from None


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
    x = np.asarray(x, dtype=float)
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


def _read_cases(path, robot, robot_name):
    """The cases of a CASES.json file as one batched `RodLoads` (float64 NumPy leaves)."""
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

    num = robot.num_tendons
    tensions, forces, moments, errors = [], [], [], []
    for i, case in enumerate(cases):
        if not isinstance(case, dict):
            errors.append(f"cases[{i}] must be an object with {', '.join(_CASE_KEYS)}.")
            continue
        # A misspelt key ("tip_forces") would otherwise silently mean "no tip force".
        unknown = sorted(set(case) - set(_CASE_KEYS))
        if unknown:
            errors.append(
                f"cases[{i}] has unknown key(s) {', '.join(map(repr, unknown))}; "
                f"allowed: {', '.join(_CASE_KEYS)}."
            )
        if "tensions" not in case:
            errors.append(f"cases[{i}] is missing 'tensions' ({num} tendon tensions [N]).")
            t = None
        else:
            t = _vector(case, "tensions", num, i, errors, f"(one per tendon of {robot_name}) [N]")
            if t is not None and np.any(t < 0):
                j = int(np.flatnonzero(t < 0)[0])
                errors.append(
                    f"cases[{i}].tensions[{j}] = {t[j]} is negative: a tendon can pull, "
                    "not push (tensions >= 0 N)."
                )
                t = None
        f = np.zeros(3)
        m = np.zeros(3)
        if "tip_force" in case:
            f = _vector(case, "tip_force", 3, i, errors, "(x, y, z in the base frame) [N]")
        if "tip_moment" in case:
            m = _vector(case, "tip_moment", 3, i, errors, "(x, y, z in the base frame) [N m]")
        tensions.append(t)
        forces.append(f)
        moments.append(m)

    if errors:
        shown = errors[:_MAX_ERRORS]
        if len(errors) > _MAX_ERRORS:
            shown.append(f"... and {len(errors) - _MAX_ERRORS} more.")
        raise _UsageError(
            f"invalid cases in {str(path)!r}:\n  " + "\n  ".join(shown)
        )
    if not cases:
        return None
    return RodLoads(np.stack(tensions), np.stack(forces), np.stack(moments))


def _cmd_solve(args) -> int:
    robot = _robot(args.robot)
    loads = _read_cases(args.input, robot, args.robot)
    num = 0 if loads is None else loads.tensions.shape[0]
    start = time.perf_counter()
    with _AtomicFile(args.output) as out:
        results = []
        if num:
            size = compiled_chunk_size(num, args.chunk_size)
            print(
                f"Solving {num} case(s) of {args.robot} (batches of {size}; the first "
                "compiles, which takes a while)...",
                flush=True,
            )
            # RodLoads converts its fields to JAX arrays; solve_batch slices on the host.
            sol = solve_batch(robot, loads, chunk_size=args.chunk_size)
            outputs = sol.outputs
            converged = np.asarray(sol.converged)
            for i in range(num):
                results.append(
                    {
                        "tip_position": _json_array(outputs.tip_position[i]),
                        "tip_rotation": _json_array(outputs.tip_rotation[i]),
                        "disk_positions": _json_array(outputs.disk_frames[i, :, :3, 3]),
                        "converged": bool(converged[i]),
                        "residual": _json_float(sol.residual[i]),
                        "iterations": int(sol.num_steps[i]),
                    }
                )
        json.dump({"robot": args.robot, "results": results}, out, indent=2, allow_nan=False)
        out.write("\n")
    elapsed = time.perf_counter() - start
    if not num:
        print(f"{args.robot}: no cases; wrote {args.output}")
        return 0
    failed = [i for i, r in enumerate(results) if not r["converged"]]
    print(
        f"{args.robot}: {num - len(failed)}/{num} case(s) converged in "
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

    robot = _robot(args.robot)
    if robot.max_tension is None:
        raise _UsageError(f"{args.robot} has no max_tension, the range tensions are sampled from.")
    out_dir = Path(args.out)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise _UsageError(f"cannot create output directory {str(out_dir)!r}: {e.strerror}.") from None
    n = args.samples
    tensions = sample_tensions(robot, n, args.seed)
    loads = RodLoads(tensions, np.zeros((n, 3)), np.zeros((n, 3)))

    tips = np.full((n, 3), np.nan)
    converged = np.zeros(n, dtype=bool)
    residual = np.full(n, np.inf)
    iterations = np.zeros(n, dtype=np.int64)
    # Shapes to draw: candidates spread over the (i.i.d.) samples, chosen up front so that
    # only their backbones are kept, not ~2 kB of outputs for every sample.
    candidates = np.unique(np.linspace(0, n - 1, min(n, 4 * args.shapes)).round().astype(int))
    shapes = {}

    size = compiled_chunk_size(n, args.chunk_size)
    max_t = np.asarray(robot.max_tension)
    upper = f"{max_t.max():g}" if np.all(max_t == max_t.max()) else f"max_tension (<= {max_t.max():g})"
    print(
        f"Sampling {n} actuations of {args.robot} (seed {args.seed}; tensions in "
        f"[0, {upper}] N, each tendon slack with probability 1/2), batches of {size}; "
        "the first batch compiles, which takes a while.",
        flush=True,
    )
    with _AtomicFile(out_dir / "workspace.npz", "wb") as npz, _AtomicFile(out_dir / "workspace.png", "wb") as png:
        start = time.perf_counter()
        progress = _Progress(n)
        for lo, hi, sol in iter_solve(robot, loads, args.chunk_size):
            tips[lo:hi] = sol.outputs.tip_position
            converged[lo:hi] = np.asarray(sol.converged)
            residual[lo:hi] = sol.residual
            iterations[lo:hi] = sol.num_steps
            for i in candidates[(candidates >= lo) & (candidates < hi)]:
                shapes[int(i)] = (
                    sol.outputs.node_positions[i - lo],
                    sol.outputs.disk_frames[i - lo, :, :3, 3],
                )
            progress(hi)
        elapsed = time.perf_counter() - start

        np.savez(
            npz,
            tip_positions=tips,
            actuations=tensions,
            converged=converged,
            residual=residual,
            iterations=iterations,
            robot=np.array(args.robot),
            seed=np.array(args.seed),
        )
        drawn = [shapes[i] for i in sorted(shapes) if converged[i]][: args.shapes]
        count = int(converged.sum())
        draw_workspace(
            tips[converged],
            drawn,
            png,
            title=f"{args.robot}: {count} converged tips of {n} samples (seed {args.seed})",
        )

    print(
        f"{args.robot}: {count}/{n} converged ({100.0 * count / n:.1f}%) in "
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


_ROBOT_HELP = (
    "a preset robot, see `jaxcontinuum presets` (robot description files are not "
    "supported yet)"
)

_UNITS = """\
units: SI throughout, in the robot's base frame: lengths and positions in m (plots in mm),
forces in N, moments in N m; residuals are dimensionless. All computation is float64."""

_SOLVE_EPILOG = """\
CASES.json:
  {"cases": [{"tensions":   [t1, ..., tT],  one per tendon, >= 0      [N]
              "tip_force":  [fx, fy, fz],   optional, default 0       [N]
              "tip_moment": [mx, my, mz]},  optional, default 0       [N m]
             ...]}
  Every case is checked before solving; any error exits with status 2 and writes nothing.

RESULTS.json (cases in input order):
  {"robot": ROBOT,
   "results": [{"tip_position":   [x, y, z]                          [m]
                "tip_rotation":   3x3 rows; columns = tip axes in the base frame
                "disk_positions": [[x, y, z], ...] base disk first   [m]
                "converged":      true/false (false: numbers are the last iterate)
                "residual":       inf-norm of the residual (null if not finite) [-]
                "iterations":     solver iterations, all attempts}, ...]}
  Written to a temporary file and renamed, so RESULTS.json is never half-written.

""" + _UNITS

_WORKSPACE_EPILOG = """\
Each tendon is slack (0 N) with probability 1/2, else uniform in [0, max_tension] N of
the preset. Writes, in DIR:
  workspace.npz  tip_positions (N, 3) [m], actuations (N, tendons) [N], converged (N,),
                 residual (N,) [-], iterations (N,), robot, seed
  workspace.png  converged tip positions [mm] and a few robot shapes

""" + _UNITS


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
            "Solve the equilibrium of every load case in CASES.json (tendon "
            "tensions [N], tip force [N], tip moment [N m]) in one batched, compiled solve, "
            "and write tip poses and disk positions [m] to RESULTS.json."
        ),
        epilog=_SOLVE_EPILOG,
        formatter_class=fmt,
    )
    p.add_argument("robot", metavar="ROBOT", help=_ROBOT_HELP)
    p.add_argument("--input", "-i", required=True, metavar="CASES.json", help="the load cases")
    p.add_argument("--output", "-o", required=True, metavar="RESULTS.json", help="where to write the results")
    p.add_argument(
        "--chunk-size", type=_positive_int, default=256, metavar="C",
        help="cases per compiled batch (default: %(default)s)",
    )
    p.set_defaults(run=_cmd_solve)

    p = sub.add_parser(
        "workspace",
        help="sample random actuations and map the reachable tip positions",
        description=_fill(
            "Sample N random tendon actuations [N], solve them in batches with "
            "progress, and write the tip positions [m] and a picture of the workspace [mm]."
        ),
        epilog=_WORKSPACE_EPILOG,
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
    p.add_argument("--shapes", type=_positive_int, default=5, metavar="K",
                   help="robot shapes drawn in the picture (default: %(default)s)")
    p.set_defaults(run=_cmd_workspace)

    p = sub.add_parser(
        "presets",
        help="list the preset robots",
        description="List the preset robots usable as ROBOT, with a one-line description.",
    )
    p.set_defaults(run=_cmd_presets)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line with `argv` (default: `sys.argv[1:]`); returns the exit status."""
    # Before any array is made: the solver's tolerances (1e-9) need float64.
    jax.config.update("jax_enable_x64", True)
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
