"""The `jaxcontinuum` command line: solve load cases, sample workspaces, list presets.

Every command works in float64 and SI units (m, N, N m); plots are in mm. Input is
validated in full before anything is compiled or solved, so a bad file fails in a second
with every problem listed, not after a minute of compilation; outputs are written to a
temporary file in the target directory and renamed into place, so a file at the output
path is always complete.

Exit status: 0 on success (including solves that did not converge: they are reported per
case), 2 for invalid arguments, input or output paths (or a failed write), 130 if
interrupted (Ctrl-C), 143 if terminated (SIGTERM); an interrupted or terminated run leaves
no partial or temporary file.

Layout: one module per command (`solve`, `workspace`, `draw`, `view`, `ik`
with `optimise-trajectory`, `calibrate`, `robot`, `export`, `presets`), each with `add_parser` and
`run`; `_adapters/` says how each model plugs in (one registration per model); `_io`
reads cases and writes outputs; the library's `enable_cache` turns its persistent caches
on for every run.
"""

import argparse
import signal
import sys
import threading
from collections.abc import Sequence

import jax

from .. import __version__
from .._cache import enable_cache
from . import calibrate, draw, export, ik, presets, robot, solve, view, workspace
from ._args import fill, UNITS
from ._errors import PROG, UsageError


def _parser() -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Mechanics of continuum robots: equilibrium solves and workspaces.",
        epilog=fill(
            "Each run compiles the batched solver once before solving (about a minute on "
            "two CPU cores); inputs and output paths are checked before that."
        )
        + "\n\nexit status: 0 on success (cases that did not converge are reported in the "
        "output),\n2 for invalid arguments, input or output paths.\n\n" + UNITS,
        formatter_class=fmt,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    # In the order `--help` lists them.
    for command in (solve, workspace, draw, view, ik, calibrate, robot, export, presets):
        command.add_parser(sub, fmt)
    return parser


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread so that every open output is cleaned up."""


def _terminate(signum, frame):
    raise _Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line with `argv` (default: `sys.argv[1:]`); returns the exit status."""
    # SIGTERM's default ends the process at once, leaving temporary files behind; as an
    # exception it unwinds through the writers' clean-up. Python runs the handler between
    # bytecodes, so a compilation in progress finishes first.
    if threading.current_thread() is not threading.main_thread():
        return _main(argv)
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return _main(argv)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _main(argv: Sequence[str] | None) -> int:
    # Before any array is made: the solver's tolerances (1e-9) need float64.
    jax.config.update("jax_enable_x64", True)
    enable_cache()
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version and usage errors; return, don't exit
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    try:
        return args.run(args)
    except UsageError as e:
        print(f"{PROG} {args.command}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # e.g. a full disk while writing; the temporary file is gone
        print(f"{PROG} {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG} {args.command}: interrupted; nothing written.", file=sys.stderr)
        return 130
    except _Terminated:
        print(f"{PROG} {args.command}: terminated; nothing written.", file=sys.stderr)
        return 143
