"""`jaxcontinuum calibrate ROBOT --train TRAIN.csv --val VAL.csv --out DIR`: the logic.

`calibrate_command` fits a robot that has a calibration description (a preset listed in
`CALIBRATIONS`: its mounted model, parameters with priors and bounds, and how a recording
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
from pathlib import Path

import numpy as np

from ._data import select_samples


def _calibrations():
    from .presets._ftdcr_v4 import ftdcr_v4_calibration, ftdcr_v4_loads, LENGTH

    return {"ftdcr_v4": (ftdcr_v4_calibration, ftdcr_v4_loads, 9, LENGTH)}


def _mappings(robot):
    from .presets._ftdcr_v4 import ftdcr_v4_mappings, permute_loads

    return {"ftdcr_v4": (ftdcr_v4_mappings, permute_loads)}[robot]


CALIBRATIONS = ("ftdcr_v4",)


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
    candidates_fn, _ = _mappings(robot)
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
    """Calibrate `robot` (a name in `CALIBRATIONS`) on `train`, evaluate on `val`, write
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
    import jax
    import jax.numpy as jnp

    from . import io
    from ._calibrate import calibrate
    from ._data import load_motion_csv, pattern_family

    if select not in ("even", "spread"):
        raise ValueError(f"select must be 'even' or 'spread', got {select!r}.")
    table = _calibrations()
    if robot not in table:
        raise ValueError(f"no calibration description for {robot!r}; calibratable robots: {', '.join(CALIBRATIONS)}.")
    describe, to_loads, num_inputs, length = table[robot]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tr = load_motion_csv(train, num_inputs=num_inputs)
    va = load_motion_csv(val, num_inputs=num_inputs) if val is not None else None
    system, params, bounds, scales = describe(friction=friction, gravity=gravity,
                                              internal_friction=internal_friction)
    take = lambda phi, i: jax.tree_util.tree_map(lambda x: jnp.asarray(x)[i], phi)
    itr = _subsample(tr, max_samples, select)
    loads_tr = to_loads(tr, friction)
    loads_va = to_loads(va, friction) if va is not None else None
    candidates_fn, permute = _mappings(robot)
    every = _named_mappings(robot)
    mapping_report = None
    if mapping in ("search", "search_segments"):
        cands = candidates_fn(per_segment=mapping == "search_segments")
        ims = itr if mapping_samples is None else _subsample(tr, mapping_samples, select)
        errors = {}
        for name, perm in cands.items():
            r = calibrate(
                system, take(permute(loads_tr, perm), ims), tr.points[ims], params,
                bounds=bounds, scales=scales, max_iterations=mapping_iterations, verbose=False,
            )
            errors[name] = {"permutation": perm.tolist(), "train_rmse_mm": r.train_rmse_mm,
                            "converged": int(np.sum(r.converged_train)), "samples": int(len(ims))}
            if verbose:
                print(f"mapping {name!r} {perm.tolist()}: train RMSE {r.train_rmse_mm:.2f} mm after "
                      f"{r.num_iterations} iterations on {len(ims)} samples")
        chosen = min(errors, key=lambda k: errors[k]["train_rmse_mm"])
        mapping_report = {"chosen": chosen, "candidates": errors,
                          "note": f"{mapping_iterations} LM iterations on {len(ims)} samples each"}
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
        system, phi_tr, tr.points[itr], params, bounds=bounds, scales=scales,
        val=val_pair, patterns=[pattern_family(p) for p in tr.patterns[itr]],
        val_patterns=None if va is None else [pattern_family(p) for p in va.patterns],
        max_iterations=max_iterations, time_limit=time_limit, loss=loss, verbose=verbose,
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
