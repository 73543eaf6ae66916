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
