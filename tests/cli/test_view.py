"""The interactive viewer (`jaxcontinuum.plot.view`, `jaxcontinuum view`): the scene it
builds (traces per case, the slider's steps, what each step shows), a page that needs no
network, and, where Debian's headless Chromium is installed, the page opened from disk:
the scene read back through its own JavaScript and screenshots that show a drawing,
before and after a slider step."""

import json
import re
import shutil
import subprocess

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxcontinuum as jc  # noqa: E402
from jaxcontinuum import plot  # noqa: E402
from jaxcontinuum.cli import main  # noqa: E402
from jaxcontinuum.rod import RodOutputs  # noqa: E402

pytest.importorskip("plotly", reason="the viewer draws with plotly: pip install 'jaxcontinuum[viewer]'")

N = len(plot.CASE_TRACES)


class _Solved:
    """Two cases of rao2021's outputs, made by hand: straight, and bent in x-z along the
    parabola x = z^2 / 2 m (the viewer draws shapes; it does not check their mechanics)."""

    def __init__(self):
        frames = np.tile(np.eye(4), (2, 21, 1, 1))
        frames[..., 2, 3] = np.linspace(0.0, 0.4, 21)
        frames[1, :, 0, 3] = 0.5 * frames[1, :, 2, 3] ** 2
        nodes = frames[..., :3, 3]
        z = np.zeros
        self.outputs = RodOutputs(
            tip_position=nodes[:, -1],
            tip_rotation=frames[:, -1, :3, :3],
            node_arclength=z((2, 21)),
            node_positions=nodes,
            node_rotations=frames[..., :3, :3],
            disk_frames=frames,
            tendon_lengths=z((2, 6)),
            tendon_displacements=z((2, 6)),
            base_force=z((2, 3)),
            base_moment=z((2, 3)),
            base_tendon_tangents=z((2, 6, 3)),
        )
        self.converged = np.array([True, False])


def _view():
    robot = jc.presets.rao2021()
    loads = jc.RodLoads(np.array([[0.0] * 6, [1.5, 0, 0, 0, 0, 0]]), np.zeros((2, 3)), np.zeros((2, 3)))
    points = np.random.default_rng(0).normal(size=(50, 3)) * 0.05
    return plot.view(robot, _Solved(), actuation=loads, points=points, title="rao2021")


def test_view_scene_and_slider(tmp_path):
    view = _view()
    fig = view.figure
    assert view.num_cases == 2 and len(fig.data) == 1 + 2 * N  # the point cloud, then 6 per case
    steps = fig.layout.sliders[0].steps
    assert len(steps) == 2
    for k, step in enumerate(steps):
        visible = step.args[0]["visible"]
        assert visible[0] and [i for i, v in enumerate(visible[1:]) if v] == list(range(k * N, (k + 1) * N))
    backbone, disks, tendons = fig.data[1 + N : 4 + N]
    # Axes in mm: the bent case's tip at x = 0.5 * 0.4^2 m = 80 mm, z = 400 mm.
    np.testing.assert_allclose([backbone.x[-1], backbone.z[-1]], [80.0, 400.0])
    # Tendon 1 leaves the base disk's hole at +y, 10 mm; 21 disks of 25 vertices each.
    np.testing.assert_allclose([tendons.x[0], tendons.y[0], tendons.z[0]], [0.0, 10.0, 0.0], atol=1e-12)
    assert len(disks.x) == 21 * 25
    text = backbone.text[0]
    assert "case 1 (not converged)" in text and "tensions [N]: 1.5, 0, 0, 0, 0, 0" in text
    assert "tip [mm]: 80.00, 0.00, 400.00" in text
    # One self-contained page: plotly.js inline, no script loaded from anywhere.
    page = tmp_path / "view.html"
    view.write_html(page)
    html = page.read_text()
    assert set(re.findall(r"<script[^>]*>", html)) == {"<script>"}  # no src=
    assert "data-jc-scene" in html and len(html) > 1_000_000


def test_view_command(tmp_path, capsys):
    cases = tmp_path / "cases.json"
    cases.write_text(json.dumps({"cases": [{"tendon_displacements": [1e-3] + [0.0] * 11}]}))
    workspace = tmp_path / "workspace.npz"
    np.savez(workspace, tip_positions=np.zeros((3, 3)), converged=np.array([True, True, False]))
    page = tmp_path / "view.html"
    assert main(["view", "minir2", "-i", str(cases), "-o", str(page), "--workspace", str(workspace)]) == 0
    assert "wrote a view of 1 case(s) of minir2" in capsys.readouterr().out
    html = page.read_text()
    assert "points (2)" in html and "tendon_displacements [m]: 0.001, 0" in html
    assert main(["view", "minir2", "-i", str(cases), "-o", str(page), "--workspace", str(cases)]) == 2
    assert "cannot read tip_positions" in capsys.readouterr().err


def _chromium(url, *args):
    cmd = [
        shutil.which("chromium"),
        "--headless",
        "--no-sandbox",  # the suite may run as root in a container
        "--use-angle=swiftshader",  # WebGL in software: no GPU needed
        "--enable-unsafe-swiftshader",
        "--virtual-time-budget=15000",
        "--window-size=900,700",
        *args,
        url,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("chromium") is None, reason="no headless Chromium (Debian: apt-get install chromium)")
def test_view_in_a_browser(tmp_path):
    from matplotlib.image import imread

    page = tmp_path / "view.html"
    _view().write_html(page)
    dom = _chromium(f"file://{page}#case=1", "--dump-dom").stdout
    scene = re.search(r'data-jc-scene="([^"]*)"', dom)
    assert scene, "the page's script did not run"
    scene = json.loads(scene.group(1).replace("&quot;", '"'))
    assert scene == {"traces": 1 + 2 * N, "visible": 1 + N, "steps": 2, "active": 1, "webgl": True}
    shots = []
    for k in (0, 1):
        png = tmp_path / f"case{k}.png"
        _chromium(f"file://{page}#case={k}", f"--screenshot={png}")
        # The 3D scene's area (below the title, above the slider), as RGB.
        shots.append(imread(png)[80:520, 100:750, :3])
    for shot in shots:
        background = np.median(shot.reshape(-1, 3), axis=0)
        drawn = np.abs(shot - background).max(-1) > 0.1
        assert drawn.mean() > 0.01  # grid, axes, the robot: not a blank page
    # The slider step redrew the robot: the two pictures differ.
    assert (np.abs(shots[0] - shots[1]).max(-1) > 0.1).mean() > 0.001


def test_takobot_wires_through_their_eyelets():
    """TakoBot's eight wires on the eyelet circle of every disc frame (seed 000 eq. 6): the
    distal four through all discs, the proximal four to disc `num_proximal`."""
    from types import SimpleNamespace

    robot = jc.presets.takobot()
    n = robot.num_units
    frames = np.tile(np.eye(4), (1, n + 1, 1, 1))
    frames[..., 2, 3] = np.linspace(0.0, 0.2, n + 1)
    outputs = SimpleNamespace(
        disc_frames=frames,
        joint_positions=frames[:, 1:, :3, 3] - [0, 0, 0.01],
        tip_position=frames[:, -1, :3, 3],
        tip_rotation=frames[:, -1, :3, :3],
    )
    (shape,) = plot.robot_shapes(robot, outputs)
    eyelets = shape["eyelets"]
    r = float(robot.eyelet_radius)
    # Wire 0 at 90 degrees: (0, r) on every disc.
    np.testing.assert_allclose(
        eyelets[:, 0], np.stack([np.zeros(n + 1), np.full(n + 1, r), frames[0, :, 2, 3]], -1), atol=1e-15
    )
    present = np.isfinite(eyelets[..., 0])
    assert present[:, :4].all() and present[: robot.num_proximal + 1, 4:].all()
    assert not present[robot.num_proximal + 1 :, 4:].any()
    np.testing.assert_array_equal(shape["tip_frame"], frames[0, -1])
