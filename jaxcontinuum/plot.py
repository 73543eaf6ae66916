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
            *(tips * _MM).T, c=tips[:, 2] * _MM, cmap="viridis", s=4, alpha=0.6,
            depthshade=False, label=f"tips ({len(tips)})",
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
    allp = np.concatenate(points + [np.zeros((1, 3))]) * _MM
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    centre = 0.5 * (lo + hi)
    half = max(0.5 * float(np.max(hi - lo)), 1.0)  # >= 1 mm, for a single point
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.legend(loc="upper left", fontsize="small")
    if title:
        ax.set_title(title)
    fig.savefig(path, dpi=dpi, format="png")


__all__ = ["draw_workspace"]
