"""`jaxcontinuum ik` (tip targets from JSON) and `jaxcontinuum optimise-trajectory` (a tip
trajectory from CSV): one code path, actuations by `jc.optimise_trajectory`."""

import json
import sys
from pathlib import Path

import numpy as np

from .._trajectory import optimise_trajectory
from ._adapters import ADAPTERS, CaseActuation, TipOutput
from ._args import add_robot, fill, positive_float, UNITS
from ._errors import PROG, UsageError
from ._io import AtomicFile, is_number, json_array, json_float, not_a_number, read_json, robot as robot_of, short_json


def _read_targets_json(path):
    doc = read_json(path)
    if not isinstance(doc, dict) or not isinstance(doc.get("targets"), list):
        raise UsageError(f'{str(path)!r} must hold {{"targets": [[x, y, z], ...]}} [m].')
    targets = doc["targets"]
    # Each entry checked here: NumPy would turn "0.1" into 0.1 and true into 1.0.
    for i, target in enumerate(targets):
        if not isinstance(target, list):
            raise UsageError(
                f"{str(path)!r}: targets[{i}] = {short_json(target)} must be a list [x, y, z] (or [x, y]) of numbers [m]."
            )
        for j, x in enumerate(target):
            if not is_number(x):
                raise UsageError(f"{str(path)!r}: targets[{i}][{j}] {not_a_number(x)} [m].")
    lengths = {len(t) for t in targets}
    if len(lengths) > 1:
        raise UsageError(f"{str(path)!r}: targets have {sorted(lengths)} components; give all [x, y, z] or all [x, y].")
    return np.asarray(targets, dtype=np.float64)


def _read_targets_csv(path):
    try:
        lines = Path(path).read_bytes().decode("utf-8").splitlines()
    except OSError as e:
        raise UsageError(f"cannot read {str(path)!r}: {e.strerror}.") from None
    except UnicodeDecodeError as e:
        raise UsageError(f"{str(path)!r} is not UTF-8 text (byte {e.start}).") from None
    if not lines:
        raise UsageError(f"{str(path)!r} is empty.")
    header = [h.strip() for h in lines[0].split(",")]
    if header not in (["x_m", "y_m"], ["x_m", "y_m", "z_m"]):
        raise UsageError(f"{str(path)!r}: the header must be x_m,y_m or x_m,y_m,z_m; got {lines[0]!r}.")
    rows = []
    for k, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        try:
            row = [float(x) for x in line.split(",")]
        except ValueError:
            raise UsageError(f"{str(path)!r} line {k}: not numbers: {line!r}.") from None
        if len(row) != len(header):
            raise UsageError(f"{str(path)!r} line {k}: {len(row)} values, expected {len(header)}.")
        rows.append(row)
    return np.asarray(rows, dtype=np.float64).reshape(-1, len(header))


def _run_targets(args, targets, what):
    robot, preset, label = robot_of(args.robot)
    if preset.ik_bounds is None or preset.jacobian_key is None or preset.tip_position is None:
        known = sorted(n for n, p in ADAPTERS.items() if p.ik_bounds is not None)
        raise UsageError(f"{label} does not support {what}; robots that do: {', '.join(known)}.")
    if targets.ndim != 2 or targets.shape[0] == 0 or targets.shape[1] not in (2, 3):
        raise UsageError(f"targets must be (n, 2) or (n, 3) tip positions [m], n >= 1; got shape {targets.shape}.")
    if not np.all(np.isfinite(targets)):
        bad = int(np.flatnonzero(~np.isfinite(targets).all(axis=1))[0])
        raise UsageError(f"target {bad} is not finite.")
    keys = {k.name: k for k in preset.case_keys}
    key = keys[preset.jacobian_key]
    size = key.length(robot)
    lower, upper = preset.ik_bounds(robot)
    others = {k.name: np.full((1, k.length(robot)), k.default) for k in preset.case_keys if k.name != key.name}
    for name, k in keys.items():
        if name != key.name and k.default is None:
            raise UsageError(f"{label}: case key {name!r} has no default; {what} cannot fill it.")
        if k.scalar and name in others:
            others[name] = others[name][:, 0]
    m = targets.shape[1]
    # Modules rather than closures: their arrays are traced (not baked into the program)
    # and they pickle, so the cache of exported programs can key on them.
    make_actuation = CaseActuation(preset.name, key.name, robot, others)
    output = TipOutput(preset.name, m)

    print(
        f"{what}: {targets.shape[0]} target(s) for {label} ({key.name}, {size} values [{key.unit}]); compiles first...",
        flush=True,
    )
    with AtomicFile(args.output) as out:
        res = optimise_trajectory(
            robot,
            targets,
            make_actuation,
            output,
            num_actuators=size,
            lower=lower,
            upper=upper,
            pairs=preset.ik_pairs,
            tol=args.tol,
        )
        doc = {
            "robot": label,
            "actuation_key": key.name,
            "unit": key.unit,
            "tol_m": args.tol,
            "results": [
                {
                    key.name: json_array(res.actuation[i]),
                    "target": json_array(targets[i]),
                    "achieved": json_array(res.achieved[i]),
                    "error": json_float(res.error[i]),
                    "reachable": bool(res.reachable[i]),
                    "converged": bool(res.converged[i]),
                }
                for i in range(targets.shape[0])
            ],
        }
        json.dump(doc, out, indent=2, allow_nan=False)
        out.write("\n")
    reached = int(np.sum(res.reachable))
    print(
        f"{label}: {reached}/{targets.shape[0]} target(s) reached within {args.tol:g} m "
        f"(max error {np.max(res.error):.3g} m); wrote {args.output}"
    )
    if reached < targets.shape[0]:
        print(
            f"{PROG} {args.command}: warning: {targets.shape[0] - reached} target(s) not reached; "
            '"achieved" is the closest point found.',
            file=sys.stderr,
        )
    return 0


def run_ik(args) -> int:
    return _run_targets(args, _read_targets_json(args.targets), "ik")


def run_trajectory(args) -> int:
    return _run_targets(args, _read_targets_csv(args.trajectory), "optimise-trajectory")


def add_parser(sub, fmt) -> None:
    targets_help = (
        "Each target is solved by projected Levenberg-Marquardt on the robot's actuation "
        "(within its bounds; antagonistic pairs never pull together) with the Jacobian "
        "through the equilibrium by the implicit function theorem, warm-started from the "
        "previous target and restarted where a target is hard. Targets with 2 components "
        "constrain the tip's x and y only. Unreachable targets are reported with the "
        "closest point found, never silently."
    )
    targets_epilog = (
        """\
OUT.json: {"robot", "actuation_key", "unit", "tol_m",
           "results": [{<actuation_key>: [...] [unit], "target": [m], "achieved": [m],
                        "error": [m], "reachable": bool, "converged": bool}, ...]}

"""
        + UNITS
    )
    for name, short, what, flag, metavar, file_help, run in (
        (
            "ik",
            "inverse kinematics: tip targets in, actuations out",
            "Find the actuation that puts the tip at each target of TARGETS.json "
            '({"targets": [[x, y, z], ...]} [m], in order). ',
            "--targets",
            "TARGETS.json",
            "tip targets [m]",
            run_ik,
        ),
        (
            "optimise-trajectory",
            "actuations along a tip trajectory from a CSV file",
            "Optimise the actuation at every point of a tip trajectory (TRAJ.csv with header "
            "x_m,y_m or x_m,y_m,z_m, one point per row, in order) [m]. ",
            "--trajectory",
            "TRAJ.csv",
            "tip trajectory [m]",
            run_trajectory,
        ),
    ):
        p = sub.add_parser(
            name, help=short, description=fill(what + targets_help), epilog=targets_epilog, formatter_class=fmt
        )
        add_robot(p)
        p.add_argument(flag, "-t", required=True, metavar=metavar, help=file_help)
        p.add_argument("--output", "-o", required=True, metavar="OUT.json", help="where to write the actuations")
        p.add_argument(
            "--tol",
            type=positive_float,
            default=1e-6,
            metavar="M",
            help="tip error counted as reached [m], positive and finite (default: %(default)s)",
        )
        p.set_defaults(run=run)
