"""float32 (JAX's default precision) against the float64 reference."""

import json
import subprocess
import sys

import numpy as np
import pytest
from _xla import subprocess_env
from helpers import loads, rao

import jaxcontinuum as jc

CASES = [[4.0, 0, 0, 0, 2, 0], [0.0, 3.0, 0.0, 0.0, 1.0, 4.0], [5.0, 5.0, 0.0, 5.0, 0.0, 0.0]]

# Runs in a fresh interpreter: x64 is a process-wide switch, and the suite runs in x64.
_SCRIPT = """
import json, sys, jax.numpy as jnp, numpy as np
import jaxcontinuum as jc
robot = jc.presets.rao2021()
out = []
for t in json.loads(sys.argv[1]):
    s = jc.solve(robot, jc.RodLoads(jnp.asarray(t, jnp.float32)))
    out.append([bool(s.converged), float(s.residual), str(s.value.dtype),
                np.asarray(s.outputs.tip_position, np.float64).tolist()])
print(json.dumps(out))
"""


@pytest.mark.slow
def test_float32_converges_and_agrees_with_float64():
    # The float32 process compiles while this one compiles and runs the float64 reference:
    # each compilation uses about one core, so the two overlap on CI's two cores.
    proc = subprocess.Popen(
        [sys.executable, "-c", _SCRIPT, json.dumps(CASES)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=subprocess_env(),
    )
    try:
        refs = [np.asarray(jc.solve(rao(), loads(t)).outputs.tip_position) for t in CASES]
        stdout, stderr = proc.communicate(timeout=900)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr[-4000:]
    results = json.loads(stdout.strip().splitlines()[-1])
    assert len(results) == len(CASES)
    for ref, (converged, residual, dtype, tip) in zip(refs, results):
        assert dtype == "float32"
        assert converged and residual <= 1e-4
        # Measured: at most 0.8 um over 10 random cases; 5 um leaves margin for rounding.
        assert np.linalg.norm(np.asarray(tip) - ref) < 5e-6
