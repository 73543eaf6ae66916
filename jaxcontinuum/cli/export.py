"""`jaxcontinuum export ROBOT --format mjcf --output robot.xml` (a MuJoCo model) and
`jaxcontinuum export ROBOT --format poses-csv|poses-json --input CASES.json --output FILE`
(every disk's pose of each solved case, as position and quaternion)."""

import sys

import numpy as np

from .._batch import solve_batch
from ._args import add_batching, add_robot, fill, positive_float, positive_int, UNITS
from ._errors import MAX_ERRORS, PROG, UsageError
from ._io import actuation, AtomicFile, read_cases, robot as robot_of

FORMATS = ("mjcf", "poses-csv", "poses-json")


def disk_frames(outputs):
    """The batched disk frames `(batch, disks, 4, 4)` of any model's outputs: rod, arc and
    vertebra models call them `disk_frames`, TakoBot `disc_frames`, and the rod robots
    driven through another layer (shafts, displacements) keep them in `outputs.rod`."""
    for owner in (outputs, getattr(outputs, "rod", None)):
        for name in ("disk_frames", "disc_frames"):
            frames = getattr(owner, name, None)
            if frames is not None:
                return np.asarray(frames)
    return None


def _mjcf(args, robot, label):
    from ..export import links_for, to_mjcf

    if args.input is not None:
        raise UsageError("--format mjcf exports the robot itself; it takes no --input.")
    try:
        text = to_mjcf(robot, links_per_gap=args.links_per_gap, joint=args.joint, damping=args.damping)
    except ValueError as e:
        raise UsageError(f"{label}: {e}") from None
    links = args.links_per_gap or links_for(robot)
    with AtomicFile(args.output) as out:
        out.write(text)
    print(
        f"wrote {label} as a MuJoCo model to {args.output} ({links} link(s) per disk spacing, "
        f"{args.joint} joints); actuators tension_<i> take tendon tensions [N], displacement_<i> "
        "displacements [m]."
    )
    return 0


def _poses(args, robot, preset, label):
    from ..export import poses_csv, poses_document

    if args.input is None:
        raise UsageError(f"--format {args.format} needs --input CASES.json (the cases to solve).")
    num, cases = read_cases(args.input, robot, preset, label)
    if num == 0:
        raise UsageError(f"{str(args.input)!r} has no cases.")
    phi = actuation(robot, preset, cases, label)
    with AtomicFile(args.output) as out:
        print(f"Solving {num} case(s) of {label} (compiles first)...", flush=True)
        sol = solve_batch(robot, phi, chunk_size=args.chunk_size, workers=args.workers)
        frames = disk_frames(sol.outputs)
        if frames is None:
            raise UsageError(f"{label} has no disk frames to export.")
        converged = np.asarray(sol.converged)
        if args.format == "poses-csv":
            out.write(poses_csv(frames, converged))
        else:
            import json

            json.dump(poses_document(frames, converged), out, indent=1, allow_nan=False)
            out.write("\n")
    print(f"wrote the poses of {frames.shape[1]} disks x {num} case(s) of {label} to {args.output}")
    failed = np.flatnonzero(~converged)
    if failed.size:
        listed = ", ".join(map(str, failed[:MAX_ERRORS])) + (", ..." if failed.size > MAX_ERRORS else "")
        print(
            f"{PROG} export: warning: {failed.size} case(s) did not converge (cases {listed}); "
            "their poses are the last iterate, marked converged = 0 / false.",
            file=sys.stderr,
        )
    return 0


def run(args) -> int:
    robot, preset, label = robot_of(args.robot)
    if args.format == "mjcf":
        return _mjcf(args, robot, label)
    return _poses(args, robot, preset, label)


def add_parser(sub, fmt) -> None:
    p = sub.add_parser(
        "export",
        help="write a robot as a MuJoCo model (MJCF), or solved disk poses as CSV / JSON",
        description=fill(
            "--format mjcf: write ROBOT (a tendon rod robot: rao2021, rao2021_small, ftdcr_v4 "
            "or a robot file of one) as a MuJoCo model: a body per disk, joints with the "
            "backbone's bending and torsion stiffness, spatial tendons through the holes, one "
            "actuator per tendon (control = tension [N], or for ftdcr_v4's elastic cables the "
            "displacement [m]). --format poses-csv / "
            "poses-json: solve the cases of CASES.json (the keys of `solve`) and write every "
            "disk's pose as position x y z [m] and quaternion qx qy qz qw (ROS PoseArray "
            "order, scalar last), base disk first; any robot."
        ),
        epilog=(
            "poses-csv columns: case,disk,converged,x_m,y_m,z_m,qx,qy,qz,qw\n"
            'poses-json: {"format": "jaxcontinuum-poses", "cases": [{"case", "converged",\n'
            '  "header": {"frame_id": "base"}, "poses": [{"position": {x, y, z},\n'
            '  "orientation": {x, y, z, w}}, ...]}, ...]}\n\n' + UNITS
        ),
        formatter_class=fmt,
    )
    add_robot(p)
    p.add_argument("--format", "-f", required=True, choices=FORMATS, help="what to write")
    p.add_argument("--output", "-o", required=True, metavar="FILE", help="the file to write")
    p.add_argument("--input", "-i", default=None, metavar="CASES.json", help="the cases (poses formats)")
    p.add_argument(
        "--links-per-gap",
        type=positive_int,
        default=None,
        metavar="N",
        help="mjcf: rigid links per disk spacing; more approach the rod model (default: enough for 20 links)",
    )
    p.add_argument(
        "--joint",
        choices=("hinge", "ball"),
        default="hinge",
        help="mjcf: three hinges per link (bending and torsion stiffness) or one ball joint (default: %(default)s)",
    )
    p.add_argument(
        "--damping",
        type=positive_float,
        default=0.01,
        metavar="SECONDS",
        help="mjcf: joint damping as a time constant, damping = stiffness x this (default: %(default)s)",
    )
    add_batching(p, 64, "poses: cases per compiled batch")
    p.set_defaults(run=run)
