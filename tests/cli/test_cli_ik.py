"""`jaxcontinuum ik` and `optimise-trajectory` end to end on the snake (slow: compiles the
trajectory optimiser through the equilibrium)."""

import json

import numpy as np
import pytest

import jaxcontinuum as jc
from jaxcontinuum.cli import main
from jaxcontinuum.vertebra import VertebraLoads


@pytest.mark.slow
def test_ik_and_trajectory_commands(tmp_path, capsys):
    robot = jc.presets.snake()
    pulls = ([0.5, 0.0, 0.3, 0.0], [0.6, 0.0, 0.2, 0.0])
    tips = [np.asarray(jc.solve(robot, VertebraLoads(np.array(t))).outputs.tip_position) for t in pulls]
    targets = tmp_path / "targets.json"
    # Two reachable targets (tips of forward solves) and one far out of reach.
    targets.write_text(json.dumps({"targets": [t.tolist() for t in tips] + [[0.5, 0.5, 0.0]]}))
    out = tmp_path / "ik.json"
    assert main(["ik", "snake", "-t", str(targets), "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["actuation_key"] == "tensions" and doc["unit"] == "N"
    r = doc["results"]
    assert [x["reachable"] for x in r] == [True, True, False]
    for x, tip in zip(r[:2], tips):
        assert x["error"] <= 1e-6
        t = np.asarray(x["tensions"])
        assert np.all(t >= 0) and np.all(t <= 2.5 + 1e-12)
        assert t[0] * t[3] == 0 and t[1] * t[2] == 0  # antagonists never pull together
        # A fresh forward solve at the returned tensions lands on the target.
        again = jc.solve(robot, VertebraLoads(t)).outputs.tip_position
        np.testing.assert_allclose(again, tip, atol=2e-6)
    assert r[2]["error"] > 0.1  # unreachable: reported with the closest point
    assert "not reached" in capsys.readouterr().err

    traj = tmp_path / "traj.csv"
    traj.write_text("x_m,y_m\n" + "".join(f"{float(t[0])!r},{float(t[1])!r}\n" for t in tips))
    out2 = tmp_path / "traj.json"
    assert main(["optimise-trajectory", "snake", "-t", str(traj), "-o", str(out2)]) == 0
    r2 = json.loads(out2.read_text())["results"]
    assert all(x["reachable"] for x in r2) and len(r2) == 2


def test_ik_bad_input(tmp_path, capsys):
    bad = tmp_path / "t.json"
    bad.write_text(json.dumps({"targets": [[0.0, 0.0, float("nan")]]}))
    assert main(["ik", "snake", "-t", str(bad), "-o", str(tmp_path / "o.json")]) == 2
    assert "not finite" in capsys.readouterr().err
    bad.write_text(json.dumps({"targets": [[0.0, 0.0, 0.1, 0.2]]}))
    assert main(["ik", "snake", "-t", str(bad), "-o", str(tmp_path / "o.json")]) == 2
    assert "(n, 2) or (n, 3)" in capsys.readouterr().err
    assert main(["ik", "minir2", "-t", str(bad), "-o", str(tmp_path / "o.json")]) == 2
    assert "does not support ik" in capsys.readouterr().err
    csv = tmp_path / "t.csv"
    csv.write_text("x,y\n0,0\n")
    assert main(["optimise-trajectory", "snake", "-t", str(csv), "-o", str(tmp_path / "o.json")]) == 2
    assert "header must be x_m,y_m" in capsys.readouterr().err
    assert not (tmp_path / "o.json").exists()


@pytest.mark.parametrize("command", ["ik", "optimise-trajectory"])
@pytest.mark.parametrize("tol", ["nan", "-1", "0", "inf"])
def test_tol_must_be_positive_and_finite(tmp_path, capsys, command, tol):
    """Refused while parsing the arguments (before: a NaN tolerance showed only after
    the optimisation had run)."""
    out = tmp_path / "o.json"
    assert main([command, "snake", "-t", str(tmp_path / "t"), "-o", str(out), "--tol", tol]) == 2
    assert f"--tol: expected a positive finite number, got '{tol}'" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("tol", [float("nan"), -1.0, 0.0, float("inf")])
def test_library_tol_is_checked_before_compiling(tol):
    from jaxcontinuum._trajectory import optimise_trajectory

    with pytest.raises(ValueError, match="tol must be a positive finite number"):
        optimise_trajectory(None, np.zeros((1, 2)), None, None, num_actuators=4, upper=1.0, tol=tol)


@pytest.mark.parametrize(
    "targets, message",
    [
        ([[0.0, 0.0, 0.1], ["0.1", "0", "0"]], 'targets[1][0] = "0.1" is not a number'),
        ([[0.0, True, 0.1]], "targets[0][1] = true is not a number"),
        (["abc"], 'targets[0] = "abc" must be a list [x, y, z] (or [x, y]) of numbers'),
        ([[0.0, 0.0, 0.1], [0.0, 0.1]], "targets have [2, 3] components"),
    ],
)
def test_ik_refuses_targets_that_are_not_numbers(tmp_path, capsys, targets, message):
    """NumPy would have read "0.1" as 0.1 and true as 1.0; each entry is checked, named
    by its index."""
    path = tmp_path / "t.json"
    path.write_text(json.dumps({"targets": targets}))
    out = tmp_path / "o.json"
    assert main(["ik", "snake", "-t", str(path), "-o", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_ik_refuses_files_that_do_not_parse(tmp_path, capsys):
    out = tmp_path / "o.json"
    path = tmp_path / "t.json"
    for content, message in [
        (b'{"targets": [[' + b"9" * 400 + b", 0, 0]]}", "targets[0][0] is an integer of 400 digits"),
        (b"\xff\xfe\x00", "is not UTF-8 text"),
        (b"[" * 100000 + b"]" * 100000, "nested too deeply"),
    ]:
        path.write_bytes(content)
        assert main(["ik", "snake", "-t", str(path), "-o", str(out)]) == 2
        assert message in capsys.readouterr().err
    csv = tmp_path / "t.csv"
    csv.write_bytes(b"x_m,y_m\n\xff,0\n")
    assert main(["optimise-trajectory", "snake", "-t", str(csv), "-o", str(out)]) == 2
    assert "is not UTF-8 text" in capsys.readouterr().err
    assert not out.exists()
