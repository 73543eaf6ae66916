"""`jaxcontinuum export`: a tendon rod robot as a MuJoCo model (also from a robot file:
the same model), solved disk poses as CSV and JSON, and the errors for what a format
cannot hold."""

import json

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxcontinuum as jc  # noqa: E402
from jaxcontinuum import export  # noqa: E402
from jaxcontinuum.cli import main  # noqa: E402
from jaxcontinuum.cli._adapters import ADAPTERS  # noqa: E402

# MINIR-II: its cases compile in seconds. Two tendon displacements [m] per case.
MINIR_CASES = [
    {"tendon_displacements": [1e-3] + [0.0] * 11},
    {"tendon_displacements": [0, 0, 1e-3, 0, 0, 5e-4, 0, 0, 0, 0, 0, 2e-4]},
]


def test_export_mjcf_from_a_preset_and_a_robot_file(tmp_path, capsys):
    xml = tmp_path / "robot.xml"
    assert main(["export", "rao2021", "--format", "mjcf", "-o", str(xml), "--links-per-gap", "2"]) == 0
    assert "actuators tension_<i> take tendon tensions [N]" in capsys.readouterr().out
    robot = jc.presets.rao2021()
    assert xml.read_text() == export.to_mjcf(robot, links_per_gap=2)
    # Our robot file -> MJCF: the same model as from the robot itself.
    toml = tmp_path / "robot.toml"
    assert main(["robot", "rao2021", "-o", str(toml)]) == 0
    again = tmp_path / "again.xml"
    assert main(["export", str(toml), "--format", "mjcf", "-o", str(again), "--links-per-gap", "2"]) == 0
    assert again.read_text() == xml.read_text()
    # The displacement-controlled preset: cable actuators.
    ftdcr = tmp_path / "ftdcr_v4.xml"
    assert main(["export", "ftdcr_v4", "--format", "mjcf", "-o", str(ftdcr)]) == 0
    assert 'name="displacement_8"' in ftdcr.read_text()

    mujoco = pytest.importorskip("mujoco", reason="loading the model needs MuJoCo: pip install 'jaxcontinuum[mujoco]'")
    model = mujoco.MjModel.from_xml_path(str(xml))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    tip = data.xpos[model.body(f"disk_{robot.num_disks - 1}").id]
    np.testing.assert_allclose(tip, [0.0, 0.0, float(robot.length)], atol=1e-15)


def test_export_refusals(tmp_path, capsys):
    out = tmp_path / "robot.xml"
    assert main(["export", "takobot", "--format", "mjcf", "-o", str(out)]) == 2
    assert "exports a jaxcontinuum.rod.TendonRobot" in capsys.readouterr().err
    assert main(["export", "dong2025", "--format", "mjcf", "-o", str(out)]) == 2
    assert "Its tendon rod, `rod`, can be exported" in capsys.readouterr().err
    assert main(["export", "minir2", "--format", "poses-csv", "-o", str(out)]) == 2
    assert "needs --input CASES.json" in capsys.readouterr().err
    assert not out.exists()


def test_export_poses_of_solved_cases(tmp_path, capsys):
    cases = tmp_path / "cases.json"
    cases.write_text(json.dumps({"cases": MINIR_CASES}))
    files = {}
    for fmt in ("csv", "json"):
        files[fmt] = tmp_path / f"poses.{fmt}"
        assert main(["export", "minir2", "--format", f"poses-{fmt}", "-i", str(cases), "-o", str(files[fmt])]) == 0
    assert "wrote the poses of 4 disks x 2 case(s)" in capsys.readouterr().out
    # The frames of the library's own batched solve (the command's compiled program).
    adapter = ADAPTERS["minir2"]
    robot = adapter.build()
    columns = {"tendon_displacements": np.asarray([c["tendon_displacements"] for c in MINIR_CASES])}
    sol = jc.solve_batch(robot, adapter.actuation(robot, columns), chunk_size=64)
    frames = np.asarray(sol.outputs.disk_frames)
    for path in files.values():
        poses, converged = export.load_poses(path)
        assert converged.all()
        np.testing.assert_allclose(export.poses_to_frames(poses), frames, atol=1e-12)
