"""`jc.enable_cache`: the library's persistent caches (JAX's compilation cache and the
cache of exported programs), the directory it picks, what it does to input checks, and
that the programs it must store (a solve, a gradient through one) hold no host callback,
which would keep them out of the cache."""

import logging
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import Springs

import jaxcontinuum as jc
from jaxcontinuum import _cache, _checks

MODEL = Springs(jnp.asarray(2.0))
PHI = jnp.array([1.0, 2.0])
_CONFIG = (
    "jax_compilation_cache_dir",
    "jax_persistent_cache_min_compile_time_secs",
    "jax_persistent_cache_min_entry_size_bytes",
)


@pytest.fixture
def restore(monkeypatch):
    """Whatever a test turns on is off again after it, with JAX's settings as they were."""
    saved = {name: getattr(jax.config, name) for name in _CONFIG}
    monkeypatch.setattr(_cache, "_LOADED", {})
    monkeypatch.setattr(_cache, "_FAILED", set())
    monkeypatch.setattr(_cache, "_WARNED", False)
    yield
    jc.disable_cache()
    for name, value in saved.items():
        jax.config.update(name, value)


def test_the_directory_it_picks(tmp_path, monkeypatch):
    monkeypatch.setenv("JAXCONTINUUM_CACHE_DIR", str(tmp_path / "c"))
    assert _cache.default_directory() == tmp_path / "c"
    monkeypatch.delenv("JAXCONTINUUM_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _cache.default_directory() == tmp_path / "xdg" / "jaxcontinuum"
    monkeypatch.setenv("JAXCONTINUUM_CACHE_DIR", "")
    assert _cache.default_directory() is None


def test_on_then_off(tmp_path, restore, monkeypatch):
    assert not _cache.enabled() and _checks.compiled_checks_mode() == "raise"
    monkeypatch.setenv("JAXCONTINUUM_CACHE_DIR", str(tmp_path))
    assert jc.enable_cache() == tmp_path
    assert _cache.enabled() and (tmp_path / "xla").is_dir()
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "xla")
    assert _checks.compiled_checks_mode() == "nan"
    jc.disable_cache()
    assert not _cache.enabled() and _checks.compiled_checks_mode() == "raise"
    assert jax.config.jax_compilation_cache_dir is None
    # An empty JAXCONTINUUM_CACHE_DIR keeps them off.
    monkeypatch.setenv("JAXCONTINUUM_CACHE_DIR", "")
    assert jc.enable_cache() is None and not _cache.enabled()


def test_a_directory_that_cannot_be_made_warns_and_stays_off(tmp_path, restore):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.warns(RuntimeWarning, match="cannot create .*caches stay off"):
        assert jc.enable_cache(blocker / "cache") is None
    assert not _cache.enabled() and _checks.compiled_checks_mode() == "raise"


def test_bad_input_fails_before_anything_compiles(tmp_path, restore):
    """With the caches on, concrete inputs are checked before tracing: a `ValueError`
    that names the field and its value, and no program exported."""
    jc.enable_cache(tmp_path)
    robot = jc.presets.rao2021()
    with pytest.raises(ValueError, match=r"RodLoads.tensions must be >= 0.*Got \[ 1\. -2\."):
        jc.solve(robot, jc.RodLoads(tensions=jnp.array([1.0, -2.0, 0, 0, 0, 0])))
    with pytest.raises(ValueError, match=r"RodLoads.tip_force must be finite.*nan"):
        jc.solve(robot, jc.RodLoads(tensions=jnp.zeros(6), tip_force=jnp.array([0.0, jnp.nan, 0.0])))
    assert not list((tmp_path / "exported").glob("*"))


def test_checks_compiled_under_a_trace_give_nan_with_the_caches_on(tmp_path, restore):
    """Under the caller's `jit` the values are not known before the program runs; with
    the caches on the check gives NaN (a failed solve), with them off it raises."""
    robot = jc.presets.rao2021()
    bad = jnp.array([1.0, -2.0, 0, 0, 0, 0])
    check = jax.jit(lambda t: robot.check_actuation(jc.RodLoads(tensions=t)).tensions)
    with pytest.raises(Exception, match="tensions must be >= 0"):
        jax.block_until_ready(check(bad))
    jc.enable_cache(tmp_path)
    check = jax.jit(lambda t: robot.check_actuation(jc.RodLoads(tensions=t)).tensions)
    assert np.all(np.isnan(check(bad)))


def test_solve_and_its_gradient_are_stored(tmp_path, restore, monkeypatch):
    """A solve goes through the export cache (a second call, with nothing loaded and
    exporting forbidden, comes from the entry on disk, to the bit), and neither it nor a
    gradient through it holds a host callback: JAX stores both programs."""
    records = []
    handler = logging.Handler()
    handler.emit = lambda record: records.append(record.getMessage())
    logger = logging.getLogger("jax._src.compiler")
    level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.DEBUG)
    try:
        jc.enable_cache(tmp_path)
        first = jc.solve(MODEL, PHI)
        (entry,) = (tmp_path / "exported").glob("*.jcx")
        monkeypatch.setattr(_cache, "_LOADED", {})
        monkeypatch.setattr(_cache, "_export", lambda *a, **k: pytest.fail("exported again"))
        second = jc.solve(MODEL, PHI)
        grad = jax.grad(lambda p: jc.solve(MODEL, p).value[0])(PHI)
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    assert bool(first.converged) and entry.stat().st_size > 0
    np.testing.assert_array_equal(first.value, second.value)
    # Springs: k v + v^3 = f componentwise, so dv0/df0 = 1 / (k + 3 v0^2).
    v0 = float(first.value[0])
    np.testing.assert_allclose(grad, [1 / (2.0 + 3 * v0**2), 0.0], rtol=1e-10)
    assert not [m for m in records if "host callbacks" in m]
    # The gradient's programs (traced under `grad`, so not exported) are in JAX's cache.
    assert list((tmp_path / "xla").glob("jit__solve*"))


def test_warnings_free(tmp_path, restore):
    """Turning the caches on and off warns about nothing."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        jc.enable_cache(tmp_path)
        jc.disable_cache()
