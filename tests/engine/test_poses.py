"""Disk poses as position + quaternion (`jaxcontinuum.export`): the quaternions are the
frames' rotations (against SciPy's, an independent conversion, and back to the matrices),
and the CSV and JSON files read back to the same frames."""

import jax

jax.config.update("jax_enable_x64", True)

import json  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from jaxcontinuum import export  # noqa: E402


def _frames():
    """(2 cases, 104 disks) of frames: random rotations, the three half turns (where the
    trace is -1 and the scalar part vanishes), the identity, and a near half turn."""
    R = Rotation.random(200, random_state=0).as_matrix()
    special = [np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1]), np.eye(3)]
    special += [Rotation.from_rotvec([0.0, np.pi - 1e-9, 0.0]).as_matrix()] * 4
    R = np.concatenate([R, np.stack(special)])
    frames = np.zeros((len(R), 4, 4))
    frames[:, :3, :3] = R
    frames[:, :3, 3] = np.random.default_rng(1).normal(size=(len(R), 3)) * 0.1
    frames[:, 3, 3] = 1.0
    return frames.reshape(2, -1, 4, 4)


def test_quaternions_are_the_frames_rotations():
    frames = _frames()
    poses = export.frames_to_poses(frames)
    assert poses.shape == frames.shape[:2] + (7,)
    q = poses[..., 3:]
    assert np.all(q[..., 3] >= 0)  # the representative with qw >= 0
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-15)
    # SciPy's quaternions are scalar last too (x, y, z, w): the same up to sign.
    ref = Rotation.from_matrix(frames[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(q.shape)
    sign = np.sign(np.sum(ref * q, axis=-1, keepdims=True))
    np.testing.assert_allclose(q, sign * ref, atol=1e-12)
    np.testing.assert_allclose(export.poses_to_frames(poses), frames, atol=1e-12)
    np.testing.assert_array_equal(poses[..., :3], frames[..., :3, 3])


@pytest.mark.parametrize("suffix", ["csv", "json"])
def test_pose_files_round_trip(tmp_path, suffix):
    frames = _frames()
    path = export.save_poses(frames, tmp_path / f"poses.{suffix}", converged=[True, False])
    poses, converged = export.load_poses(path)
    np.testing.assert_array_equal(converged, [True, False])
    # Shortest round-trip numbers: the file holds the poses bit for bit.
    np.testing.assert_array_equal(poses, export.frames_to_poses(frames))
    np.testing.assert_allclose(export.poses_to_frames(poses), frames, atol=1e-12)
    text = path.read_text()
    if suffix == "csv":
        assert text.splitlines()[0] == "case,disk,converged,x_m,y_m,z_m,qx,qy,qz,qw"
        assert len(text.splitlines()) == 1 + frames.shape[0] * frames.shape[1]
    else:
        doc = json.loads(text)
        assert "x y z w (scalar last" in doc["convention"]
        first = doc["cases"][1]["poses"][0]
        assert set(first) == {"position", "orientation"} and list(first["orientation"]) == ["x", "y", "z", "w"]
        assert doc["cases"][1]["header"] == {"frame_id": "base"}


def test_pose_errors():
    with pytest.raises(ValueError, match=r"frames must have shape \(disks, 4, 4\) or \(cases, disks, 4, 4\)"):
        export.poses_csv(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="converged must have one flag per case"):
        export.poses_csv(_frames(), converged=[True])
    with pytest.raises(ValueError, match="give a .csv or .json file name"):
        export.save_poses(_frames(), "poses.txt")
