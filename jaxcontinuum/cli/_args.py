"""Argument types and the help texts several commands share."""

import argparse
import textwrap

import numpy as np


def int_at_least(minimum: int, what: str, maximum: int | None = None):
    """An argument type: an integer >= `minimum` (and <= `maximum`), else `what` is expected."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:  # also a number of more than 4300 digits
            shown = text if len(text) <= 40 else text[:37] + "..."
            raise argparse.ArgumentTypeError(f"expected {what}, got {shown!r}") from None
        if value < minimum or (maximum is not None and value > maximum):
            raise argparse.ArgumentTypeError(f"expected {what}, got {value}")
        return value

    return parse


positive_int = int_at_least(1, "a positive integer")
# Stored in workspace.npz as an int64, which np.load reads without pickle.
MAX_SEED = 2**63 - 1
seed = int_at_least(0, "an integer in [0, 2**63 - 1]", MAX_SEED)


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}") from None
    if not (value > 0 and np.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return value


ROBOT_HELP = "a preset robot (see `jaxcontinuum presets`) or a robot file, .toml or .json (see `jaxcontinuum robot`)"

UNITS = """\
caches: $JAXCONTINUUM_CACHE_DIR (default ~/.cache/jaxcontinuum; "" = off)

units: SI throughout, in the robot's base frame: lengths and positions in m (plots in mm),
forces in N, moments in N m, angles in rad, masses in kg; residuals are dimensionless.
All computation is float64."""


def fill(text: str) -> str:
    # The raw formatter keeps the epilogs' layout but does not wrap descriptions.
    return textwrap.fill(text, width=88)


WORKERS_HELP = (
    "batches solved at once, each in a thread (default: 1; 2 uses both cores of a "
    "2-core CPU; the results do not depend on it; experimental: XLA deadlocked once with "
    "2 on the snake model)"
)


def add_robot(p: argparse.ArgumentParser, help: str = ROBOT_HELP) -> None:
    """The positional ROBOT every command but `presets` takes."""
    p.add_argument("robot", metavar="ROBOT", help=help)


def add_batching(p: argparse.ArgumentParser, chunk_size: int, chunk_help: str) -> None:
    """`--chunk-size C` (default `chunk_size`) and `--workers W`, of the batched commands."""
    p.add_argument(
        "--chunk-size", type=positive_int, default=chunk_size, metavar="C", help=f"{chunk_help} (default: %(default)s)"
    )
    p.add_argument("--workers", type=positive_int, default=None, metavar="W", help=WORKERS_HELP)
