"""The slow stage runs every notebook in `notebooks/` from top to bottom.

The code cells are run as one script in a fresh Python process (no Jupyter needed in
CI), with the notebook's directory as the working directory and a non-interactive
matplotlib backend; the `assert`s in the cells check the claims each notebook
reproduces, so a notebook that raises fails the suite. A notebook that needs the
measured data in ../shared/data prints a line "SKIPPED: <why>" and exits when it is
absent; that is reported as a skip.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))


def _script(path: Path) -> str:
    nb = json.loads(path.read_text())
    cells = []
    for cell in nb["cells"]:
        if cell["cell_type"] != "code":
            continue
        source = "".join(cell["source"])
        # IPython magics and shell escapes are not Python; no notebook should need them.
        lines = [ln for ln in source.splitlines() if not ln.lstrip().startswith(("%", "!"))]
        cells.append("\n".join(lines))
    return "\n\n".join(cells) + "\n"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path):
    script = tmp_path / f"{path.stem}.py"
    script.write_text(_script(path))
    env = dict(os.environ, MPLBACKEND="Agg", JAX_PLATFORMS="cpu")
    proc = subprocess.run(
        [sys.executable, str(script)], cwd=path.parent, capture_output=True, text=True,
        timeout=1500, env=env,
    )
    assert proc.returncode == 0, f"{path.name} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"
    # A notebook that needs ../shared/data prints "SKIPPED: <why>" and stops when the
    # data is absent: report that as a skip, not a pass.
    skipped = [ln for ln in proc.stdout.splitlines() if ln.startswith("SKIPPED:")]
    if skipped:
        pytest.skip(f"{path.name}: {skipped[0][len('SKIPPED:'):].strip()}")
