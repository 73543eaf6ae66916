"""`jaxcontinuum draw ROBOT --input CASES.json --output PICTURE.png`."""

import numpy as np

from .._batch import solve_batch
from ._args import add_robot, fill, UNITS
from ._errors import UsageError
from ._io import actuation, AtomicFile, read_cases, robot as robot_of


def run(args) -> int:
    from ..plot import draw_robots, robot_drawing

    robot, preset, label = robot_of(args.robot)
    num, cases = read_cases(args.input, robot, preset, label)
    if num == 0:
        raise UsageError(f"{str(args.input)!r} has no cases to draw.")
    if num > 20:
        raise UsageError(f"{num} cases: draw at most 20 shapes in one picture.")
    if preset.drawing is None and preset.shape is None:
        raise UsageError(f"{label} cannot be drawn yet.")
    phi = actuation(robot, preset, cases, label)
    with AtomicFile(args.output, "wb") as png:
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
            raise UsageError("no case converged; nothing to draw.")
        draw_robots(shapes, png, title=args.title or f"{label}: {len(shapes)} of {num} case(s)")
    skipped = num - len(shapes)
    print(
        f"drew {len(shapes)} shape(s) of {label} to {args.output}"
        + (f" ({skipped} not converged, left out)" if skipped else "")
    )
    return 0


def add_parser(sub, fmt) -> None:
    p = sub.add_parser(
        "draw",
        help="solve a few load cases and draw the robot shapes to a PNG",
        description=fill(
            "Solve the cases of CASES.json (the keys of `solve`) and draw every converged "
            "shape in one 3D picture: backbone, disks as discs, tendons through their "
            "eyelets; axes in mm, equal scales."
        ),
        epilog=UNITS,
        formatter_class=fmt,
    )
    add_robot(p)
    p.add_argument("--input", "-i", required=True, metavar="CASES.json", help="the cases (at most 20)")
    p.add_argument("--output", "-o", required=True, metavar="PICTURE.png", help="the PNG to write")
    p.add_argument("--title", default=None, help="the picture's title")
    p.set_defaults(run=run)
