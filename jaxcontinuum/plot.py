"""Pictures of robots and workspaces: static ones (matplotlib, rendered off-screen) and an
interactive 3D viewer (plotly, the optional `viewer` extra) written as one self-contained
HTML file."""

import dataclasses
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


# ---- the interactive viewer (plotly) ---------------------------------------------------

# Units of the actuation fields the models name, for the viewer's hover text.
_UNITS = {
    "tensions": "N",
    "tip_force": "N",
    "tip_moment": "N m",
    "shaft_forces": "N",
    "shaft_angles": "rad",
    "tip_mass": "kg",
    "displacements": "m",
    "tendon_displacements": "m",
    "motor_angles": "rad",
}
# Traces drawn per case, in this order (the browser test and `View.case_traces` count them).
CASE_TRACES = ("backbone", "disks", "tendons", "tip x", "tip y", "tip z")
_AXIS_COLORS = ("#d62728", "#2ca02c", "#1f77b4")

# Run by the page once plotly has drawn it: a URL ending in `#case=K` opens case K (a
# slider step, as a click on the slider makes it), and the scene's summary is written to
# the body's `data-jc-scene` attribute, which a headless browser can read back.
_POST_SCRIPT = """
(function () {
  var gd = document.getElementById('{plot_id}');
  var steps = gd.layout.sliders ? gd.layout.sliders[0].steps : [];
  var m = /case=(\\d+)/.exec(window.location.hash);
  var k = m ? Math.min(parseInt(m[1], 10), Math.max(steps.length - 1, 0)) : 0;
  var done = function () {
    var visible = gd.data.filter(function (d) { return d.visible !== false; }).length;
    document.body.setAttribute('data-jc-scene', JSON.stringify({
      traces: gd.data.length, visible: visible, steps: steps.length, active: k,
      webgl: !!gd.querySelector('canvas')}));
  };
  if (k > 0) {
    var relayout = Object.assign({}, steps[k].args[1] || {}, {'sliders[0].active': k});
    Plotly.update(gd, steps[k].args[0], relayout).then(done);
  } else { done(); }
})();
"""


def _plotly():
    try:
        import plotly.graph_objects as go
    except ImportError:
        raise ImportError(
            "the interactive viewer needs plotly: pip install 'jaxcontinuum[viewer]' (or pip install plotly)."
        ) from None
    return go


@dataclasses.dataclass
class View:
    """An interactive 3D view of robot shapes (a plotly figure): shown inline by a notebook,
    written by `write_html` as one HTML file with plotly's JavaScript embedded (no network
    needed to open it). Axes in mm.

    - `figure`: the `plotly.graph_objects.Figure`.
    - `num_cases`: the slider's steps, one per case.
    """

    figure: object
    num_cases: int

    def to_html(self, full_html: bool = True) -> str:
        """The page (or, with `full_html=False`, a `<div>` for embedding) with plotly.js inline."""
        return self.figure.to_html(include_plotlyjs=True, full_html=full_html, post_script=_POST_SCRIPT)

    def write_html(self, path: str | os.PathLike) -> str:
        """Write the self-contained page to `path` (in full or not at all); returns the path."""
        from ._files import write_atomic

        write_atomic(path, self.to_html())
        return str(path)

    def _repr_html_(self) -> str:
        return self.to_html(full_html=False)


def _disk_mesh(frames, radius, segments=24):
    """The disks as triangle fans: vertices `(d (segments + 1), 3)` [mm] and faces."""
    angle = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    circle = np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], -1)
    verts, faces = [], []
    for k, (f, r) in enumerate(zip(frames, radius)):
        ring = (circle * r) @ f[:3, :3].T + f[:3, 3]
        base = k * (segments + 1)
        verts += [f[:3, 3][None], ring]
        faces += [(base, base + 1 + j, base + 1 + (j + 1) % segments) for j in range(segments)]
    return np.concatenate(verts) * _MM, np.asarray(faces)


def _gapped(lines):
    """Polylines `(n, k, 3)` (NaN rows left out) as one trace's points, None between them."""
    xyz = []
    for line in lines:
        line = line[np.isfinite(line).all(-1)]
        if len(line) >= 2:
            xyz += [line, np.full((1, 3), np.nan)]
    if not xyz:
        return [[], [], []]
    pts = np.concatenate(xyz) * _MM
    return [[None if not np.isfinite(v) else float(v) for v in pts[:, j]] for j in range(3)]


def view_shapes(
    shapes: Sequence[dict],
    *,
    info: Sequence[str] | None = None,
    points=None,
    point_values=None,
    point_label: str = "tip z [mm]",
    title: str | None = None,
) -> View:
    """An interactive view of robot shapes, one per slider step.

    **Arguments:**

    - `shapes`: robot shapes as `robot_drawing` makes them (backbone, disk frames, disk
      radii, tendon eyelets), each optionally with `"tip_frame"`, a 4 x 4 frame drawn as
      three axes (x red, y green, z blue).
    - `info`: one hover text per shape (e.g. its actuation with units); HTML line breaks.
    - `points`: `(n, 3)` points [m] drawn in every step, e.g. a workspace's tips or a
      calibration's measured tips; NaN rows left out.
    - `point_values`: `(n,)` colours of `points` (default: their z in mm), `point_label`
      the colour bar's title.
    - `title`: the figure's title.

    **Returns:**

    A `View` (`.write_html(path)`; shown inline in a notebook).
    """
    go = _plotly()
    if len(shapes) == 0:
        raise ValueError("view_shapes needs at least one shape.")
    info = list(info) if info is not None else [f"case {i}" for i in range(len(shapes))]
    if len(info) != len(shapes):
        raise ValueError(f"info has {len(info)} entries for {len(shapes)} shapes.")
    fig = go.Figure()
    extent = [np.zeros((1, 3))]
    static = 0
    if points is not None:
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        ok = np.isfinite(points).all(-1)
        values = points[:, 2] * _MM if point_values is None else np.asarray(point_values, float).reshape(-1)
        ok &= np.isfinite(values)
        p = points[ok] * _MM
        fig.add_trace(
            go.Scatter3d(
                x=p[:, 0],
                y=p[:, 1],
                z=p[:, 2],
                mode="markers",
                name=f"points ({int(ok.sum())})",
                marker=dict(size=2, color=values[ok], colorscale="Viridis", colorbar=dict(title=point_label)),
                hovertemplate="x %{x:.2f} mm<br>y %{y:.2f} mm<br>z %{z:.2f} mm<extra>point</extra>",
            )
        )
        extent.append(points[ok])
        static = 1
    for c, (shape, text) in enumerate(zip(shapes, info)):
        backbone = np.asarray(shape["backbone"], float).reshape(-1, 3)
        extent.append(backbone)
        visible = c == 0
        bb = backbone * _MM
        fig.add_trace(
            go.Scatter3d(
                x=bb[:, 0],
                y=bb[:, 1],
                z=bb[:, 2],
                mode="lines",
                name="backbone",
                line=dict(width=6, color="#444"),
                visible=visible,
                text=[text] * len(bb),
                hovertemplate="%{text}<br>x %{x:.2f} y %{y:.2f} z %{z:.2f} mm<extra>backbone</extra>",
            )
        )
        frames, eyelets = shape.get("frames"), shape.get("eyelets")
        radius = shape.get("disk_radius")
        if frames is not None:
            frames = np.asarray(frames, float)
            if radius is None:
                if eyelets is not None and np.isfinite(eyelets).any():
                    off = np.asarray(eyelets, float) - frames[:, None, :3, 3]
                    radius = 1.2 * np.nanmax(np.linalg.norm(off, axis=-1))
                else:
                    radius = 0.05 * max(float(np.ptp(backbone, axis=0).max()), 1e-3)
            radius = np.broadcast_to(np.asarray(radius, float), (frames.shape[0],))
            verts, faces = _disk_mesh(frames, radius)
            extent.append(verts / _MM)
        else:
            verts, faces = np.zeros((3, 3)), np.array([[0, 1, 2]])
        fig.add_trace(
            go.Mesh3d(
                x=verts[:, 0],
                y=verts[:, 1],
                z=verts[:, 2],
                i=faces[:, 0],
                j=faces[:, 1],
                k=faces[:, 2],
                name="disks",
                color="#9fb7d6",
                opacity=0.6,
                hoverinfo="skip",
                visible=visible,
                showlegend=True,
            )
        )
        lines = np.asarray(eyelets, float).transpose(1, 0, 2) if eyelets is not None else np.zeros((0, 2, 3))
        x, y, z = _gapped(lines)
        fig.add_trace(
            go.Scatter3d(
                x=x, y=y, z=z, mode="lines", name="tendons", line=dict(width=2, color="#e377c2"), visible=visible
            )
        )
        tip = shape.get("tip_frame")
        tip = np.eye(4) if tip is None else np.asarray(tip, float)
        if shape.get("tip_frame") is None:
            tip[:3, 3] = backbone[-1]
        scale = 0.15 * max(float(np.ptp(backbone, axis=0).max()), 1e-3)
        for a, (axis, color) in enumerate(zip("xyz", _AXIS_COLORS)):
            ends = np.stack([tip[:3, 3], tip[:3, 3] + scale * tip[:3, a]]) * _MM
            fig.add_trace(
                go.Scatter3d(
                    x=ends[:, 0],
                    y=ends[:, 1],
                    z=ends[:, 2],
                    mode="lines",
                    name=f"tip {axis}",
                    line=dict(width=5, color=color),
                    visible=visible,
                    text=[text] * 2,
                    hovertemplate="%{text}<extra>tip " + axis + "</extra>",
                )
            )
    n = len(CASE_TRACES)
    steps = []
    for c, text in enumerate(info):
        vis = [True] * static + [k // n == c for k in range(n * len(shapes))]
        steps.append(dict(method="update", label=str(c), args=[{"visible": vis}, {"title.text": _title(title, text)}]))
    allp = np.concatenate([e.reshape(-1, 3) for e in extent])
    allp = allp[np.isfinite(allp).all(-1)] * _MM
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    centre, half = 0.5 * (lo + hi), max(0.5 * float(np.max(hi - lo)), 1.0) * 1.05
    axes = {
        f"{a}axis": dict(title=f"{a} [mm]", range=[centre[j] - half, centre[j] + half]) for j, a in enumerate("xyz")
    }
    fig.update_layout(
        title=dict(text=_title(title, info[0])),
        scene=dict(aspectmode="cube", **axes),
        sliders=[dict(active=0, currentvalue=dict(prefix="case "), steps=steps, pad=dict(t=30))],
        margin=dict(l=0, r=0, t=60, b=0),
        legend=dict(itemsizing="constant", x=0.0, y=0.9),
        height=650,
    )
    return View(fig, len(shapes))


def _title(title, text):
    first = text.split("<br>")[0]
    return f"{title}: {first}" if title else first


def _attr(outputs, *names):
    for owner in (outputs, getattr(outputs, "rod", None)):
        for name in names:
            value = getattr(owner, name, None)
            if value is not None:
                return np.asarray(value)
    return None


def robot_shapes(robot, outputs) -> list[dict]:
    """The shapes (`robot_drawing` dicts with a `"tip_frame"`) of every case of a model's
    batched outputs: the backbone (the rod's nodes, a vertebra robot's arcs, else the
    disks' centres), the disk frames, the tendons through their holes for a
    `TendonRobot` (and the rod of a shaft- or displacement-driven robot) and TakoBot's
    wires through its eyelets, and the tip frame (the gripper's, where the robot has
    one)."""
    from .lumped import TakoBot
    from .lumped._wires import WIRE_ANGLES
    from .rod import FlexibleSegment, TendonRobot

    frames = _attr(outputs, "disk_frames", "disc_frames")
    if frames is None:
        raise ValueError(f"{type(outputs).__name__} has no disk frames to draw.")
    if frames.ndim == 3:  # one case
        import jax

        outputs = jax.tree_util.tree_map(lambda x: np.asarray(x)[None], outputs)
        frames = frames[None]
    backbone = _attr(outputs, "node_positions", "backbone")
    joints = _attr(outputs, "joint_positions")
    grip = getattr(outputs, "gripper_frame", None)
    tip_position, tip_rotation = _attr(outputs, "tip_position"), _attr(outputs, "tip_rotation")
    rod = robot if isinstance(robot, TendonRobot) else None
    for field in ("rod", "robot"):
        if rod is None and isinstance(getattr(robot, field, None), TendonRobot):
            rod = getattr(robot, field)
    holes = None
    if rod is not None:
        # Each disk's flexible segment and local arc length (the base disk: segment 0, s = 0).
        where = [(0, rod.segments[0], 0.0)]
        for j, seg in enumerate(rod.segments):
            if isinstance(seg, FlexibleSegment):
                where += [(j, seg, float(seg.length) * (k + 1) / seg.num_disks) for k in range(seg.num_disks)]
        termination = np.asarray(rod.termination)
        holes = [(j <= termination, np.asarray(seg.routing.offsets(np.asarray(s)))) for j, seg, s in where]
    wires = None
    if isinstance(robot, TakoBot):
        # Eyelets on a circle of eyelet_radius in each disc frame (seed 000 eq. 6); wires
        # 0-3 (distal) pass every disc, 4-7 (proximal) end at disc num_proximal.
        local = float(robot.eyelet_radius) * np.stack([np.cos(WIRE_ANGLES), np.sin(WIRE_ANGLES), np.zeros(8)], -1)
        disc = np.arange(robot.num_units + 1)[:, None]
        wires = (local, (np.arange(8)[None] < 4) | (disc <= robot.num_proximal))
    shapes = []
    for i in range(frames.shape[0]):
        f = frames[i]
        if backbone is not None:
            line = backbone[i]
        elif joints is not None:
            line = np.concatenate([np.zeros((1, 3)), joints[i], f[-1:, :3, 3]])
        else:
            line = f[:, :3, 3]
        eyelets = None
        if holes is not None and len(holes) == f.shape[0]:
            eyelets = np.full((f.shape[0], rod.num_tendons, 3), np.nan)
            for k, (present, offsets) in enumerate(holes):
                eyelets[k, present] = (offsets @ f[k, :3, :3].T + f[k, :3, 3])[present]
        if wires is not None and f.shape[0] == wires[1].shape[0]:
            local, present = wires
            eyelets = np.einsum("dab,wb->dwa", f[:, :3, :3], local) + f[:, None, :3, 3]
            eyelets[~present] = np.nan
        tip = None
        if grip is not None:
            tip = np.asarray(grip)[i]
            line = np.concatenate([line, tip[None, :3, 3]])
        elif tip_position is not None and tip_rotation is not None:
            tip = np.eye(4)
            tip[:3, :3], tip[:3, 3] = tip_rotation[i], tip_position[i]
        shape = robot_drawing(line, f, None, eyelets)
        shape["tip_frame"] = tip if tip is not None else f[-1]
        shapes.append(shape)
    return shapes


def actuation_text(actuation, i: int) -> str:
    """Hover text of case `i` of a batched actuation pytree (e.g. `RodLoads`): each field
    with its unit where the field is a known one (tensions [N], tip_force [N], ...)."""
    lines = []
    fields = dataclasses.fields(actuation) if dataclasses.is_dataclass(actuation) else ()
    for f in fields:
        value = getattr(actuation, f.name)
        if value is None:
            continue
        v = np.asarray(value)[i]
        unit = _UNITS.get(f.name)
        shown = ", ".join(f"{x:.4g}" for x in np.atleast_1d(v).astype(float))
        lines.append(f"{f.name} [{unit}]: {shown}" if unit else f"{f.name}: {shown}")
    return "<br>".join(lines)


def view(robot, solution, *, actuation=None, points=None, point_values=None, title=None) -> View:
    """An interactive view of a robot's solved cases: backbone, disks as discs, tendons,
    tip frame, a slider over the cases, hover text with each case's actuation and tip
    position (mm); `points` (e.g. workspace tips [m]) drawn in every step.

    **Arguments:**

    - `robot`: the model solved.
    - `solution`: a `Solution` of `solve_batch` / `sweep` (or of `solve`: one case),
      with outputs.
    - `actuation`: the batched actuation solved (e.g. `RodLoads`), for the hover text.
    - `points`, `point_values`, `title`: as for `view_shapes`.

    **Returns:**

    A `View`: `view(...).write_html("view.html")` writes one self-contained HTML file;
    a notebook shows it inline.
    """
    outputs = solution.outputs
    if outputs is None:
        raise ValueError("the solution has no outputs; solve with outputs=True.")
    shapes = robot_shapes(robot, outputs)
    converged = np.atleast_1d(np.asarray(solution.converged))
    info = []
    for i, shape in enumerate(shapes):
        tip = shape["tip_frame"][:3, 3] * _MM
        text = f"case {i}" + ("" if converged[i] else " (not converged)")
        if actuation is not None:
            text += "<br>" + actuation_text(actuation, i)
        info.append(text + f"<br>tip [mm]: {tip[0]:.2f}, {tip[1]:.2f}, {tip[2]:.2f}")
    return view_shapes(shapes, info=info, points=points, point_values=point_values, title=title)


__all__ = [
    "actuation_text",
    "animate_robots",
    "CASE_TRACES",
    "draw_point_cloud",
    "draw_robots",
    "draw_workspace",
    "robot_drawing",
    "robot_shapes",
    "View",
    "view",
    "view_shapes",
]
