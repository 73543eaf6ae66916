"""End to end through the installed console script: a second run of the same command
starts in seconds, from the caches the first run wrote (JAX's compilation cache and our
exported programs), with identical results."""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest


def _script():
    script = Path(sys.executable).parent / "jaxcontinuum"
    if script.exists():
        return [str(script)]
    if shutil.which("jaxcontinuum"):
        return [shutil.which("jaxcontinuum")]
    return [sys.executable, "-m", "jaxcontinuum.cli"]


@pytest.mark.slow
def test_second_run_starts_in_seconds(tmp_path):
    cache = tmp_path / "cache"
    env = dict(os.environ, JAX_PLATFORMS="cpu", JAXCONTINUUM_CACHE_DIR=str(cache))
    env.pop("EQX_ON_ERROR", None)
    cases = tmp_path / "cases.json"
    cases.write_text(
        json.dumps(
            {
                "cases": [
                    {"tensions": [1.0, 0, 0, 0, 0, 0]},
                    {"tensions": [0, 2.0, 0, 0, 0.5, 0], "tip_force": [0.05, 0, 0]},
                ]
            }
        )
    )

    def run(*args):
        start = time.perf_counter()
        proc = subprocess.run(_script() + list(args), capture_output=True, text=True, timeout=1200, env=env)
        assert proc.returncode == 0, proc.stderr
        assert "cache of traced programs" not in proc.stderr  # no fallback warning
        return time.perf_counter() - start

    first = run("solve", "rao2021_small", "--input", str(cases), "--output", str(tmp_path / "a.json"))
    entries = sorted((cache / "exported").glob("*.jcx"))
    assert entries and any((cache / "xla").iterdir())
    second = run("solve", "rao2021_small", "--input", str(cases), "--output", str(tmp_path / "b.json"))
    a = json.loads((tmp_path / "a.json").read_text())
    b = json.loads((tmp_path / "b.json").read_text())
    assert a == b and all(r["converged"] for r in a["results"])
    # The workspace of 8 samples solves the same chunk shape: the same program again.
    third = run("workspace", "rao2021_small", "--samples", "8", "--out", str(tmp_path / "ws"))
    assert np.load(tmp_path / "ws" / "workspace.npz")["converged"].all()
    assert sorted((cache / "exported").glob("*.jcx")) == entries  # nothing traced anew
    print(f"first run {first:.1f} s, second {second:.1f} s, workspace {third:.1f} s")
    # Measured idle: 52 s then 6 s; the margin covers a loaded machine, where both grow.
    assert second < 0.4 * first and third < 0.4 * first
