"""`jaxcontinuum workspace ROBOT --samples N --out DIR`: sampled actuations, their tips
(`workspace.npz`) and a picture (`workspace.png`)."""

import time
from pathlib import Path

import jax
import numpy as np

from .._batch import compiled_chunk_size, iter_solve
from .._scheduling import check_workers
from .._sweep import Sharded
from ._adapters import ADAPTERS
from ._args import add_batching, add_robot, fill, int_at_least, positive_int, seed, UNITS
from ._errors import UsageError
from ._io import actuation, AtomicFile, format_seconds, Progress, robot as robot_of

# Samples per run, at most: every sample's actuation and tip are held in memory and
# written to workspace.npz, about 100 bytes per sample of a 6-tendon robot (1 GB here).
MAX_SAMPLES = 10_000_000


def npz_arrays(tips, actuations, key, converged, residual, iterations, label, seed) -> dict:
    """The arrays of workspace.npz, each of a plain dtype (no object arrays), so that
    `np.load` reads them without `allow_pickle`."""
    return {
        "tip_positions": np.asarray(tips, dtype=np.float64),
        "actuations": np.asarray(actuations, dtype=np.float64),
        "actuation_key": np.array(str(key)),
        "converged": np.asarray(converged, dtype=bool),
        "residual": np.asarray(residual, dtype=np.float64),
        "iterations": np.asarray(iterations, dtype=np.int64),
        "robot": np.array(str(label)),
        "seed": np.array(seed, dtype=np.int64),  # 0 <= seed < 2**63 (`_args.seed`)
    }


def run(args) -> int:
    from ..plot import draw_workspace  # matplotlib only for this command

    robot, preset, label = robot_of(args.robot)
    if preset.sample is None:
        raise UsageError(f"{label} has no actuation sampler; workspace is not available for it.")
    out_dir = Path(args.out)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"cannot create output directory {str(out_dir)!r}: {e.strerror}.") from None
    n = args.samples
    try:
        cases = preset.sample(robot, n, args.seed)
    except ValueError as e:
        raise UsageError(f"{label}: {e}") from None
    phi = actuation(robot, preset, cases, label)
    main_key = preset.case_keys[0].name

    tips = np.full((n, 3), np.nan)
    converged = np.zeros(n, dtype=bool)
    residual = np.full(n, np.inf)
    iterations = np.zeros(n, dtype=np.int64)
    # Shapes to draw: candidates spread over the (i.i.d.) samples, chosen up front so that
    # only their backbones are kept, not the full outputs of every sample.
    candidates = np.unique(np.linspace(0, n - 1, min(n, 4 * args.shapes)).round().astype(int))
    shapes = {}

    size = compiled_chunk_size(n, args.chunk_size, check_workers(args.workers))
    print(
        f"Sampling {n} actuations of {label} (seed {args.seed}; {preset.sample_help}), "
        f"batches of {size}; the first batch compiles, which takes a while.",
        flush=True,
    )
    with AtomicFile(out_dir / "workspace.npz", "wb") as npz, AtomicFile(out_dir / "workspace.png", "wb") as png:
        start = time.perf_counter()
        progress = Progress(n)
        # Every chunk is split over all local devices (one on a plain CPU machine).
        place = Sharded(jax.local_devices())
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
            **npz_arrays(tips, cases[main_key], main_key, converged, residual, iterations, label, args.seed),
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
        f"{format_seconds(elapsed)}; wrote {out_dir / 'workspace.npz'} and "
        f"{out_dir / 'workspace.png'}",
        flush=True,
    )
    return 0


def _epilog() -> str:
    lines = [
        f"  {name}: {ADAPTERS[name].sample_help}" for name in sorted(ADAPTERS) if ADAPTERS[name].sample is not None
    ]
    return (
        "Sampling, per robot:\n"
        + "\n".join(lines)
        + """

Writes, in DIR:
  workspace.npz  tip_positions (N, 3) [m], actuations (N, size) [unit of actuation_key],
                 actuation_key, converged (N,), residual (N,) [-], iterations (N,), robot, seed
  workspace.png  converged tip positions [mm] and a few robot shapes

"""
        + UNITS
    )


def add_parser(sub, fmt) -> None:
    p = sub.add_parser(
        "workspace",
        help="sample random actuations and map the reachable tip positions",
        description=fill(
            "Sample N random actuations of the robot, solve them in batches with "
            "progress, and write the tip positions [m] and a picture of the workspace [mm]."
        ),
        epilog=_epilog(),
        formatter_class=fmt,
    )
    add_robot(p)
    p.add_argument(
        "--samples",
        "-n",
        type=int_at_least(1, f"an integer in [1, {MAX_SAMPLES}]", MAX_SAMPLES),
        default=1000,
        metavar="N",
        help=f"number of sampled actuations, at most {MAX_SAMPLES:,} (all held in memory and "
        "written to workspace.npz, about 100 bytes each) (default: %(default)s)",
    )
    p.add_argument(
        "--seed",
        type=seed,
        default=0,
        metavar="S",
        help="random seed in [0, 2**63 - 1] (stored as int64); the same seed gives the same "
        "samples (default: %(default)s)",
    )
    p.add_argument("--out", "-o", required=True, metavar="DIR", help="output directory (created if missing)")
    add_batching(p, 128, "solves per compiled batch, one progress line each")
    p.add_argument(
        "--shapes",
        type=positive_int,
        default=5,
        metavar="K",
        help="robot shapes drawn in the picture (default: %(default)s)",
    )
    p.set_defaults(run=run)
