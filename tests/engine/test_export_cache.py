"""The cache of exported (traced and lowered) solver programs (`jaxcontinuum._cache`,
which `enable_cache` and the command line turn on), on the toy spring model: an entry written by one call
is reused by the next (from disk, without tracing), keys separate what must differ, and
every failure falls back to the jitted path with the same results."""

import warnings

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import Springs, springs_root

import jaxcontinuum as jc
from jaxcontinuum import _cache as _export_cache, _checks

MODEL = Springs(jnp.asarray(2.0))
FORCES = np.linspace(-5.0, 40.0, 12 * 2).reshape(12, 2)
# Newton solves every force here within the direct pass, so each `solve_batch` call below
# compiles exactly one program. (Broyden, the "auto" choice for this toy without a
# Jacobian hook, leaves the largest forces to the fallback pass: a second program.)
NEWTON = "newton"


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """The cache on, in a fresh directory, with compiled checks in NaN mode as
    `enable_cache` sets them (runtime checks as callbacks cannot be exported)."""
    monkeypatch.setattr(_checks, "_PROCESS_MODE", "nan")
    monkeypatch.setattr(_export_cache, "_LOADED", {})
    monkeypatch.setattr(_export_cache, "_FAILED", set())
    monkeypatch.setattr(_export_cache, "_WARNED", False)
    directory = tmp_path / "exported"
    _export_cache.enable(directory)
    yield directory
    _export_cache.enable(None)


def _entries(directory):
    return sorted(directory.glob("*.jcx")) if directory.exists() else []


def _check(sol):
    assert np.all(np.asarray(sol.converged))
    np.testing.assert_allclose(sol.value, springs_root(FORCES), rtol=0, atol=1e-10)


def test_off_by_default():
    assert not _export_cache.enabled()
    assert _export_cache.call(lambda m, p: m.residual(p, p), "x", (MODEL, FORCES)) is None


def test_entry_written_then_reused_from_disk(cache, monkeypatch):
    first = jc.solve_batch(MODEL, FORCES, chunk_size=8, solver=NEWTON)
    _check(first)
    (entry,) = _entries(cache)  # one program: chunk of 8, direct budget, no failures
    # A new process: nothing loaded; exporting again is forbidden, so the result must
    # come from the entry on disk.
    monkeypatch.setattr(_export_cache, "_LOADED", {})

    def no_export(*a, **k):
        raise AssertionError("traced again instead of loading the entry")

    monkeypatch.setattr(_export_cache, "_export", no_export)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a fallback would warn
        again = jc.solve_batch(MODEL, FORCES, chunk_size=8, solver=NEWTON)
    assert _entries(cache) == [entry]
    for a, b in zip(jax_leaves(first), jax_leaves(again)):
        np.testing.assert_array_equal(a, b)
    # Other parameter values of the same structure reuse it too (values are not keys).
    other = jc.solve_batch(Springs(jnp.asarray(3.0)), FORCES, chunk_size=8, solver=NEWTON)
    np.testing.assert_allclose(other.value, springs_root(FORCES, k=3.0), rtol=0, atol=1e-10)
    assert _entries(cache) == [entry]


def jax_leaves(tree):
    import jax

    return [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)]


def test_shape_and_budget_are_part_of_the_key(cache):
    # One chunk at a time, so that the chunk shape is `chunk_size` (with two workers a
    # batch this small is split over both; see `compiled_chunk_size`).
    jc.solve_batch(MODEL, FORCES, chunk_size=8, solver=NEWTON, workers=1)
    assert len(_entries(cache)) == 1
    jc.solve_batch(MODEL, FORCES, chunk_size=16, solver=NEWTON, workers=1)  # another chunk shape
    assert len(_entries(cache)) == 2
    from jaxcontinuum._batch import _solve_chunk

    _solve_chunk(MODEL, FORCES[:8], 5, 0, None, NEWTON)  # another (static) iteration budget
    assert len(_entries(cache)) == 3
    _solve_chunk(MODEL, FORCES[:8], 5, 0, None, "broyden")  # another solver
    assert len(_entries(cache)) == 4


def test_damaged_entry_is_rebuilt(cache, monkeypatch):
    jc.solve_batch(MODEL, FORCES, chunk_size=8, solver=NEWTON)
    (entry,) = _entries(cache)
    entry.write_bytes(b"not an entry")
    monkeypatch.setattr(_export_cache, "_LOADED", {})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _check(jc.solve_batch(MODEL, FORCES, chunk_size=8, solver=NEWTON))
    assert _entries(cache) == [entry] and entry.stat().st_size > 1000


def test_unwritable_directory_still_solves(tmp_path, cache):
    blocker = tmp_path / "file"
    blocker.write_text("a file where the directory should be")
    _export_cache.enable(blocker / "exported")
    with pytest.warns(RuntimeWarning, match="cannot write"):
        _check(jc.solve_batch(MODEL, FORCES, chunk_size=8, solver=NEWTON))


class _WithLambda(Springs):
    scale: object = eqx.field(static=True, default=lambda x: x)


def test_unpicklable_static_field_falls_back_to_jit(cache):
    with pytest.warns(RuntimeWarning, match="does not work here"):
        sol = jc.solve_batch(_WithLambda(jnp.asarray(2.0)), FORCES, chunk_size=8)
    _check(sol)
    assert _entries(cache) == []


def test_too_many_entries_are_pruned(cache, monkeypatch):
    monkeypatch.setattr(_export_cache, "MAX_ENTRIES", 2)
    for size in (8, 16, 32):
        jc.solve_batch(MODEL, np.tile(FORCES, (3, 1)), chunk_size=size, workers=1)
    assert len(_entries(cache)) == 2


def _actuation(x):
    return x


def _output(outputs):
    return outputs["v"]


def test_trajectory_optimiser_goes_through_the_cache(cache, monkeypatch):
    from jaxcontinuum._trajectory import optimise_trajectory

    targets = np.array([[0.5, 1.0], [1.0, 1.5], [1.5, 0.2]])  # v; reachable for f in [0, 20]
    kw = dict(num_actuators=2, upper=20.0, chunk_size=4)
    first = optimise_trajectory(MODEL, targets, _actuation, _output, **kw)
    assert first.reachable.all()
    # f = k v + v^3 at the reached v (the closed form, inverted).
    np.testing.assert_allclose(first.actuation, 2.0 * targets + targets**3, rtol=1e-6)
    (entry,) = _entries(cache)
    monkeypatch.setattr(_export_cache, "_LOADED", {})
    monkeypatch.setattr(_export_cache, "_export", lambda *a, **k: (_ for _ in ()).throw(AssertionError))
    again = optimise_trajectory(MODEL, targets, _actuation, _output, **kw)
    np.testing.assert_array_equal(again.actuation, first.actuation)
    assert _entries(cache) == [entry]


def test_cli_ik_actuation_is_keyed_by_value():
    """The command line's `ik` passes its actuation map as a module: it pickles (so the
    cache can key on it), the same robot gives the same key in a new construction, and
    another parameter value is traced, not baked in (same structure, same key)."""
    import pickle

    from jaxcontinuum.cli._adapters import CaseActuation as _CaseActuation, TipOutput as _TipOutput

    robot = jc.presets.snake()
    others = {"tip_force": np.zeros((1, 3)), "tip_moment": np.zeros((1, 3))}
    a = _CaseActuation("snake", "tensions", robot, others)
    b = _CaseActuation("snake", "tensions", jc.presets.snake(), dict(others))
    args = lambda act: (robot, act, _TipOutput("snake", 2), np.zeros(4))
    assert _export_cache._key("k", args(a), ())[0] == _export_cache._key("k", args(b), ())[0]
    assert pickle.loads(pickle.dumps(_TipOutput("snake", 2))) == _TipOutput("snake", 2)
    phi = a(np.array([0.1, 0.0, 0.2, 0.0]))
    np.testing.assert_array_equal(np.asarray(phi.tensions), [0.1, 0.0, 0.2, 0.0])
