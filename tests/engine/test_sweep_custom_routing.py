"""A sweep of a model that holds a `CustomRouting` (a function in a static field)
resumes in another process, and not after the function changed: its fingerprint
describes the function by its code and the values it uses, never by its address."""

import importlib.util
import json
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest
from _xla import subprocess_env
from helpers import springs_root

import jaxcontinuum as jc
from jaxcontinuum._sweep import _fingerprint
from jaxcontinuum.rod import CustomRouting, FlexibleSegment, TendonRobot

# A module of the user's: a routing function that reads a module constant, a toy model
# that holds it (the springs of tests/helpers.py with k = 1 + 1e4 |r(0)|^2 = 4), and a
# rod robot with it, whose fingerprint is checked too (without solving it).
ROUTED = """
import jax
import jax.numpy as jnp
import numpy as np

import jaxcontinuum as jc
from jaxcontinuum.rod import CustomRouting, FlexibleSegment, TendonRobot

RADIUS = {radius!r}


def helix(s, pitch):
    angle = pitch * s + jnp.array([0.0, 2.0, 4.0])
    return RADIUS * jnp.stack([jnp.cos(angle), jnp.sin(angle), jnp.zeros(3)], axis=-1)


ROUTING = CustomRouting(helix, jnp.asarray(3.0), 3)


class Routed(jc.AbstractEquilibriumModel):
    routing: CustomRouting

    def residual(self, v, phi):
        k = 1.0 + 1e4 * jnp.sum(self.routing.offsets(jnp.zeros(())) ** 2)
        return (k * v + v**3 - phi) / (1.0 + jnp.abs(phi))

    def initial_guess(self, phi):
        return jnp.zeros_like(phi)

    def outputs(self, v, phi):
        return {{"v": v}}


MODEL = Routed(ROUTING)
SEGMENT = dict(length=0.2, youngs_modulus=54e9, shear_modulus=54e9 / 2.6, outer_radius=0.7e-3, num_disks=3)
ROBOT = TendonRobot(segments=(FlexibleSegment(routing=ROUTING, **SEGMENT),), termination=(0, 0, 0))
FORCES = np.linspace(0.0, 30.0, 24).reshape(12, 2)
"""

RESUME = """
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
sys.path.insert(0, {directory!r})
import jaxcontinuum as jc
from jaxcontinuum._sweep import _fingerprint
import routed
seen = []
jc.sweep(routed.MODEL, routed.FORCES, out={out!r}, chunk_size=4, progress=lambda d, t: seen.append(d))
print(json.dumps({{"seen": seen, "robot": _fingerprint(routed.ROBOT)}}))
"""


def _load(directory, monkeypatch):
    """`routed` from `directory`, under the module name a second process gives it."""
    spec = importlib.util.spec_from_file_location("routed", directory / "routed.py")
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "routed", module)
    spec.loader.exec_module(module)
    return module


def _write(tmp_path):
    first, changed = tmp_path / "first", tmp_path / "changed"
    for directory, radius in ((first, 0.01), (changed, 0.0101)):
        directory.mkdir()
        (directory / "routed.py").write_text(ROUTED.format(radius=radius))
    return first, changed


# A second process imports jax and compiles the sweep anew (~8 s): slow stage.
@pytest.mark.slow
def test_custom_routing_sweep_resumes_in_another_process(tmp_path, monkeypatch):
    first, changed = _write(tmp_path)
    out = tmp_path / "sweep"
    routed = _load(first, monkeypatch)

    def stop_after_one(done, total):
        raise KeyboardInterrupt  # an interrupted sweep

    with pytest.raises(KeyboardInterrupt):
        jc.sweep(routed.MODEL, routed.FORCES, out=out, chunk_size=4, progress=stop_after_one)
    assert [p.name for p in out.glob("chunk_*.npz")] == ["chunk_000000.npz"]

    script = RESUME.format(directory=str(first), out=str(out))
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300, env=subprocess_env()
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    # The second process starts from the 4 samples on disk and solves the other 8.
    assert report["seen"] == [4, 8, 12]
    # The rod robot with the same routing has the same fingerprint there as here.
    assert report["robot"] == _fingerprint(routed.ROBOT)
    res = jc.load_sweep(out)
    assert np.all(res["result"] == 0)
    # k = 1 + 1e4 * 3 * 0.01^2 = 4; converged to |w| <= 1e-9, so v to 1e-9 (1 + f) / k.
    np.testing.assert_allclose(res["value"], springs_root(routed.FORCES, 4.0), rtol=0, atol=1e-9 * 31 / 4)

    # The same routing with another radius (the function's code unchanged, the module
    # constant it reads changed) is another sweep: refused, never resumed.
    other = _load(changed, monkeypatch)
    assert _fingerprint(other.ROBOT) != _fingerprint(routed.ROBOT)
    with pytest.raises(ValueError, match="different sweep.*model"):
        jc.sweep(other.MODEL, other.FORCES, out=out, chunk_size=4)


def _offsets(radius):
    def fn(s, pitch):
        angle = pitch * s + jnp.array([0.0, 2.0, 4.0])
        return radius * jnp.stack([jnp.cos(angle), jnp.sin(angle), jnp.zeros(3)], axis=-1)

    return fn


def test_fingerprint_of_a_function_follows_its_code_and_closure(tmp_path, monkeypatch):
    # The same module executed twice (as in two processes: new function objects at new
    # addresses) gives the same fingerprints; a changed module constant that the
    # function reads gives others.
    first, changed = _write(tmp_path)
    a, b, other = _load(first, monkeypatch), _load(first, monkeypatch), _load(changed, monkeypatch)
    assert a.helix is not b.helix
    for name in ("MODEL", "ROBOT"):
        assert _fingerprint(getattr(a, name)) == _fingerprint(getattr(b, name))
        assert _fingerprint(getattr(a, name)) != _fingerprint(getattr(other, name))

    # Two function objects of the same code and closure are one routing; another
    # closed-over value or another body is another routing.
    def robot(fn):
        routing = CustomRouting(fn, jnp.asarray(3.0), 3)
        seg = FlexibleSegment(
            length=0.2, youngs_modulus=54e9, shear_modulus=54e9 / 2.6, outer_radius=0.7e-3, routing=routing, num_disks=3
        )
        return TendonRobot(segments=(seg,), termination=(0, 0, 0))

    def body(s, pitch):
        angle = pitch * s + jnp.array([0.0, 2.0, 4.0])
        return 0.01 * jnp.stack([jnp.sin(angle), jnp.cos(angle), jnp.zeros(3)], axis=-1)

    a, b = _offsets(0.01), _offsets(0.01)
    assert a is not b
    assert _fingerprint(robot(a)) == _fingerprint(robot(b))
    assert _fingerprint(robot(a)) != _fingerprint(robot(_offsets(0.02)))
    assert _fingerprint(robot(a)) != _fingerprint(robot(body))
