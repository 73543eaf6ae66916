"""Static pictures of robots and workspaces (matplotlib, rendered off-screen)."""

import os
from collections.abc import Sequence

import numpy as np

# `Figure` + the Agg canvas directly, never `pyplot`: it renders with no display and does
# not switch the process-wide backend under a notebook that imports this module.
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

_MM = 1e3  # m -> mm


def draw_workspace(
    tips,
    shapes: Sequence[tuple] = (),
    path: str | os.PathLike = "workspace.png",
    *,
    title: str | None = None,
    dpi: int = 150,
) -> None:
    """Draw a workspace as a 3D scatter of tip positions, with a few robot shapes.

    **Arguments:**

    - `tips`: `(points, 3)` tip positions [m], base frame; coloured by height `z`.
    - `shapes`: robots to draw, each a pair `(backbone, disks)`: `(nodes, 3)` backbone
      node positions [m] drawn as a line, and `(disks, 3)` disk centres [m] (or `None`)
      drawn as markers.
    - `path`: the PNG file to write.
    - `title`: the figure title, or `None`.
    - `dpi`: resolution of the PNG.

    Axes are in mm, with equal scales (a bent robot looks bent by the right amount).
    """
    tips = np.asarray(tips, dtype=float).reshape(-1, 3)
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")

    points = [tips]
    if len(tips):
        sc = ax.scatter(
            *(tips * _MM).T,
            c=tips[:, 2] * _MM,
            cmap="viridis",
            s=4,
            alpha=0.6,
            depthshade=False,
            label=f"tips ({len(tips)})",
        )
        fig.colorbar(sc, ax=ax, shrink=0.6, pad=0.08, label="tip z [mm]")
    for k, (backbone, disks) in enumerate(shapes):
        backbone = np.asarray(backbone, dtype=float).reshape(-1, 3)
        (line,) = ax.plot(*(backbone * _MM).T, lw=2.0, label="robot shapes" if k == 0 else None)
        points.append(backbone)
        if disks is not None:
            disks = np.asarray(disks, dtype=float).reshape(-1, 3)
            ax.plot(*(disks * _MM).T, ls="none", marker="o", ms=3, color=line.get_color())
            points.append(disks)
    ax.scatter([0.0], [0.0], [0.0], color="k", marker="s", s=20, label="base")

    # Equal aspect: a cube of limits around all the data, and a cubic box.
    _equal_axes(ax, [p * _MM for p in points])
    ax.legend(loc="upper left", fontsize="small")
    if title:
        ax.set_title(title)
    fig.savefig(path, dpi=dpi, format="png")


def robot_drawing(backbone, frames=None, disk_radius=None, eyelets=None, label=None) -> dict:
    """One robot shape for `draw_robots`.

    - `backbone`: `(k, 3)` backbone points [m].
    - `frames`: `(d, 4, 4)` disk frames (disk plane = local x-y) or `None`.
    - `disk_radius`: scalar or `(d,)` disk radii [m] (default: 1.2 x the largest eyelet
      offset, else 5 % of the backbone's extent).
    - `eyelets`: `(d, tendons, 3)` tendon eyelet positions [m]; NaN where a tendon is
      absent (it has ended), so each tendon is drawn as a line through its eyelets.
    - `label`: legend text.
    """
    return {"backbone": backbone, "frames": frames, "disk_radius": disk_radius, "eyelets": eyelets, "label": label}


def _draw_one(ax, shape, color):
    backbone = np.asarray(shape["backbone"], dtype=float).reshape(-1, 3) * _MM
    ax.plot(*backbone.T, lw=2.0, color=color, label=shape.get("label"))
    points = [backbone]
    frames, eyelets = shape.get("frames"), shape.get("eyelets")
    if eyelets is not None:
        eyelets = np.asarray(eyelets, dtype=float) * _MM  # (d, tendons, 3)
        for t in range(eyelets.shape[1]):
            ax.plot(*eyelets[:, t].T, lw=0.8, color=color, alpha=0.8)
        points.append(eyelets[np.isfinite(eyelets).all(-1)].reshape(-1, 3))
    if frames is not None:
        frames = np.asarray(frames, dtype=float)
        radius = shape.get("disk_radius")
        if radius is None:
            if eyelets is not None and np.isfinite(eyelets).any():
                offsets = eyelets - frames[:, None, :3, 3] * _MM
                radius = 1.2 * np.nanmax(np.linalg.norm(offsets, axis=-1)) / _MM
            else:
                radius = 0.05 * max(float(np.ptp(backbone, axis=0).max()) / _MM, 1e-3)
        radius = np.broadcast_to(np.asarray(radius, dtype=float), (frames.shape[0],))
        angle = np.linspace(0.0, 2.0 * np.pi, 41)
        circle = np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], axis=-1)
        for f, r in zip(frames, radius):
            ring = (circle * r) @ f[:3, :3].T + f[:3, 3]
            ax.plot(*(ring * _MM).T, lw=0.8, color=color, alpha=0.6)
            points.append(ring * _MM)
    return points


def _equal_axes(ax, points):
    """A cube of limits around `points` (mm) and the base, >= 1 mm; a cubic box."""
    allp = np.concatenate([p.reshape(-1, 3) for p in points] + [np.zeros((1, 3))])
    allp = allp[np.isfinite(allp).all(-1)]
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    centre = 0.5 * (lo + hi)
    half = max(0.5 * float(np.max(hi - lo)), 1.0)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")


def draw_robots(shapes, path=None, *, title=None, dpi=150, ax=None):
    """Draw several robot shapes in one 3D figure: backbone, disks as discs, tendons as
    lines through their eyelets (see `robot_drawing`); axes in mm with equal scales.

    Writes a PNG to `path` if given; draws into `ax` (a 3D axes) if given; returns the
    figure.
    """
    if ax is None:
        fig = Figure(figsize=(7.0, 6.0), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(projection="3d")
    else:
        fig = ax.figure
    colors = [f"C{k % 10}" for k in range(len(shapes))]
    points = []
    for shape, color in zip(shapes, colors):
        points += _draw_one(ax, shape, color)
    _equal_axes(ax, points)
    if any(s.get("label") for s in shapes):
        ax.legend(loc="upper left", fontsize="small")
    if title:
        ax.set_title(title)
    if path is not None:
        fig.savefig(path, dpi=dpi, format="png")
    return fig


def draw_point_cloud(points, values, path=None, *, label="actuation", title=None, dpi=150):
    """A workspace as a 3D scatter of tip positions `(n, 3)` [m] coloured by `values`
    `(n,)` (e.g. one tendon's tension [N]); NaN points are left out."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    values = np.asarray(values, dtype=float).reshape(-1)
    ok = np.isfinite(points).all(-1) & np.isfinite(values)
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    sc = ax.scatter(*(points[ok] * _MM).T, c=values[ok], cmap="viridis", s=4, depthshade=False)
    fig.colorbar(sc, ax=ax, shrink=0.6, pad=0.08, label=label)
    _equal_axes(ax, [points[ok] * _MM])
    if title:
        ax.set_title(title)
    if path is not None:
        fig.savefig(path, dpi=dpi, format="png")
    return fig


def animate_robots(frames_of_shapes, path, *, fps=10, title=None, dpi=100):
    """Animate a trajectory: `frames_of_shapes[k]` is the list of shapes (as for
    `draw_robots`) of frame `k`. Writes a GIF (Pillow, which matplotlib brings) or, for
    `.mp4`, an MP4 if ffmpeg is installed (else `RuntimeError` saying so). Axes are fixed
    over the whole animation."""
    from matplotlib import animation

    path = str(path)
    if path.endswith(".mp4"):
        if not animation.FFMpegWriter.isAvailable():
            raise RuntimeError("writing MP4 needs ffmpeg on the PATH; write a .gif instead.")
        writer = animation.FFMpegWriter(fps=fps)
    elif path.endswith(".gif"):
        writer = animation.PillowWriter(fps=fps)
    else:
        raise ValueError(f"{path!r}: give a .gif or .mp4 file name.")
    fig = Figure(figsize=(6.0, 5.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    # Fixed limits: from every frame's points.
    allpoints = []
    for shapes in frames_of_shapes:
        for k, shape in enumerate(shapes):
            allpoints += _draw_one(ax, shape, f"C{k % 10}")
    ax.cla()

    def update(k):
        ax.cla()
        for j, shape in enumerate(frames_of_shapes[k]):
            _draw_one(ax, shape, f"C{j % 10}")
        _equal_axes(ax, allpoints)
        ax.set_title(f"{title + ': ' if title else ''}frame {k + 1}/{len(frames_of_shapes)}")
        return []

    anim = animation.FuncAnimation(fig, update, frames=len(frames_of_shapes), blit=False)
    anim.save(path, writer=writer, dpi=dpi)


__all__ = ["animate_robots", "draw_point_cloud", "draw_robots", "draw_workspace", "robot_drawing"]
