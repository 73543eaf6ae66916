"""`jaxcontinuum calibrate ROBOT --train TRAIN.csv --val VAL.csv --out DIR`.

`calibrate_command` fits a robot that has a calibration description (an adapter with a
`calibration`: its mounted model, parameters with priors and bounds, and how a recording
becomes its actuation) to a motion-capture CSV (`jaxcontinuum._data.load_motion_csv`:
opencr or generic format), and writes to `DIR`:

- `robot.toml`: the fitted robot (`jaxcontinuum.io.save_robot`),
- `report.json`: `train_rmse_mm`, `val_rmse_mm` (mean-offset aligned, the opencr metric),
  the same in % of the robot length, raw RMSE, `values`, `std_errors`, `initial`,
  `unidentifiable`, `per_pattern_mm`, sample counts, skipped rows, iterations, seconds,
- `tip_trajectory.png` (measured and predicted tip along the samples, x/y/z) and
  `error_histogram.png` (per-sample aligned error, train and val).
"""

import json
import os
import tempfile
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .. import io
from .._calibrate import calibrate
from .._data import load_motion_csv, pattern_family, select_samples
from .._files import check_writable, WriteError
from ._adapters import ADAPTERS
from ._args import add_robot, fill, positive_float, positive_int, UNITS
from ._errors import UsageError

# The files a calibration writes into its output directory (module docstring).
OUTPUTS = ("robot.toml", "report.json", "tip_trajectory.png", "error_histogram.png")


def _calibratable() -> tuple:
    """The robots `calibrate` accepts: those whose adapter has a `calibration`."""
    return tuple(name for name, a in ADAPTERS.items() if a.calibration is not None)


def _subsample(data, max_samples, select="even"):
    if max_samples is None or len(data) <= max_samples:
        return np.arange(len(data))
    return select_samples(data.points, max_samples, select)


def mapping_names(robot: str) -> list[str]:
    """The values `calibrate_command(robot, ..., mapping=...)` accepts: `"given"` and the
    robot's other candidate numberings of its servo columns, then the two searches."""
    return sorted(_named_mappings(robot)) + ["search", "search_segments"]


def _named_mappings(robot: str) -> dict:
    """Every named numbering: the whole-robot ones and the per-segment ones."""
    candidates_fn = ADAPTERS[robot].calibration.mappings
    return {**candidates_fn(per_segment=False), **candidates_fn(per_segment=True)}


def calibrate_command(
    robot: str,
    train: str | Path,
    out: str | Path,
    val: str | Path | None = None,
    *,
    friction: bool = True,
    gravity: bool = False,
    internal_friction: bool = False,
    max_samples: int | None = None,
    select: str = "even",
    max_iterations: int = 65,
    time_limit: float | None = 540.0,
    loss: str = "linear",
    verbose: bool = True,
    mapping: str = "given",
    mapping_samples: int | None = None,
    mapping_iterations: int = 3,
) -> dict:
    """Calibrate `robot` (a robot whose adapter has a `calibration`) on `train`, evaluate on `val`, write
    the robot file, `report.json` and plots to `out` (module docstring).

    **Arguments:** `friction`: fit the friction-hysteresis law (else friction is 0);
    `gravity`: give the backbone its weight and fit the gravity vector (see the robot's
    calibration description, e.g. `ftdcr_v4_calibration(gravity=True)`);
    `internal_friction`: also fit friction at the disks inside the robot (e.g.
    `ftdcr_v4_calibration(internal_friction=True)`; needs `friction`);
    `max_samples`: fit on at most this many training samples, chosen by `select`
    (`select_samples`: `"even"`, evenly spaced along the recording, or `"spread"`, half of
    them spread over the measured workspace; the friction directions are computed on the
    full recording first; all validation samples are evaluated); `max_iterations`, `time_limit` [s], `loss`: passed
    to `calibrate`. `mapping`: how the servo columns drive the model's tendons: `"given"`
    (the data's column order), a candidate name of the robot's mappings (for ftdcr_v4:
    `"mirrored"`, or `"mirrored_0"`, ... per segment), `"search"` (fit each of `given` and
    `mirrored` briefly, `mapping_iterations` LM iterations on `mapping_samples` training
    samples (default: the fit's own samples, which reuses its compiled solve), and keep the one with the lowest training error) or `"search_segments"` (the
    same over the 8 per-segment senses); the report's `mapping` holds every candidate's
    error.

    **Returns:** the report dictionary. Raises `ValueError` for an unknown robot or bad
    data (see `load_motion_csv`).
    """
    if select not in ("even", "spread"):
        raise ValueError(f"select must be 'even' or 'spread', got {select!r}.")
    if robot not in _calibratable():
        raise ValueError(
            f"no calibration description for {robot!r}; calibratable robots: {', '.join(_calibratable())}."
        )
    cal = ADAPTERS[robot].calibration
    describe, to_loads, num_inputs, length = cal.describe, cal.loads, cal.num_inputs, cal.length
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tr = load_motion_csv(train, num_inputs=num_inputs)
    va = load_motion_csv(val, num_inputs=num_inputs) if val is not None else None
    system, params, bounds, scales = describe(friction=friction, gravity=gravity, internal_friction=internal_friction)
    take = lambda phi, i: jax.tree_util.tree_map(lambda x: jnp.asarray(x)[i], phi)
    itr = _subsample(tr, max_samples, select)
    loads_tr = to_loads(tr, friction)
    loads_va = to_loads(va, friction) if va is not None else None
    candidates_fn, permute = cal.mappings, cal.permute
    every = _named_mappings(robot)
    mapping_report = None
    if mapping in ("search", "search_segments"):
        cands = candidates_fn(per_segment=mapping == "search_segments")
        ims = itr if mapping_samples is None else _subsample(tr, mapping_samples, select)
        errors = {}
        for name, perm in cands.items():
            r = calibrate(
                system,
                take(permute(loads_tr, perm), ims),
                tr.points[ims],
                params,
                bounds=bounds,
                scales=scales,
                max_iterations=mapping_iterations,
                verbose=False,
            )
            errors[name] = {
                "permutation": perm.tolist(),
                "train_rmse_mm": r.train_rmse_mm,
                "converged": int(np.sum(r.converged_train)),
                "samples": int(len(ims)),
            }
            if verbose:
                print(
                    f"mapping {name!r} {perm.tolist()}: train RMSE {r.train_rmse_mm:.2f} mm after "
                    f"{r.num_iterations} iterations on {len(ims)} samples"
                )
        chosen = min(errors, key=lambda k: errors[k]["train_rmse_mm"])
        mapping_report = {
            "chosen": chosen,
            "candidates": errors,
            "note": f"{mapping_iterations} LM iterations on {len(ims)} samples each",
        }
        perm = cands[chosen]
    elif mapping in every:
        perm = every[mapping]
        mapping_report = {"chosen": mapping, "candidates": {mapping: {"permutation": perm.tolist()}}}
    else:
        raise ValueError(f"mapping must be 'search', 'search_segments' or one of {sorted(every)}, got {mapping!r}.")
    loads_tr = permute(loads_tr, perm)
    phi_tr = take(loads_tr, itr)
    val_pair = None
    if va is not None:
        val_pair = (permute(loads_va, perm), va.points)
    res = calibrate(
        system,
        phi_tr,
        tr.points[itr],
        params,
        bounds=bounds,
        scales=scales,
        val=val_pair,
        patterns=[pattern_family(p) for p in tr.patterns[itr]],
        val_patterns=None if va is None else [pattern_family(p) for p in va.patterns],
        max_iterations=max_iterations,
        time_limit=time_limit,
        loss=loss,
        verbose=verbose,
    )
    io.save_robot(res.system.model, out / "robot.toml", kind=robot)
    lm = 1e3 * float(length)
    report = {
        "robot": robot,
        "train_file": str(train),
        "val_file": None if val is None else str(val),
        "num_train": int(len(itr)),
        "num_train_available": len(tr),
        "num_val": None if va is None else len(va),
        "skipped_rows": {"train": tr.skipped_rows, "val": None if va is None else va.skipped_rows},
        "friction": friction,
        "gravity": gravity,
        "internal_friction": internal_friction,
        "select": select,
        "metric": "Euclidean tip RMSE after removing the mean offset (opencr-mujoco)",
        "train_rmse_mm": res.train_rmse_mm,
        "val_rmse_mm": res.val_rmse_mm,
        "train_rmse_percent_length": 100 * res.train_rmse_mm / lm,
        "val_rmse_percent_length": None if res.val_rmse_mm is None else 100 * res.val_rmse_mm / lm,
        "train_rmse_raw_mm": res.train_rmse_raw_mm,
        "values": {k: np.asarray(v).tolist() for k, v in res.values.items()},
        "std_errors": {k: np.asarray(v).tolist() for k, v in res.std_errors.items()},
        "initial": {k: np.asarray(v).tolist() for k, v in res.initial.items()},
        "unidentifiable": res.unidentifiable,
        "per_pattern_mm": res.per_pattern_mm,
        "converged_train": int(np.sum(res.converged_train)),
        "converged_val": None if res.converged_val is None else int(np.sum(res.converged_val)),
        "mapping": mapping_report,
        "iterations": res.num_iterations,
        "seconds": res.seconds,
    }
    (out / "report.json").write_text(json.dumps(report, indent=2, default=float))
    _plots(out, tr.points[itr], res.predicted_train, None if va is None else va.points, res.predicted_val)
    return report


def _plots(out, meas_tr, pred_tr, meas_va, pred_va):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def aligned(pred, meas):
        return pred - (pred - meas).mean(axis=0)

    sets = [("train", meas_tr, pred_tr)] + ([("val", meas_va, pred_va)] if meas_va is not None else [])
    fig, axes = plt.subplots(3, len(sets), figsize=(6 * len(sets), 7), squeeze=False, sharex="col")
    for c, (name, meas, pred) in enumerate(sets):
        p = aligned(pred, meas)
        for r, ax_name in enumerate("xyz"):
            ax = axes[r, c]
            ax.plot(1e3 * meas[:, r], "k.", ms=2, label="measured")
            ax.plot(1e3 * p[:, r], "r-", lw=0.8, label="predicted (mean-offset aligned)")
            ax.set_ylabel(f"tip {ax_name} [mm]")
        axes[0, c].set_title(name)
        axes[-1, c].set_xlabel("sample")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "tip_trajectory.png", dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for name, meas, pred in sets:
        e = 1e3 * np.linalg.norm(aligned(pred, meas) - meas, axis=-1)
        ax.hist(e, bins=40, alpha=0.6, label=name)
    ax.set_xlabel("tip error [mm]")
    ax.set_ylabel("samples")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "error_histogram.png", dpi=100)
    plt.close(fig)


def run(args) -> int:
    calibratable = _calibratable()
    if args.robot not in calibratable:
        raise UsageError(
            f"no calibration description for {args.robot!r}; calibratable robots: {', '.join(calibratable)}."
        )
    # Every input is read and checked before the (long) fit: a bad file fails in a second.
    num_inputs = ADAPTERS[args.robot].calibration.num_inputs
    mappings = mapping_names(args.robot)
    if args.mapping not in mappings:
        raise UsageError(f"--mapping must be one of {', '.join(mappings)} for {args.robot}, got {args.mapping!r}.")
    for path in (args.train, args.val):
        if path is None:
            continue
        try:
            load_motion_csv(path, num_inputs=num_inputs, verbose=False)
        except ValueError as e:
            raise UsageError(str(e)) from None
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"cannot write to {args.out!r}: it is a file, not a directory.")
    parent = out.resolve().parent
    if not parent.is_dir():
        raise UsageError(f"cannot write to {args.out!r}: directory {str(parent)!r} does not exist.")
    for name in OUTPUTS if out.is_dir() else ():  # refused now, not after the fit: a device, FIFO or directory there
        try:
            check_writable(out / name)
        except WriteError as e:
            raise UsageError(str(e)) from None
    # The results go to a temporary directory beside DIR and are moved into DIR only when
    # all of them are written: an interrupted or failed fit leaves nothing half-written.
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    except OSError as e:
        raise UsageError(f"cannot write to {args.out!r}: {e.strerror}.") from None
    try:
        try:
            report = calibrate_command(
                args.robot,
                args.train,
                tmp,
                args.val,
                friction=not args.no_friction,
                gravity=args.gravity,
                internal_friction=args.internal_friction,
                max_samples=args.samples,
                select=args.select,
                max_iterations=args.iterations,
                time_limit=args.time_limit,
                loss=args.loss,
                verbose=True,
                mapping=args.mapping,
            )
        except ValueError as e:
            raise UsageError(str(e)) from None
        out.mkdir(exist_ok=True)
        for f in sorted(tmp.iterdir()):
            os.replace(f, out / f.name)
    finally:
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()
    val = report.get("val_rmse_mm")
    print(
        f"train RMSE {report['train_rmse_mm']:.2f} mm"
        + ("" if val is None else f", validation RMSE {val:.2f} mm")
        + f" (after removing the mean offset); wrote {', '.join(sorted(p.name for p in out.iterdir()))} to {args.out}"
    )
    return 0


def add_parser(sub, fmt) -> None:
    p = sub.add_parser(
        "calibrate",
        help="fit a robot's parameters to motion-capture data",
        description=fill(
            "Fit the stiffness, friction, pretension and geometry parameters of ROBOT to a "
            "motion-capture recording (TRAIN.csv) by Levenberg-Marquardt through the "
            "equilibrium (implicit function theorem), evaluate on VAL.csv, and write to DIR: "
            "robot.toml (the fitted robot, usable as ROBOT elsewhere), report.json "
            "(train_rmse_mm, val_rmse_mm after removing the mean offset, fitted values and "
            "their standard errors, unidentifiable parameters, per-pattern errors) and PNG "
            "plots (measured against predicted tip, error histogram)."
        ),
        epilog="""\
ROBOT: a robot with a calibration description (its parameters, priors and bounds):
  ftdcr_v4  the 3-segment, 9-tendon FTDCR v4 of the opencr data set

CSV formats (the format is told by the header):
  opencr:  servo_<id>_mm columns (tendon displacements [mm], in tendon order),
           tip_x, tip_y, tip_z [mm], optional timestamp and pattern_label
  generic: input_0 ... input_<k-1> (displacements [m]), x, y, z [m], optional
           time [s] and pattern
Rows with NaN are skipped and reported; missing or extra columns and positions that look
1000 times off (a unit mistake) are refused.

"""
        + UNITS,
        formatter_class=fmt,
    )
    add_robot(p, help="a calibratable preset (see below)")
    p.add_argument("--train", required=True, metavar="TRAIN.csv", help="the recording to fit")
    p.add_argument("--val", default=None, metavar="VAL.csv", help="a recording to evaluate on (optional)")
    p.add_argument("--out", "-o", required=True, metavar="DIR", help="output directory (created if missing)")
    p.add_argument(
        "--samples",
        type=positive_int,
        default=None,
        metavar="N",
        help="fit on at most N training samples, chosen by --select (default: all)",
    )
    p.add_argument(
        "--select",
        choices=("even", "spread"),
        default="even",
        help="which N: evenly spaced along the recording, or half of them evenly "
        "spaced and half spread over the measured workspace, out to its "
        "largest deflections (default: %(default)s)",
    )
    p.add_argument(
        "--iterations",
        type=positive_int,
        default=65,
        metavar="K",
        help="Levenberg-Marquardt iterations at most (default: %(default)s; a "
        "96-sample ftdcr_v4 fit takes about 5 min for them on 2 cores, and "
        "--time-limit stops a longer one)",
    )
    p.add_argument(
        "--time-limit",
        type=positive_float,
        default=540.0,
        metavar="SECONDS",
        help="stop the fit after this wall time [s] (default: %(default)s)",
    )
    p.add_argument(
        "--loss",
        choices=("linear", "huber", "cauchy"),
        default="linear",
        help="least-squares loss; huber and cauchy down-weight outliers (default: %(default)s)",
    )
    p.add_argument(
        "--no-friction", action="store_true", help="fit without the tendon friction-hysteresis model (friction 0)"
    )
    p.add_argument(
        "--internal-friction",
        action="store_true",
        help="also fit capstan friction at the disks inside the robot, per radian of bend (needs the friction model)",
    )
    p.add_argument(
        "--gravity",
        action="store_true",
        help="give the backbone its weight (ftdcr_v4: the source's effective density) "
        "and fit the gravity vector [m/s^2, base frame], starting at 0",
    )
    p.add_argument(
        "--mapping",
        default="given",
        metavar="MAPPING",
        help="how the recording's servo columns drive the model's tendons: 'given' "
        "(column order as recorded), another numbering of the robot's (for "
        "ftdcr_v4: 'mirrored', or 'mirrored_0' .. per segment), or 'search' / "
        "'search_segments' (fit each candidate briefly and keep the best; the "
        "report's 'mapping' lists their errors) (default: %(default)s)",
    )
    p.set_defaults(run=run)
