"""Robots and shapes for other tools: a tendon rod robot as a MuJoCo model (MJCF), and disk
poses as position and quaternion (CSV, JSON; ROS `PoseArray` order)."""

from ._mjcf import JOINTS as JOINTS, links_for as links_for, MIN_LINKS as MIN_LINKS, to_mjcf as to_mjcf
from ._poses import (
    CSV_COLUMNS as CSV_COLUMNS,
    FORMAT as FORMAT,
    frames_to_poses as frames_to_poses,
    load_poses as load_poses,
    poses_csv as poses_csv,
    poses_document as poses_document,
    poses_to_frames as poses_to_frames,
    quaternion_to_rotation as quaternion_to_rotation,
    rotation_to_quaternion as rotation_to_quaternion,
    save_poses as save_poses,
)
