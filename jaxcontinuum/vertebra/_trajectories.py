"""Bio-inspired goal trajectories for the snake head (seed 003, section 3.1, Fig. 7).

The seed's motion-capture trajectories of a swimming racer snake (*Hierophis
viridiflavus*) are not published, so we generate trajectories of the same kind, with
every parameter explicit:

- `lateral_undulation`: the planar head trajectory of Fig. 7(a), a lateral swing in the
  `(x0, y0)` plane between two extrema (the seed optimised only the two extrema: "two
  maximum positions were sufficient");
- `head_trajectory_3d`: a head trajectory "in a volume" (Fig. 7(b), 241 points): a
  lateral undulation in x0 with a dorsal/ventral component in y0 at twice its frequency
  (the head pitches twice per lateral cycle, as in anguilliform swimming, where each
  lateral stroke lifts the head), i.e. a figure-of-eight Lissajous curve;
- `load_trajectory_csv`: a user's trajectory from a CSV file.

Goal points are tip coordinates in the base ("neck") frame [m]; the seed optimises the
tip's x0 and y0 only (eqs. 46-48), the height z0 follows from the robot.
"""

from pathlib import Path

import numpy as np


def lateral_undulation(amplitude: float = 0.05, num_points: int = 2, offset: float = 0.0):
    """Planar lateral undulation between two extrema (Fig. 7(a)).

    **Arguments:**

    - `amplitude`: lateral half-swing of the head along x0 [m] (default 50 mm, about a
      third of the 164 mm robot; the seed's snake swung its head by about a head-neck
      length peak to peak).
    - `num_points`: 2 gives the seed's two extrema `(+a, -a)`; more samples one full
      cycle `x = a cos(2 pi t)`, `t in [0, 1]`.
    - `offset`: constant dorsal/ventral position y0 [m].

    **Returns:** `(num_points, 2)` goal `(x0, y0)` [m].
    """
    if num_points < 2:
        raise ValueError(f"num_points must be >= 2, got {num_points}.")
    if num_points == 2:
        x = np.array([amplitude, -amplitude])
    else:
        x = amplitude * np.cos(2 * np.pi * np.linspace(0.0, 1.0, num_points))
    return np.stack([x, np.full_like(x, offset)], axis=1)


def head_trajectory_3d(
    num_points: int = 241,
    lateral_amplitude: float = 0.05,
    dorsal_amplitude: float = 0.015,
    cycles: float = 1.0,
    phase: float = 0.0,
):
    """A 3D-swimming head trajectory of `num_points` points (Fig. 7(b) style).

    `x0 = A sin(2 pi c t)`, `y0 = B sin(4 pi c t + phase)`, `t in [0, 1]`: lateral swing
    `A` (default 50 mm) and dorsal/ventral swing `B` (default 15 mm, the dorsal/ventral
    range of the robot being about half the lateral one, seed Fig. 6) at twice the
    lateral frequency; `c` lateral cycles. Starts at the resting (straight) position.

    **Returns:** `(num_points, 2)` goal `(x0, y0)` [m].
    """
    if num_points < 2:
        raise ValueError(f"num_points must be >= 2, got {num_points}.")
    t = np.linspace(0.0, 1.0, num_points)
    x = lateral_amplitude * np.sin(2 * np.pi * cycles * t)
    y = dorsal_amplitude * np.sin(4 * np.pi * cycles * t + phase)
    return np.stack([x, y], axis=1)


def load_trajectory_csv(path, columns=("x", "y"), scale: float = 1.0):
    """A goal trajectory from a CSV file.

    The file has a header row naming its columns (any order, extra columns ignored) and
    one goal point per row. `columns` picks the coordinates (e.g. `("x", "y")` or
    `("x", "y", "z")`); `scale` converts to metres (`1e-3` for a file in mm).

    **Returns:** `(n, len(columns))` float64 goals [m]. Raises `ValueError` naming a
    missing column, a non-numeric or non-finite entry, or an empty file.
    """
    path = Path(path)
    lines = [ln.strip() for ln in path.read_text().splitlines() if ln.strip()]
    if len(lines) < 2:
        raise ValueError(f"{path}: needs a header row and at least one goal point.")
    header = [h.strip().lower() for h in lines[0].split(",")]
    idx = []
    for c in columns:
        if c.lower() not in header:
            raise ValueError(f"{path}: no column {c!r} in the header {header}.")
        idx.append(header.index(c.lower()))
    rows = []
    for n, ln in enumerate(lines[1:], start=2):
        cells = [x.strip() for x in ln.split(",")]
        try:
            rows.append([float(cells[i]) for i in idx])
        except (ValueError, IndexError):
            raise ValueError(f"{path}, line {n}: expected numbers in columns {columns}, got {ln!r}.") from None
    out = np.asarray(rows, dtype=float) * scale
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{path}: the trajectory contains NaN or inf.")
    return out


def tip_xy(outputs):
    """The tip's `(x0, y0)` [m]: the coordinates the seed's criterion compares (eqs.
    46-48). A module-level function, so that every caller of `optimise_trajectory` with
    it shares one compilation."""
    return outputs.tip_position[:2]
