"""`jaxcontinuum robot ROBOT --output FILE`: a robot written as a robot description (TOML or
JSON) in the field's vocabulary, to read, edit and pass back as ROBOT."""

from pathlib import Path

from ._args import add_robot, fill
from ._errors import UsageError
from ._io import AtomicFile, robot as robot_of


def run(args) -> int:
    robot, preset, label = robot_of(args.robot)
    path = Path(args.output)
    if path.suffix.lower() not in (".toml", ".json"):
        raise UsageError(f"cannot tell the format of {args.output!r}: give a .toml or .json file name.")
    from ..io import robot_text

    try:
        # Before the output file is touched: e.g. a robot with custom functions fails here.
        text = robot_text(robot, path.suffix.lower().lstrip("."), kind=preset.name)
    except ValueError as e:
        raise UsageError(f"{label}: {e}") from None
    with AtomicFile(path) as out:
        out.write(text)
    print(f"wrote {label} to {args.output} (kind {preset.name!r}); edit it and pass it as ROBOT (docs: robot files).")
    return 0


def add_parser(sub, fmt) -> None:
    p = sub.add_parser(
        "robot",
        help="write a robot (a preset or a robot file) as a TOML or JSON robot description",
        description=fill(
            "Write ROBOT as a robot description (TOML or JSON, by the suffix): its segments, "
            "disks, tendons by name, tip body and gravity (or its family's own table), with "
            "the numerics options in [numerics], which can be edited and passed as ROBOT to "
            'any command. Quantities are in SI units or unit strings such as "200 mm"; '
            "reading the file back gives the same robot bit for bit."
        ),
        formatter_class=fmt,
    )
    add_robot(p)
    p.add_argument("--output", "-o", required=True, metavar="FILE", help="the .toml or .json file to write")
    p.set_defaults(run=run)
