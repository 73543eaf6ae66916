"""The `jaxcontinuum` command line, called in-process through `main` (so every test
shares one compilation of the batched solve: all batches here have the compiled shape 8)
and once through the installed console script."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import jax

# Before jaxcontinuum makes any array (tests/conftest.py does too; twice is harmless,
# and the module stays correct on its own).
jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxcontinuum as jc  # noqa: E402
from jaxcontinuum.cli import main  # noqa: E402
from jaxcontinuum.cli._adapters import ADAPTERS  # noqa: E402

ROBOT = "rao2021"

# Three ordinary cases, then one that cannot converge (a million newtons on one tendon:
# the solver gives up fast, with non-finite tip numbers that must become JSON nulls).
GOOD_CASES = [
    {"tensions": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
    {"tensions": [1.0, 0.0, 0.0, 2.0, 0.0, 0.0], "tip_force": [0.1, 0.0, 0.0]},
    {"tensions": [0.0, 3.0, 0.0, 0.0, 0.0, 1.5], "tip_moment": [0.0, 0.01, 0.0]},
]
FAILING_CASE = {"tensions": [1e6, 0.0, 0.0, 0.0, 0.0, 0.0]}


def _write_cases(path: Path, cases) -> Path:
    path.write_text(json.dumps({"cases": cases}))
    return path


def _loads(case) -> jc.RodLoads:
    return jc.RodLoads(
        np.asarray(case["tensions"], float),
        np.asarray(case.get("tip_force", [0.0, 0.0, 0.0]), float),
        np.asarray(case.get("tip_moment", [0.0, 0.0, 0.0]), float),
    )


@pytest.fixture(scope="module")
def robot():
    return jc.presets.get(ROBOT)


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """One `jaxcontinuum solve` run over GOOD_CASES + FAILING_CASE (padded to 8)."""
    tmp = tmp_path_factory.mktemp("solve")
    cases = _write_cases(tmp / "cases.json", GOOD_CASES + [FAILING_CASE])
    out = tmp / "results.json"
    rc = main(["solve", ROBOT, "--input", str(cases), "--output", str(out)])
    return rc, out


@pytest.fixture(scope="module")
def results(solved):
    rc, out = solved
    assert rc == 0
    return json.loads(out.read_text())


# ---- solve ---------------------------------------------------------------------------


def test_solve_matches_direct_solve(results, robot):
    assert results["robot"] == ROBOT
    assert len(results["results"]) == len(GOOD_CASES) + 1
    for case, res in zip(GOOD_CASES, results["results"]):
        sol = jc.solve(robot, _loads(case))
        out = sol.outputs
        assert res["converged"] is True and bool(sol.converged)
        np.testing.assert_allclose(res["tip_position"], out.tip_position, rtol=0, atol=1e-12)
        np.testing.assert_allclose(res["tip_rotation"], out.tip_rotation, rtol=0, atol=1e-12)
        np.testing.assert_allclose(res["disk_positions"], out.disk_frames[:, :3, 3], rtol=0, atol=1e-12)
        assert res["residual"] <= jc.default_tol(np.float64)


def test_solve_schema(results, robot):
    assert set(results) == {"robot", "results"}
    keys = {"tip_position", "tip_rotation", "disk_positions", "converged", "residual", "iterations"}
    for res in results["results"]:
        assert set(res) == keys
        assert isinstance(res["converged"], bool)
        assert isinstance(res["iterations"], int) and res["iterations"] >= 0
        assert np.shape(res["tip_position"]) == (3,)
        assert np.shape(res["tip_rotation"]) == (3, 3)
        assert np.shape(res["disk_positions"]) == (robot.num_disks, 3)
    # The unloaded robot's guess is its solution (no iteration); a tip force bends the
    # rod away from the guess, so Newton iterates.
    assert results["results"][0]["iterations"] == 0 and results["results"][1]["iterations"] >= 1
    first = results["results"][0]
    # Unloaded: straight up, base disk first at the origin, tip at the full length.
    np.testing.assert_allclose(first["disk_positions"][0], [0.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(first["tip_position"], [0.0, 0.0, 0.4], atol=1e-9)
    np.testing.assert_allclose(first["tip_rotation"], np.eye(3), atol=1e-9)


def test_solve_reports_non_converged_case(results, solved):
    # Read the raw text too: strict JSON (no NaN / Infinity tokens).
    text = solved[1].read_text()
    assert "NaN" not in text and "Infinity" not in text
    failed = results["results"][-1]
    assert failed["converged"] is False
    assert failed["residual"] is None or failed["residual"] > jc.default_tol(np.float64)
    # The others are intact.
    assert all(r["converged"] for r in results["results"][:-1])


def test_solve_rejects_negative_tension(tmp_path, capsys):
    cases = _write_cases(tmp_path / "cases.json", [GOOD_CASES[0], {"tensions": [0, 0, -1.0, 0, 0, 0]}])
    out = tmp_path / "results.json"
    rc = main(["solve", ROBOT, "--input", str(cases), "--output", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "cases[1].tensions[2]" in err and "negative" in err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cases.json"]  # no temp files


@pytest.mark.parametrize("command", ["solve", "workspace"])
def test_workers_must_be_a_positive_integer(tmp_path, capsys, command):
    files = (
        ["-i", str(tmp_path / "c.json"), "-o", str(tmp_path / "r.json")]
        if command == "solve"
        else ["--out", str(tmp_path / "ws")]
    )
    assert main([command, ROBOT, *files, "--workers", "0"]) == 2
    assert "--workers: expected a positive integer, got 0" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_solve_wrong_tensions_length(tmp_path, capsys):
    cases = _write_cases(tmp_path / "cases.json", [GOOD_CASES[0], {"tensions": [1.0, 2.0]}])
    out = tmp_path / "results.json"
    rc = main(["solve", ROBOT, "-i", str(cases), "-o", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "cases[1].tensions has 2 entries; expected 6" in err
    assert not out.exists()


@pytest.mark.parametrize(
    "case, message",
    [
        ({"tip_force": [0, 0, 1]}, "cases[0] is missing 'tensions'"),
        ({"tensions": [0, 0, 0, 0, 0, float("nan")]}, "cases[0].tensions[5] = nan is not finite"),
        ({"tensions": [0] * 6, "tip_force": [0, 1]}, "cases[0].tip_force has 2 entries; expected 3"),
        ({"tensions": [0] * 6, "tip_moment": [0, float("inf"), 0]}, "cases[0].tip_moment[1] = inf"),
        ({"tensions": [0, "1", 0, 0, 0, 0]}, 'cases[0].tensions[1] = "1" is not a number'),
        ({"tensions": [0] * 6, "tip_forces": [1, 0, 0]}, "unknown key(s) 'tip_forces'"),
        ([0] * 6, "cases[0] must be an object"),
    ],
)
def test_solve_validation_messages(tmp_path, capsys, case, message):
    cases = _write_cases(tmp_path / "cases.json", [case])
    out = tmp_path / "results.json"
    assert main(["solve", ROBOT, "-i", str(cases), "-o", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_solve_unwritable_output(tmp_path, capsys):
    cases = _write_cases(tmp_path / "cases.json", GOOD_CASES)
    out = tmp_path / "missing-dir" / "results.json"
    assert main(["solve", ROBOT, "-i", str(cases), "-o", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["solve", ROBOT, "-i", str(cases), "-o", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_solve_refuses_outputs_that_are_not_regular_files(tmp_path, capsys):
    cases = _write_cases(tmp_path / "cases.json", GOOD_CASES)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for out in (str(fifo), "/dev/full"):
        assert main(["solve", ROBOT, "-i", str(cases), "-o", out]) == 2
        captured = capsys.readouterr()
        assert "not a regular file" in captured.err and "Solving" not in captured.out
    assert fifo.is_fifo() and os.path.exists("/dev/full") and not os.path.isfile("/dev/full")


def test_sigterm_leaves_the_earlier_output_and_no_temporary(tmp_path, capsys, monkeypatch):
    import signal

    import jaxcontinuum.cli.solve as solve_command

    cases = _write_cases(tmp_path / "cases.json", GOOD_CASES)
    out = tmp_path / "results.json"
    out.write_text("earlier")

    def terminated(*args, **kwargs):  # SIGTERM arrives while the batch is being solved
        os.kill(os.getpid(), signal.SIGTERM)
        raise AssertionError("SIGTERM did not interrupt the run")

    monkeypatch.setattr(solve_command, "solve_batch", terminated)
    previous = signal.getsignal(signal.SIGTERM)
    assert main(["solve", ROBOT, "-i", str(cases), "-o", str(out)]) == 143
    assert "terminated" in capsys.readouterr().err
    assert out.read_text() == "earlier"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cases.json", "results.json"]
    assert signal.getsignal(signal.SIGTERM) is previous  # main restores the handler


def test_unknown_preset_lists_known_names(tmp_path, capsys):
    cases = _write_cases(tmp_path / "cases.json", GOOD_CASES)
    rc = main(["solve", "no_such_robot", "-i", str(cases), "-o", str(tmp_path / "r.json")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "no_such_robot" in err
    for name in jc.presets.PRESETS:
        assert name in err


@pytest.mark.parametrize(
    "content, message",
    [
        (
            b'{"cases": [{"tensions": [' + b"9" * 400 + b", 0, 0, 0, 0, 0]}]}",
            "cases[0].tensions[0] is an integer of 400 digits",
        ),
        (b'{"cases": [{"tensions": [' + b"9" * 5000 + b", 0, 0, 0, 0, 0]}]}", "is not valid JSON: Exceeds the limit"),
        (b"\xff\xfe\x00{\x00", "is not UTF-8 text (byte 0"),
        (b"[" * 100000 + b"]" * 100000, "is not valid JSON: nested too deeply"),
    ],
    ids=["400-digit integer", "5000-digit integer", "not UTF-8", "nested 100000 deep"],
)
def test_solve_refuses_case_files_that_do_not_parse(tmp_path, capsys, content, message):
    """Exit 2 with a message naming the file (before: a traceback and exit 1)."""
    cases = tmp_path / "cases.json"
    cases.write_bytes(content)
    out = tmp_path / "results.json"
    assert main(["solve", ROBOT, "-i", str(cases), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cases.json"]


@pytest.mark.parametrize(
    "old, new, message",
    [
        ('kind = "rao2021"', 'kind = "takobot"', "kind = 'takobot' needs a jaxcontinuum.lumped.TakoBot model"),
        ("num_disks = 10", "num_disks = 10.5", "FlexibleSegment.num_disks must be an integer"),
        ("interface_iterations = 2", "interface_iterations = 1000000000000", "interface_iterations must be an integer"),
        ('type = "jaxcontinuum.rod.RK4"', 'type = "diffrax.Kvaerno5"', "Kvaerno5 is an implicit method"),
    ],
)
def test_bad_robot_file_values_are_usage_errors(tmp_path, capsys, old, new, message):
    # The module-tree format (still read), whose keys these edits change.
    path = jc.io.save_robot(jc.presets.rao2021(), tmp_path / "robot.toml", tree=True)
    path.write_text(path.read_text().replace(old, new, 1))
    cases = _write_cases(tmp_path / "cases.json", GOOD_CASES)
    out = tmp_path / "results.json"
    assert main(["solve", str(path), "-i", str(cases), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "robot.toml" in err and message in err
    assert not out.exists()


# ---- workspace -----------------------------------------------------------------------


def test_workspace(tmp_path, robot, capsys):
    out = tmp_path / "ws"
    rc = main(
        ["workspace", ROBOT, "--samples", "8", "--seed", "3", "--out", str(out), "--chunk-size", "8", "--workers", "1"]
    )
    assert rc == 0
    stdout = capsys.readouterr().out
    assert "8/8" in stdout and "ETA" in stdout and "converged" in stdout
    with np.load(out / "workspace.npz") as data:
        assert data["tip_positions"].shape == (8, 3)
        assert data["actuations"].shape == (8, robot.num_tendons)
        assert data["converged"].shape == (8,) and data["converged"].dtype == bool
        np.testing.assert_array_equal(data["actuations"], jc.sample_tensions(robot, 8, 3))
        assert data["seed"] == 3 and data["seed"].dtype == np.int64  # read without allow_pickle
        assert data["converged"].all()
        tips = data["tip_positions"]
    # Inextensible-ish robot of 0.4 m: every tip within its length of the base.
    assert np.all(np.linalg.norm(tips, axis=1) <= 0.4 + 1e-6)
    png = (out / "workspace.png").read_bytes()
    assert len(png) > 1000 and png.startswith(b"\x89PNG\r\n\x1a\n")
    assert sorted(p.name for p in out.iterdir()) == ["workspace.npz", "workspace.png"]


@pytest.mark.parametrize(
    "option, value, message",
    [
        ("--samples", "1000000000000", "--samples/-n: expected an integer in [1, 10000000], got 1000000000000"),
        ("--samples", "0", "--samples/-n: expected an integer in [1, 10000000], got 0"),
        ("--seed", str(2**64), f"--seed: expected an integer in [0, 2**63 - 1], got {2**64}"),
        ("--seed", str(2**63), "--seed: expected an integer in [0, 2**63 - 1]"),
        ("--seed", "-1", "--seed: expected an integer in [0, 2**63 - 1], got -1"),
    ],
)
def test_workspace_bounds_samples_and_seed(tmp_path, capsys, option, value, message):
    """Refused while parsing the arguments: a trillion samples ran out of memory, and a
    seed beyond int64 was stored as a pickled object."""
    assert main(["workspace", ROBOT, option, value, "--out", str(tmp_path / "ws")]) == 2
    assert message in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_workspace_npz_reads_without_pickle(tmp_path):
    from jaxcontinuum.cli.workspace import npz_arrays

    seed = 2**63 - 1  # the largest seed the command takes
    arrays = npz_arrays(np.zeros((2, 3)), np.ones((2, 6)), "tensions", [True, False], [0.0, 1.0], [3, 4], ROBOT, seed)
    np.savez(tmp_path / "workspace.npz", **arrays)
    with np.load(tmp_path / "workspace.npz") as data:  # allow_pickle=False
        assert int(data["seed"]) == seed and data["seed"].dtype == np.int64
        assert str(data["robot"]) == ROBOT and str(data["actuation_key"]) == "tensions"
        assert all(data[k].dtype != object for k in data.files)
    with pytest.raises(OverflowError):
        npz_arrays(np.zeros((2, 3)), np.ones((2, 6)), "tensions", [True, False], [0.0, 1.0], [3, 4], ROBOT, 2**64)


def test_sample_tensions(robot):
    a = jc.sample_tensions(robot, 4000, seed=1)
    assert a.shape == (4000, robot.num_tendons)
    np.testing.assert_array_equal(a, jc.sample_tensions(robot, 4000, seed=1))
    assert not np.array_equal(a, jc.sample_tensions(robot, 4000, seed=2))
    assert np.all(a >= 0) and np.all(a <= np.asarray(robot.max_tension))
    slack = np.mean(a == 0, axis=0)
    assert np.all((slack > 0.45) & (slack < 0.55))


def test_solve_batch_chunks_pad_and_keep_order(robot):
    # 11 cases in chunks of 8: a full chunk, then 3 padded to 8 (the compiled shape).
    order = [0, 1, 2, 2, 1, 0, 0, 1, 2, 1, 0]
    cases = [GOOD_CASES[k] for k in order]
    loads = jax.tree_util.tree_map(lambda *x: np.stack(x), *(_loads(c) for c in cases))
    calls = []
    sol = jc.solve_batch(robot, loads, chunk_size=8, workers=2, progress=lambda d, t: calls.append((d, t)))
    assert calls == [(8, 11), (11, 11)]
    tips = sol.outputs.tip_position
    assert tips.shape == (11, 3) and np.asarray(sol.converged).all()
    for i, k in enumerate(order):
        np.testing.assert_array_equal(tips[i], tips[order.index(k)])
    # The two chunks ran at once in two threads; one at a time (the default) they give
    # the same solutions, bit for bit.
    one = jc.solve_batch(robot, loads, chunk_size=8)
    np.testing.assert_array_equal(one.outputs.tip_position, tips)
    np.testing.assert_array_equal(one.num_steps, sol.num_steps)


def test_compiled_chunk_size():
    assert jc.compiled_chunk_size(3, 1024) == 8
    assert jc.compiled_chunk_size(8, 1024) == 8
    assert jc.compiled_chunk_size(9, 1024) == 16
    assert jc.compiled_chunk_size(1000, 1024) == 1024
    assert jc.compiled_chunk_size(5000, 128) == 128
    assert jc.compiled_chunk_size(3, 2) == 2
    # With workers, a batch of at most `workers` chunks is split over them.
    assert jc.compiled_chunk_size(256, 256, 2) == 128
    assert jc.compiled_chunk_size(200, 256, 2) == 128
    assert jc.compiled_chunk_size(257, 256, 2) == 256
    assert jc.compiled_chunk_size(1000, 256, 2) == 256
    assert jc.compiled_chunk_size(11, 8, 2) == 8
    assert jc.compiled_chunk_size(12, 1024, 3) == 8  # never below 8


# ---- presets, help, console script ---------------------------------------------------


def test_help_lists_units(capsys):
    assert main(["solve", "--help"]) == 0
    text = capsys.readouterr().out
    for unit in ("[N]", "[N m]", "[m]"):
        assert unit in text
    assert main(["workspace", "--help"]) == 0
    text = capsys.readouterr().out
    assert "[N]" in text and "[m]" in text and "[mm]" in text
    assert main([]) == 2  # a command is required


def test_presets_console_script():
    script = Path(sys.executable).parent / "jaxcontinuum"
    if script.exists():
        cmd = [str(script), "presets"]
    elif shutil.which("jaxcontinuum"):
        cmd = [shutil.which("jaxcontinuum"), "presets"]
    else:  # not installed as a package: the module is the same entry point
        cmd = [sys.executable, "-m", "jaxcontinuum.cli", "presets"]
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == len(jc.presets.PRESETS)
    for name, preset in ADAPTERS.items():
        assert any(line.startswith(name + " ") and preset.summary in line for line in lines)


# ---- --jacobian ----------------------------------------------------------------------


def test_solve_jacobian_matches_finite_differences(tmp_path, robot):
    """`--jacobian` (implicit function theorem) against central differences of solves of
    the same compiled batch (8 cases: the base case and +-h on tensions 1 and 4)."""
    case = GOOD_CASES[1]
    cases = _write_cases(tmp_path / "cases.json", [case])
    out = tmp_path / "results.json"
    assert main(["solve", ROBOT, "-i", str(cases), "-o", str(out), "--jacobian"]) == 0
    res = json.loads(out.read_text())["results"][0]
    jac = np.asarray(res["jacobian"])
    assert jac.shape == (3, robot.num_tendons)

    h = 1e-4  # N; central differences: error ~ h^2 |d3p/dt3| << 1e-8 m/N here
    base = _loads(case)
    perturbed = []
    for j in (0, 3):
        for sign in (1.0, -1.0):
            t = np.array(base.tensions)
            t[j] += sign * h
            perturbed.append(t)
    tensions = np.stack(perturbed)
    loads = jc.RodLoads(tensions, np.repeat(np.asarray(base.tip_force)[None], 4, 0), np.zeros((4, 3)))
    sol = jc.solve_batch(robot, loads, chunk_size=8)
    assert np.all(sol.converged)
    tips = sol.outputs.tip_position
    for k, j in enumerate((0, 3)):
        fd = (tips[2 * k] - tips[2 * k + 1]) / (2 * h)
        np.testing.assert_allclose(jac[:, j], fd, rtol=0, atol=1e-7)
    # Tendon 1 (at +y) bends the robot towards +y.
    assert jac[1, 0] > 0.01


# ---- robot files as ROBOT ------------------------------------------------------------


def test_robot_command_and_file_as_robot(tmp_path, results, capsys):
    """`jaxcontinuum robot` writes a file; `solve FILE` gives the preset's results."""
    path = tmp_path / "robot.toml"
    assert main(["robot", ROBOT, "-o", str(path)]) == 0
    assert path.read_text().startswith('format = "jaxcontinuum-robot"')
    cases = _write_cases(tmp_path / "cases.json", GOOD_CASES)
    out = tmp_path / "results.json"
    assert main(["solve", str(path), "-i", str(cases), "-o", str(out)]) == 0
    from_file = json.loads(out.read_text())
    assert from_file["robot"] == "robot.toml"
    for a, b in zip(from_file["results"], results["results"]):
        assert a == b  # bit for bit: the same robot, the same compiled solve


def test_robot_file_errors(tmp_path, capsys):
    cases = _write_cases(tmp_path / "cases.json", GOOD_CASES)
    out = tmp_path / "r.json"
    missing = tmp_path / "nope.toml"
    assert main(["solve", str(missing), "-i", str(cases), "-o", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text('format = "jaxcontinuum-robot"\nversion = 1\nkind = "rao2021"\n[model\n')
    assert main(["solve", str(bad), "-i", str(cases), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "not valid TOML" in err and "line 4" in err
    assert main(["robot", ROBOT, "-o", str(tmp_path / "robot.yaml")]) == 2
    assert "give a .toml or .json" in capsys.readouterr().err
    assert not out.exists()


def test_draw_command(tmp_path, robot, capsys):
    cases = _write_cases(tmp_path / "cases.json", GOOD_CASES[:2] + [FAILING_CASE])
    png = tmp_path / "shapes.png"
    assert main(["draw", ROBOT, "-i", str(cases), "-o", str(png)]) == 0
    assert png.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    assert "drew 2 shape(s)" in capsys.readouterr().out  # the failing case is left out
    # The drawing's eyelets: tendon 1 (at +y, 10 mm) on the base disk; tendons 1-3 end
    # at the end of segment 1, so they are absent (NaN) on the tip disk.
    from jaxcontinuum.cli._adapters._rod import rod_drawing

    sol = jc.solve_batch(robot, _loads_batch(GOOD_CASES[:1]), chunk_size=8)
    d = rod_drawing(robot, sol.outputs, 0)
    np.testing.assert_allclose(d["eyelets"][0, 0], [0.0, 0.01, 0.0], atol=1e-15)
    assert np.isnan(d["eyelets"][-1, :3]).all() and np.isfinite(d["eyelets"][-1, 3:]).all()
    assert d["frames"].shape == (robot.num_disks, 4, 4)


def _loads_batch(cases):
    loads = [_loads(c) for c in cases]
    return jc.RodLoads(
        *(np.stack([np.asarray(getattr(x, k)) for x in loads]) for k in ("tensions", "tip_force", "tip_moment"))
    )
