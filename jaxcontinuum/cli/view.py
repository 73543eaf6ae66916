"""`jaxcontinuum view ROBOT --input CASES.json --output view.html [--workspace workspace.npz]`."""

import numpy as np

from .._batch import solve_batch
from ._args import add_robot, fill, positive_int, UNITS
from ._errors import UsageError
from ._io import actuation, AtomicFile, read_cases, robot as robot_of

MAX_CASES = 500  # slider steps in one page (each draws its own traces)


def _points(path):
    """The converged tips [m] of a `jaxcontinuum workspace` file (`tip_positions`)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            tips = np.asarray(data["tip_positions"], dtype=float)
            keep = np.asarray(data["converged"], bool) if "converged" in data else np.ones(len(tips), bool)
    except (OSError, ValueError, KeyError) as e:
        raise UsageError(f"cannot read tip_positions from {str(path)!r}: {e}") from None
    if tips.ndim != 2 or tips.shape[1] != 3 or keep.shape != (len(tips),):
        raise UsageError(f"{str(path)!r}: tip_positions must have shape (n, 3), got {tips.shape}.")
    return tips[keep]


def run(args) -> int:
    from .. import plot

    try:
        plot._plotly()
    except ImportError as e:
        raise UsageError(str(e)) from None
    robot, preset, label = robot_of(args.robot)
    num, cases = read_cases(args.input, robot, preset, label)
    if num == 0:
        raise UsageError(f"{str(args.input)!r} has no cases to view.")
    if num > MAX_CASES:
        raise UsageError(f"{num} cases: view at most {MAX_CASES} in one page.")
    points = _points(args.workspace) if args.workspace is not None else None
    phi = actuation(robot, preset, cases, label)
    with AtomicFile(args.output) as out:
        print(f"Solving {num} case(s) of {label} to view them (compiles first)...", flush=True)
        sol = solve_batch(robot, phi, chunk_size=args.chunk_size)
        try:
            shapes = plot.robot_shapes(robot, sol.outputs)
        except ValueError as e:
            raise UsageError(f"{label}: {e}") from None
        converged = np.asarray(sol.converged)
        info = []
        for i, shape in enumerate(shapes):
            if preset.shape is not None:
                # The adapter's backbone where it is the finer one (MINIR-II's arcs).
                backbone = np.asarray(preset.shape(sol.outputs, i)[0])
                if len(backbone) > len(shape["backbone"]):
                    shape["backbone"] = backbone
            lines = [f"case {i}" + ("" if converged[i] else " (not converged)")]
            for key in preset.case_keys:
                values = np.atleast_1d(cases[key.name][i])
                lines.append(f"{key.name} [{key.unit}]: " + ", ".join(f"{x:.4g}" for x in values))
            tip = shape["tip_frame"][:3, 3] * 1e3
            lines.append(f"tip [mm]: {tip[0]:.2f}, {tip[1]:.2f}, {tip[2]:.2f}")
            info.append("<br>".join(lines))
        view = plot.view_shapes(shapes, info=info, points=points, title=args.title or label)
        out.write(view.to_html())
    print(f"wrote a view of {num} case(s) of {label} to {args.output} (open it in a browser; no network needed)")
    return 0


def add_parser(sub, fmt) -> None:
    p = sub.add_parser(
        "view",
        help="solve load cases and write an interactive 3D view (one self-contained HTML file)",
        description=fill(
            "Solve the cases of CASES.json (the keys of `solve`) and write one HTML page with "
            "plotly's JavaScript inside (it opens offline): the backbone, the disks as discs, "
            "the tendons through their holes, the tip frame (x red, y green, z blue), a "
            "slider over the cases and hover text with each case's actuation and tip; axes "
            "in mm. `--workspace` adds the tips of a `jaxcontinuum workspace` run as a point "
            "cloud. Needs plotly (pip install 'jaxcontinuum[viewer]'). A URL ending in "
            "#case=K opens case K."
        ),
        epilog=UNITS,
        formatter_class=fmt,
    )
    add_robot(p)
    p.add_argument("--input", "-i", required=True, metavar="CASES.json", help=f"the cases (at most {MAX_CASES})")
    p.add_argument("--output", "-o", required=True, metavar="VIEW.html", help="the HTML page to write")
    p.add_argument("--workspace", "-w", default=None, metavar="workspace.npz", help="tips to draw as a point cloud")
    p.add_argument("--title", default=None, help="the page's title (default: the robot)")
    p.add_argument(
        "--chunk-size",
        type=positive_int,
        default=64,
        metavar="C",
        help="cases per compiled batch (default: %(default)s)",
    )
    p.set_defaults(run=run)
