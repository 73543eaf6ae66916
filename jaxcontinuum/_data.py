"""Motion-capture recordings: reading, checking and describing them.

Two CSV formats are read (one row per quasi-static sample, a header row first):

- **opencr** (the `opencr-mujoco` sysid files): `timestamp` [s], `pattern_label` (text),
  `servo_<id>_mm` (one column per tendon, in tendon order, tendon displacement [mm],
  positive = pulled), `tip_x`, `tip_y`, `tip_z` [mm] (marker, base frame).
- **generic**: `input_0 ... input_{k-1}` (the actuation in SI units, e.g. tendon
  displacements [m]), `x`, `y`, `z` [m] (measured point), optional `pattern` (text) and
  `time` [s].

`load_motion_csv` detects the format from the header, converts to SI and checks:
missing or unexpected columns (`ValueError` naming them), non-numeric cells, rows with
NaN/empty cells (skipped and reported in `MotionData.skipped_rows`), and units: a robot's
marker is within a few metres of its base, so a median distance above 10 m (e.g. a file
in micrometres, or a tip 1000 times too far) or, for a file declared in mm, below 1 mm
(a file already in metres) is a unit mistake and raises `ValueError` saying so.
"""

import csv
import dataclasses
import re
import warnings
from pathlib import Path

import numpy as np


@dataclasses.dataclass
class MotionData:
    """A recording, in SI units.

    - `inputs` (N, k): actuation per sample (tendon displacements [m] for opencr).
    - `points` (N, 3): measured marker positions [m].
    - `patterns` (N,): pattern label per sample (str; "" if none).
    - `times` (N,): timestamps [s] (NaN if none).
    - `columns`: the input column names, in order.
    - `skipped_rows`: 1-based data-row numbers of the skipped (NaN) rows.
    - `format`: "opencr" or "generic".
    """

    inputs: np.ndarray
    points: np.ndarray
    patterns: np.ndarray
    times: np.ndarray
    columns: list
    skipped_rows: list
    format: str

    def __len__(self):
        return self.inputs.shape[0]

    def subset(self, index) -> "MotionData":
        index = np.asarray(index)
        return dataclasses.replace(
            self,
            inputs=self.inputs[index],
            points=self.points[index],
            patterns=self.patterns[index],
            times=self.times[index],
        )


_SERVO = re.compile(r"^servo_(\d+)_mm$")
_INPUT = re.compile(r"^input_(\d+)$")


def _check_units(points, fmt, path):
    dist = np.median(np.linalg.norm(points, axis=-1))
    if dist > 10.0:
        raise ValueError(
            f"{path}: the measured points are a median {dist:.4g} m from the base, about "
            f"{dist / 0.2:.0f} times a robot's length: a unit mistake (a file in "
            "micrometres, or metres written as millimetres?). "
            + ("opencr files give tip_x/y/z in mm." if fmt == "opencr" else "generic files give x/y/z in m.")
        )
    if dist < 1e-3:
        raise ValueError(
            f"{path}: the measured points are a median {dist:.3g} m from the base, less than "
            "1 mm: a unit mistake (a file in metres read as millimetres?). "
            + ("opencr files give tip_x/y/z in mm." if fmt == "opencr" else "generic files give x/y/z in m.")
        )


def load_motion_csv(path, num_inputs: int | None = None, verbose: bool = True) -> MotionData:
    """Read an opencr or generic motion-capture CSV (module docstring), in SI units.

    **Arguments:**

    - `path`: the CSV file.
    - `num_inputs`: the number of actuation columns the robot needs (e.g. 9 tendons);
      a different count raises `ValueError`.
    - `verbose`: warn about skipped rows.

    **Returns:** a `MotionData`.
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such file.")
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty file.")
    header = [h.strip() for h in rows[0]]
    body = rows[1:]
    if any(_SERVO.match(h) for h in header) or "tip_x" in header:
        fmt = "opencr"
        inputs = [h for h in header if _SERVO.match(h)]
        point_cols = ["tip_x", "tip_y", "tip_z"]
        known = {"timestamp", "pattern_label", *inputs, *point_cols}
        pattern_col, time_col, scale = "pattern_label", "timestamp", 1e-3
    else:
        fmt = "generic"
        inputs = sorted((h for h in header if _INPUT.match(h)), key=lambda h: int(h[6:]))
        expect = [f"input_{i}" for i in range(len(inputs))]
        if inputs != expect:
            raise ValueError(
                f"{path}: input columns must be input_0..input_{len(inputs) - 1} without gaps, got {inputs}."
            )
        point_cols = ["x", "y", "z"]
        known = {"time", "pattern", *inputs, *point_cols}
        pattern_col, time_col, scale = "pattern", "time", 1.0
    missing = [c for c in point_cols if c not in header]
    if not inputs:
        missing.append("servo_<id>_mm columns" if fmt == "opencr" else "input_<i> columns")
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing} ({fmt} format; see jaxcontinuum._data).")
    extra = [h for h in header if h not in known]
    if extra:
        raise ValueError(
            f"{path}: unexpected column(s) {extra} for the {fmt} format (columns: "
            + (
                "timestamp, pattern_label, servo_<id>_mm..., tip_x, tip_y, tip_z"
                if fmt == "opencr"
                else "input_0..input_{k-1}, x, y, z, optional pattern, time"
            )
            + ")."
        )
    if len(set(header)) != len(header):
        raise ValueError(f"{path}: duplicate column names in {header}.")
    if num_inputs is not None and len(inputs) != num_inputs:
        raise ValueError(f"{path}: {len(inputs)} input columns, but the robot has {num_inputs} ({inputs}).")
    col = {h: i for i, h in enumerate(header)}
    num_cols = [col[c] for c in inputs + point_cols]
    values, patterns, times, skipped = [], [], [], []
    for k, row in enumerate(body, start=1):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise ValueError(f"{path}: data row {k} has {len(row)} cells for {len(header)} columns.")
        try:
            vals = [float(row[i]) if row[i].strip() else np.nan for i in num_cols]
        except ValueError as e:
            raise ValueError(f"{path}: data row {k}: non-numeric cell ({e}).") from None
        if not np.all(np.isfinite(vals)):
            skipped.append(k)
            continue
        values.append(vals)
        patterns.append(row[col[pattern_col]] if pattern_col in col else "")
        t = row[col[time_col]] if time_col in col else ""
        times.append(float(t) if t.strip() else np.nan)
    if skipped and verbose:
        warnings.warn(
            f"{path}: skipped {len(skipped)} row(s) with NaN or empty cells: data rows {skipped[:20]}"
            + (" ..." if len(skipped) > 20 else ""),
            stacklevel=2,
        )
    if not values:
        raise ValueError(f"{path}: no valid data rows.")
    arr = np.asarray(values, float)
    k = len(inputs)
    points = arr[:, k:] * scale
    _check_units(points, fmt, path)
    return MotionData(
        inputs=arr[:, :k] * scale,
        points=points,
        patterns=np.asarray(patterns, dtype=object),
        times=np.asarray(times, float),
        columns=inputs,
        skipped_rows=skipped,
        format=fmt,
    )


def pattern_family(label: str) -> str:
    """A coarse family of an opencr pattern label: `rep1_all3_spiral_dir60_hold` ->
    `all3_spiral`, `rep1_tendon0_id4_pull` -> `tendon_pull`, `rep2_seg1_dir120` -> `seg1`."""
    s = re.sub(r"^rep\d+_", "", str(label))
    s = re.sub(r"_hold$", "", s)
    s = re.sub(r"_dir\d+", "", s)
    s = re.sub(r"tendon\d+_id\d+_", "tendon_", s)
    return s


def motion_direction(inputs, patterns=None, smoothing: float = 0.05e-3, memory: bool = False) -> np.ndarray:
    """The direction of the last motion of every actuator, for friction hysteresis, per
    column (+1 pulling, -1 releasing), 0 for the first sample of a recording; a change of
    pattern label is *not* a reset (the robot moves on from where it was); rows must be in
    recorded order.

    - `memory=False`: `s_t = tanh((u_t - u_{t-1}) / smoothing)`, the last step alone (an
      actuator that holds still has `s = 0`, no friction).
    - `memory=True`: a friction state that remembers (the exponential, Dahl-type law):
      `s_t = sign(du) + (s_{t-1} - sign(du)) exp(-|du| / smoothing)`, `du = u_t - u_{t-1}`.
      A motion of a few `smoothing` saturates it at +-1; an actuator that holds still
      keeps its state (static friction holds the cable where the last motion left it); a
      reversal sweeps it through 0 after `ln 2 smoothing` of travel.

    **Arguments:** `inputs` (N, k) [m], `patterns` unused but accepted for symmetry,
    `smoothing` [m] (default 0.05 mm, about 3 servo counts of the opencr data), `memory`.
    """
    u = np.asarray(inputs, float)
    du = np.zeros_like(u)
    du[1:] = u[1:] - u[:-1]
    if not memory:
        return np.tanh(du / smoothing)
    s = np.zeros_like(u)
    sign = np.sign(du)
    decay = np.exp(-np.abs(du) / smoothing)
    for t in range(1, u.shape[0]):
        s[t] = sign[t] + (s[t - 1] - sign[t]) * decay[t]
    return s


def select_samples(points, n: int, method: str = "even") -> np.ndarray:
    """Indices (sorted, unique) of `n` rows of a recording to fit on.

    - `"even"`: evenly spaced along the recording (every pattern, in proportion to its
      length).
    - `"spread"`: half of them evenly spaced, the rest chosen greedily, each the row whose
      measured point is farthest from every row chosen so far (farthest-point sampling,
      deterministic). Recordings spend most rows near the straight pose, so evenly spaced
      rows hold few of the largest deflections; this covers the measured workspace out to
      its edges as well.

    **Arguments:** `points` (N, 3) measured points (any unit), `n` (>= 1; all rows if
    `n >= N`), `method` as above.
    """
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[0] == 0:
        raise ValueError(f"select_samples needs a non-empty (N, 3) array of points, got shape {p.shape}.")
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
        raise ValueError(f"select_samples: n must be an integer >= 1, got {n!r}.")
    if method not in ("even", "spread"):
        raise ValueError(f"select_samples: method must be 'even' or 'spread', got {method!r}.")
    total = p.shape[0]
    if n >= total:
        return np.arange(total)
    if method == "even":
        return np.unique(np.linspace(0, total - 1, n).astype(int))
    chosen = list(np.unique(np.linspace(0, total - 1, max((n + 1) // 2, 1)).astype(int)))
    dist = np.min(np.linalg.norm(p[:, None, :] - p[None, chosen, :], axis=-1), axis=1)
    while len(chosen) < n:
        i = int(np.argmax(dist))
        chosen.append(i)
        dist = np.minimum(dist, np.linalg.norm(p - p[i], axis=-1))
    return np.sort(np.asarray(chosen))
