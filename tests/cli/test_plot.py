"""Drawings: robots with disks and tendons, point clouds, animations (synthetic shapes,
no solve)."""

import numpy as np
import pytest

from jaxcontinuum import plot


def _arc(radius=0.2, angle=0.8, disks=6, r=0.01):
    """A planar arc in x-z with disk frames and 2 tendons at +-r along the normal."""
    s = np.linspace(0.0, angle, disks)
    p = np.stack([radius * (1 - np.cos(s)), 0 * s, radius * np.sin(s)], axis=-1)
    frames = np.tile(np.eye(4), (disks, 1, 1))
    for k, a in enumerate(s):
        c, sn = np.cos(a), np.sin(a)
        frames[k, :3, :3] = [[c, 0, sn], [0, 1, 0], [-sn, 0, c]]
        frames[k, :3, 3] = p[k]
    offsets = np.array([[r, 0, 0], [-r, 0, 0]])
    eyelets = np.einsum("dij,tj->dti", frames[:, :3, :3], offsets) + p[:, None]
    eyelets[-1, 1] = np.nan  # tendon 2 ends before the last disk
    return plot.robot_drawing(p, frames, 0.012, eyelets, label="arc")


def test_draw_robots_png(tmp_path):
    path = tmp_path / "r.png"
    fig = plot.draw_robots([_arc(), _arc(angle=0.3)], path, title="two arcs")
    assert path.read_bytes().startswith(b"\x89PNG")
    ax = fig.axes[0]
    # Backbone + 2 tendons + 6 disk rings per shape.
    assert len(ax.lines) == 2 * (1 + 2 + 6)
    # Equal scales: the three axis ranges are the same.
    spans = [np.ptp(getattr(ax, f"get_{a}lim")()) for a in "xyz"]
    assert np.allclose(spans, spans[0])


def test_point_cloud_and_animation(tmp_path):
    pts = np.random.default_rng(0).normal(size=(50, 3)) * 0.05
    pts[3] = np.nan
    plot.draw_point_cloud(pts, pts[:, 0], tmp_path / "c.png", label="tension 1 [N]")
    assert (tmp_path / "c.png").stat().st_size > 1000
    frames = [[_arc(angle=a)] for a in (0.2, 0.5, 0.8)]
    plot.animate_robots(frames, tmp_path / "a.gif", fps=5)
    assert (tmp_path / "a.gif").read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    with pytest.raises(ValueError, match=r"\.gif or \.mp4"):
        plot.animate_robots(frames, tmp_path / "a.avi")
