"""The slow stage runs every notebook in `notebooks/` from top to bottom.

The code cells are run as one script in a fresh Python process (no Jupyter needed in
CI), with the notebook's directory as the working directory and a non-interactive
matplotlib backend and the suite's XLA settings (tests/_xla.py); the `assert`s in the cells check the claims each notebook
reproduces, so a notebook that raises fails the suite. A notebook that needs the
measured data in ../shared/data prints a line "SKIPPED: <why>" and exits when it is
absent; that is reported as a skip.

The notebooks run two at a time (`PARALLEL`), started together when the first notebook
test runs, longest first: their time is almost all XLA compilation, which is mostly
single-threaded, so on CI's two cores two notebooks take about as long as the longest
one alone. Each test then waits for its own notebook's process; its reported duration
is that wait, not the notebook's own run time (printed in the failure message).
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from _xla import subprocess_env

NOTEBOOKS = sorted((Path(__file__).parents[2] / "notebooks").glob("*.ipynb"))
# Notebook processes run at once. Two: CI's machine has two cores and the compilations
# that dominate each notebook use about one.
# JAXCONTINUUM_TEST_PARALLEL overrides it (1: one at a time, e.g. under pytest-xdist).
PARALLEL = max(1, int(os.environ.get("JAXCONTINUUM_TEST_PARALLEL", "2")))
# Submission order, longest first (measured in the slow stage; the others follow by name),
# so that the two workers finish at about the same time.
_LONGEST_FIRST = ["ftdcr_v4_calibration", "dong2025", "takobot", "snake"]
TIMEOUT_S = 1500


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


def _run(path: Path, workdir: Path):
    """Runs one notebook's code as a script; returns (CompletedProcess, seconds)."""
    script = workdir / f"{path.stem}.py"
    script.write_text(_script(path))
    env = subprocess_env(MPLBACKEND="Agg", JAX_PLATFORMS="cpu")
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, str(script)],
        cwd=path.parent,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        env=env,
    )
    return proc, time.perf_counter() - t0


@pytest.fixture(scope="module")
def notebook_runs(request):
    """Futures of the selected notebooks' runs (`-k` selects fewer), `PARALLEL` at a time,
    longest first."""
    selected = {
        item.callspec.params["path"]
        for item in request.session.items
        if getattr(item, "originalname", None) == "test_notebook_runs" and hasattr(item, "callspec")
    }
    rank = {name: i for i, name in enumerate(_LONGEST_FIRST)}
    order = sorted(selected, key=lambda p: (rank.get(p.stem, len(rank)), p.stem))
    with tempfile.TemporaryDirectory() as workdir, ThreadPoolExecutor(PARALLEL) as pool:
        futures = {p: pool.submit(_run, p, Path(workdir)) for p in order}
        yield futures
        # After a failure or interrupt: notebooks not yet started are dropped (a running
        # one finishes, bounded by TIMEOUT_S, before the pool closes).
        for f in futures.values():
            f.cancel()


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, notebook_runs):
    proc, seconds = notebook_runs[path].result()
    print(f"{path.name}: {seconds:.0f} s in its own process (run {PARALLEL} at a time)")
    assert proc.returncode == 0, (
        f"{path.name} failed after {seconds:.0f} s:\n{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"
    )
    # A notebook that needs ../shared/data prints "SKIPPED: <why>" and stops when the
    # data is absent: report that as a skip, not a pass.
    skipped = [ln for ln in proc.stdout.splitlines() if ln.startswith("SKIPPED:")]
    if skipped:
        pytest.skip(f"{path.name}: {skipped[0][len('SKIPPED:') :].strip()}")
