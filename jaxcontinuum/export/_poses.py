"""Disk poses as position and unit quaternion, the layout of ROS's `geometry_msgs/Pose`
(and a case's disks as a `PoseArray`): `x y z` [m] in the robot's base frame, then the
quaternion `qx qy qz qw`, scalar last, rotating disk-frame vectors into the base frame
(`R(q) @ v_disk = v_base`). Each quaternion is the one with `qw >= 0` of its pair `+-q`.

The package's own quaternions (`jaxcontinuum._lie`) are scalar first; these, written for
other tools, follow the ROS order.
"""

import csv
import io
import json
import os
from pathlib import Path

import numpy as np

from .._files import write_atomic

FORMAT = "jaxcontinuum-poses"
# The CSV columns, one row per disk of each case.
CSV_COLUMNS = ("case", "disk", "converged", "x_m", "y_m", "z_m", "qx", "qy", "qz", "qw")


def rotation_to_quaternion(rotation) -> np.ndarray:
    """The unit quaternions `(..., 4)` = `(qx, qy, qz, qw)`, `qw >= 0`, of rotation
    matrices `(..., 3, 3)`.

    Shepperd's method: of `4 qw^2 = 1 + trace R` and `4 qi^2 = 1 + 2 R_ii - trace R`,
    take the largest (at least 1/4 of the sum, so no cancellation) and the other
    components from the off-diagonal sums and differences; accurate to rounding for
    every rotation, including half turns.
    """
    R = np.asarray(rotation, dtype=float)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"rotations must have shape (..., 3, 3), got {R.shape}.")
    trace = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    # 4 q_k^2 for k = x, y, z, w.
    squares = np.stack(
        [1 + 2 * R[..., 0, 0] - trace, 1 + 2 * R[..., 1, 1] - trace, 1 + 2 * R[..., 2, 2] - trace, 1 + trace], -1
    )
    pick = np.argmax(squares, axis=-1)
    q = np.empty(R.shape[:-2] + (4,))
    dzy, dxz, dyx = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
    sxy, sxz, syz = R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1]
    rows = {  # 4 q_k q for the pivot k
        0: (squares[..., 0], sxy, sxz, dzy),
        1: (sxy, squares[..., 1], syz, dxz),
        2: (sxz, syz, squares[..., 2], dyx),
        3: (dzy, dxz, dyx, squares[..., 3]),
    }
    for k, row in rows.items():
        mask = pick == k
        scale = 2.0 * np.sqrt(np.maximum(squares[..., k], 0.0))  # 4 |q_k|
        with np.errstate(divide="ignore", invalid="ignore"):
            for j in range(4):
                q[..., j] = np.where(mask, row[j] / scale, q[..., j])
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:] < 0, -q, q)


def quaternion_to_rotation(quaternion) -> np.ndarray:
    """The rotation matrices `(..., 3, 3)` of quaternions `(..., 4)` = `(qx, qy, qz, qw)`
    (normalised first)."""
    q = np.asarray(quaternion, dtype=float)
    if q.shape[-1] != 4:
        raise ValueError(f"quaternions must have shape (..., 4), got {q.shape}.")
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def frames_to_poses(frames) -> np.ndarray:
    """Homogeneous frames `(..., 4, 4)` as poses `(..., 7)`: `x y z qx qy qz qw`."""
    frames = np.asarray(frames, dtype=float)
    if frames.shape[-2:] != (4, 4):
        raise ValueError(f"frames must have shape (..., 4, 4), got {frames.shape}.")
    return np.concatenate([frames[..., :3, 3], rotation_to_quaternion(frames[..., :3, :3])], -1)


def poses_to_frames(poses) -> np.ndarray:
    """Poses `(..., 7)` (`x y z qx qy qz qw`) as homogeneous frames `(..., 4, 4)`."""
    poses = np.asarray(poses, dtype=float)
    if poses.shape[-1] != 7:
        raise ValueError(f"poses must have shape (..., 7), got {poses.shape}.")
    frames = np.zeros(poses.shape[:-1] + (4, 4))
    frames[..., :3, :3] = quaternion_to_rotation(poses[..., 3:])
    frames[..., :3, 3] = poses[..., :3]
    frames[..., 3, 3] = 1.0
    return frames


def _cases(frames, converged):
    frames = np.asarray(frames, dtype=float)
    if frames.ndim == 3:
        frames = frames[None]
    if frames.ndim != 4 or frames.shape[-2:] != (4, 4):
        raise ValueError(f"frames must have shape (disks, 4, 4) or (cases, disks, 4, 4), got {frames.shape}.")
    if converged is None:
        converged = np.ones(frames.shape[0], bool)
    converged = np.asarray(converged, bool).reshape(-1)
    if converged.shape != (frames.shape[0],):
        raise ValueError(f"converged must have one flag per case ({frames.shape[0]}), got {converged.shape}.")
    return frames_to_poses(frames), converged


def poses_csv(frames, converged=None) -> str:
    """Disk frames `(cases, disks, 4, 4)` (or one case, `(disks, 4, 4)`) as CSV text: the
    header `CSV_COLUMNS`, then one row per disk of each case (base disk first); `converged`
    (one flag per case, default all true) is written as 1 or 0. Numbers are Python's
    shortest round-trip form."""
    poses, converged = _cases(frames, converged)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for i, case in enumerate(poses):
        for k, pose in enumerate(case):
            writer.writerow([i, k, int(converged[i])] + [repr(float(x)) for x in pose])
    return out.getvalue()


def poses_document(frames, converged=None, frame_id: str = "base") -> dict:
    """Disk frames as a JSON-ready document: one ROS `PoseArray`-shaped entry per case,

        {"format": "jaxcontinuum-poses", "version": 1, "convention": ..., "cases": [
          {"case": 0, "converged": true, "header": {"frame_id": "base"},
           "poses": [{"position": {"x":, "y":, "z":}, "orientation": {"x":, "y":, "z":, "w":}}, ...]},
          ...]}

    positions in m, base disk first; non-finite numbers (a failed solve) become `null`."""
    poses, converged = _cases(frames, converged)

    def number(x):
        return float(x) if np.isfinite(x) else None

    cases = []
    for i, case in enumerate(poses):
        entries = [
            {
                "position": dict(zip("xyz", map(number, pose[:3]))),
                "orientation": dict(zip("xyzw", map(number, pose[3:]))),
            }
            for pose in case
        ]
        cases.append({"case": i, "converged": bool(converged[i]), "header": {"frame_id": frame_id}, "poses": entries})
    return {
        "format": FORMAT,
        "version": 1,
        "convention": (
            "ROS geometry_msgs/PoseArray per case: position x y z [m] in the robot's base frame, "
            "orientation quaternion x y z w (scalar last, w >= 0) rotating disk-frame vectors into "
            "the base frame; base disk first"
        ),
        "cases": cases,
    }


def save_poses(frames, path: str | os.PathLike, converged=None, format: str | None = None) -> Path:
    """Write disk poses as CSV (`poses_csv`) or JSON (`poses_document`), by `format`
    (`"csv"` or `"json"`) or else the suffix of `path`; the file is written in full or
    not at all."""
    path = Path(path)
    fmt = format or path.suffix.lower().lstrip(".")
    if fmt == "csv":
        text = poses_csv(frames, converged)
    elif fmt == "json":
        text = json.dumps(poses_document(frames, converged), indent=1, allow_nan=False) + "\n"
    else:
        raise ValueError(f"{str(path)!r}: give a .csv or .json file name (or format='csv' / 'json').")
    write_atomic(path, text)
    return path


def load_poses(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a file of `save_poses` back: `(poses (cases, disks, 7), converged (cases,))`
    (`poses_to_frames` turns the poses into frames)."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    if path.suffix.lower() == ".json":
        doc = json.loads(text)
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise ValueError(f"{str(path)!r} is not a {FORMAT!r} file.")

        def num(x):
            return np.nan if x is None else float(x)

        poses = [
            [[num(p["position"][k]) for k in "xyz"] + [num(p["orientation"][k]) for k in "xyzw"] for p in c["poses"]]
            for c in doc["cases"]
        ]
        return np.asarray(poses, float).reshape(len(poses), -1, 7), np.asarray([c["converged"] for c in doc["cases"]])
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or tuple(rows[0]) != CSV_COLUMNS:
        raise ValueError(f"{str(path)!r}: expected the header {','.join(CSV_COLUMNS)}.")
    data = np.asarray([[float(x) for x in row] for row in rows[1:]]).reshape(-1, len(CSV_COLUMNS))
    cases = int(data[:, 0].max()) + 1 if len(data) else 0
    poses = data[:, 3:].reshape(cases, -1, 7)
    converged = data[:, 2].reshape(cases, -1)[:, 0].astype(bool)
    return poses, converged
