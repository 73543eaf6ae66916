"""Writes docs/images/viewer.html's screenshot, docs/images/viewer.png (docs/export.md):
three solved cases of rao2021 in `jaxcontinuum.plot.view`, opened by headless Chromium
at its second case. Run from the repository root: `python docs/images/viewer_screenshot.py`
(needs plotly and Debian's chromium)."""

import jax

jax.config.update("jax_enable_x64", True)

import shutil  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import jaxcontinuum as jc  # noqa: E402
from jaxcontinuum import plot  # noqa: E402


def main():
    robot = jc.presets.rao2021()
    tensions = np.array([[0.0] * 6, [2.0, 0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0, 0.5]])
    loads = jc.RodLoads(tensions, np.zeros((3, 3)), np.zeros((3, 3)))
    sol = jc.solve_batch(robot, loads, chunk_size=4)
    tips = np.asarray(
        jc.solve_batch(
            robot, jc.RodLoads(jc.sample_tensions(robot, 200, 0), np.zeros((200, 3)), np.zeros((200, 3))), chunk_size=64
        ).outputs.tip_position
    )
    view = plot.view(robot, sol, actuation=loads, points=tips, title="rao2021")
    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "view.html"
        view.write_html(page)
        out = Path(__file__).with_name("viewer.png")
        subprocess.run(
            [
                shutil.which("chromium"),
                "--headless",
                "--no-sandbox",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                "--virtual-time-budget=15000",
                "--window-size=900,680",
                "--hide-scrollbars",
                f"--screenshot={out}",
                f"file://{page}#case=1",
            ],
            check=True,
            capture_output=True,
        )


if __name__ == "__main__":
    main()
