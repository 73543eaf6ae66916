"""Robot files (TOML / JSON) and shape exports: exact round trips and clear errors."""

import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcontinuum as jc
from jaxcontinuum import io


def _same(a, b):
    """Same pytree structure (static fields included) and bitwise-equal leaves."""
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype and x.shape == y.shape
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("fmt", ["toml", "json"])
@pytest.mark.parametrize("name", sorted(jc.presets.PRESETS))
def test_every_preset_round_trips_exactly(tmp_path, name, fmt):
    robot = jc.presets.get(name)
    path = io.save_robot(robot, tmp_path / f"robot.{fmt}", kind=name)
    back, kind = io.load_robot(path)
    assert kind == name and type(back) is type(robot)
    _same(robot, back)


def test_round_trip_of_a_hybrid_robot_with_odd_values(tmp_path):
    """Rigid segments, helical routing, None fields, floats that need all 17 digits."""
    from helpers import hybrid_robot

    robot = hybrid_robot()
    robot = eqx.tree_at(lambda r: r.tip_mass, robot, jnp.asarray(0.1 + 0.2))
    for fmt in ("toml", "json"):
        back, kind = io.load_robot(io.save_robot(robot, tmp_path / f"h.{fmt}"))
        assert kind == "rao2021"  # the default kind of a TendonRobot
        _same(robot, back)
        assert float(back.tip_mass) == 0.1 + 0.2


def test_hand_written_file_with_plain_numbers(tmp_path):
    text = """
format = "jaxcontinuum-robot"
version = 1
kind = "rao2021"

[model]
type = "jaxcontinuum.rod.TendonRobot"

[model.fields]
termination = [0]
max_tension = [2.0]

[[model.fields.segments]]
type = "jaxcontinuum.rod.FlexibleSegment"
[model.fields.segments.fields]
length = 0.1
youngs_modulus = 60e9
shear_modulus = 23e9
outer_radius = 0.5e-3
num_disks = 5
[model.fields.segments.fields.routing]
type = "jaxcontinuum.rod.StraightRouting"
[model.fields.segments.fields.routing.fields]
offsets_ = [[0.008, 0.0, 0.0]]
"""
    path = tmp_path / "hand.toml"
    path.write_text(text)
    robot, _ = io.load_robot(path)
    assert isinstance(robot, jc.TendonRobot) and robot.num_tendons == 1
    assert float(robot.segments[0].length) == 0.1 and robot.segments[0].num_disks == 5
    # Defaults of omitted fields are the class defaults.
    np.testing.assert_array_equal(robot.gravity, np.zeros(3))


def _doc(tmp_path, model, fmt="json"):
    path = tmp_path / f"r.{fmt}"
    path.write_text(json.dumps({"format": io.FORMAT, "version": 1, "kind": "rao2021", "model": model}))
    return path


def test_errors_name_the_key(tmp_path):
    seg = {
        "type": "jaxcontinuum.rod.FlexibleSegment",
        "fields": {
            "length": -1.0,
            "youngs_modulus": 1e9,
            "shear_modulus": 1e9,
            "outer_radius": 1e-3,
            "routing": {"type": "jaxcontinuum.rod.StraightRouting", "fields": {"offsets_": [[0.01, 0, 0]]}},
        },
    }
    model = {"type": "jaxcontinuum.rod.TendonRobot", "fields": {"segments": [seg], "termination": [0]}}
    with pytest.raises(io.RobotFileError, match=r"model\.fields\.segments\[0\].*length"):
        io.load_robot(_doc(tmp_path, model))
    seg["fields"]["length"] = 0.1
    seg["fields"]["lenght"] = 0.1
    with pytest.raises(io.RobotFileError, match=r"unknown key\(s\) 'lenght'.*FlexibleSegment"):
        io.load_robot(_doc(tmp_path, model))


def test_only_library_classes_are_loaded(tmp_path):
    with pytest.raises(io.RobotFileError, match="only classes of jaxcontinuum"):
        io.load_robot(_doc(tmp_path, {"type": "os.system", "fields": {}}))
    with pytest.raises(io.RobotFileError, match="not a known class"):
        io.load_robot(_doc(tmp_path, {"type": "jaxcontinuum.rod.NoSuchThing", "fields": {}}))


def test_not_a_robot_file(tmp_path):
    p = tmp_path / "x.json"
    p.write_text('{"cases": []}')
    with pytest.raises(io.RobotFileError, match="not a robot file"):
        io.load_robot(p)
    p.write_text('{"format": "jaxcontinuum-robot", "version": 99}')
    with pytest.raises(io.RobotFileError, match="version 99"):
        io.load_robot(p)
    with pytest.raises(ValueError, match=r"\.toml or \.json"):
        io.save_robot(jc.presets.rao2021(), tmp_path / "robot.yaml")


def test_custom_functions_cannot_be_written(tmp_path):
    routing = jc.rod.CustomRouting(lambda s, p: jnp.stack([p, 0.0 * p, 0.0 * p])[None], jnp.asarray(0.01), 1)
    seg = jc.rod.FlexibleSegment(length=0.1, youngs_modulus=1e9, shear_modulus=4e8, outer_radius=1e-3, routing=routing)
    robot = jc.TendonRobot(segments=(seg,), termination=(0,))
    with pytest.raises(ValueError, match="custom functions"):
        io.save_robot(robot, tmp_path / "c.toml")
    assert not (tmp_path / "c.toml").exists()


def test_frames_text_layout_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    frames = np.tile(np.eye(4), (3, 1, 1))
    frames[:, :3, 3] = rng.normal(size=(3, 3))
    text = io.frames_to_text(frames)
    rows = text.strip().splitlines()
    assert len(rows) == 4 and all(len(r.split()) == 12 for r in rows)  # 4 x 4n
    np.testing.assert_array_equal(io.text_to_frames(text), frames)
    io.save_frames(frames, tmp_path / "f.npy")
    np.testing.assert_array_equal(np.load(tmp_path / "f.npy"), frames)
    io.save_frames(frames, tmp_path / "f.txt")
    np.testing.assert_array_equal(io.text_to_frames((tmp_path / "f.txt").read_text()), frames)
    with pytest.raises(ValueError, match=r"\(n, 4, 4\)"):
        io.frames_to_text(np.zeros((3, 3, 3)))


def test_backbone_csv(tmp_path):
    s = np.linspace(0, 0.1, 5)
    pts = np.stack([0 * s, 0 * s, s], axis=1)
    io.save_backbone_csv(pts, tmp_path / "b.csv", arclength=s)
    lines = (tmp_path / "b.csv").read_text().splitlines()
    assert lines[0] == "s_m,x_m,y_m,z_m" and len(lines) == 6
    np.testing.assert_array_equal(np.loadtxt(tmp_path / "b.csv", delimiter=",", skiprows=1)[:, 3], s)
