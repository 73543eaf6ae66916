"""`jaxcontinuum presets`: the robots usable as ROBOT, one line each."""

from ._adapters import ADAPTERS


def run(args) -> int:
    width = max(map(len, ADAPTERS))
    for name in sorted(ADAPTERS):
        print(f"{name:<{width}}  {ADAPTERS[name].summary}")
    return 0


def add_parser(sub, fmt) -> None:
    p = sub.add_parser(
        "presets",
        help="list the preset robots",
        description="List the preset robots usable as ROBOT, with a one-line description.",
    )
    p.set_defaults(run=run)
