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


# ---- bad robot files (issue 31): refused with the file, the key path and the value -----

_TIP_MASS = 'tip_mass = { array = 0.0, dtype = "float64" }'
_NUM_DISKS = "num_disks = 10"
_YOUNG = 'youngs_modulus = { array = 54000000000.0, dtype = "float64" }'


@pytest.mark.parametrize(
    "old, new, message",
    [
        ('kind = "rao2021"', 'kind = "takobot"', "kind = 'takobot' needs a jaxcontinuum.lumped.TakoBot model"),
        ('kind = "rao2021"', "kind = 3", "kind = 3 must be a string"),
        (_TIP_MASS, 'tip_mass = { array = 0.0, dtype = "complex128" }', "tip_mass.dtype = 'complex128' is not one of"),
        (_TIP_MASS, 'tip_mass = { array = 0.0, dtype = "float16" }', "tip_mass.dtype = 'float16' is not one of"),
        (_TIP_MASS, "tip_mass = -1.0", "TendonRobot.tip_mass must be >= 0 and finite, got -1.0"),
        (_TIP_MASS, "tip_mass = nan", "TendonRobot.tip_mass must be >= 0 and finite, got nan"),
        (_TIP_MASS, "tip_mass = " + "9" * 400, "model.fields.tip_mass is an integer of 400 digits"),
        (_TIP_MASS, "tip_mass = { array = " + "9" * 400 + " }", "model.fields.tip_mass: not an array of float64"),
        (
            _NUM_DISKS,
            "num_disks = 10.5",
            "segments[0]: FlexibleSegment.num_disks must be an integer in [1, 1000000], got 10.5",
        ),
        (_NUM_DISKS, "num_disks = true", "FlexibleSegment.num_disks must be an integer in [1, 1000000], got True"),
        (_NUM_DISKS, "num_disks = 1000000000000", "num_disks must be an integer in [1, 1000000]"),
        (
            _YOUNG,
            "youngs_modulus = 1e-300",
            "FlexibleSegment.youngs_modulus must be positive (at least 1 Pa) and finite, got 1e-300",
        ),
        (_YOUNG, "youngs_modulus = -5.0", "FlexibleSegment.youngs_modulus must be positive (at least 1 Pa) and finite"),
        (
            'outer_radius = { array = 0.0007, dtype = "float64" }',
            "outer_radius = 1e-100",
            "FlexibleSegment: E I = 0 is not a normal positive number",
        ),
        (
            "interface_iterations = 2",
            "interface_iterations = 1000000000000",
            "TendonRobot.interface_iterations must be an integer in [0, 100], got 1000000000000",
        ),
        ('type = "jaxcontinuum.rod.RK4"', 'type = "diffrax.Kvaerno5"', "TendonRobot.solver = Kvaerno5 is an implicit"),
        ('type = "jaxcontinuum.rod.RK4"', 'type = "diffrax.Euler"', "expected an explicit Runge-Kutta method"),
    ],
)
def test_bad_values_in_a_robot_file(tmp_path, old, new, message):
    """Each edit of a valid file is refused when loading, naming the file and the key;
    before, these failed later with a traceback, hung while tracing, or (an implicit
    tableau) ran with the wrong integrator. (The module-tree dump, still read.)"""
    path = io.save_robot(jc.presets.rao2021(), tmp_path / "robot.toml", tree=True)
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(io.RobotFileError) as e:
        io.load_robot(path)
    assert "'" + str(path) + "'" in str(e.value) and message in str(e.value)


def test_robot_files_that_do_not_parse(tmp_path):
    """Bytes that are not UTF-8 and nesting deeper than the parser (or the decoder)
    recurses are a `RobotFileError`, not a `UnicodeDecodeError` or `RecursionError`."""
    path = tmp_path / "robot.toml"
    path.write_bytes(b"\xff\xfe\x00format")
    with pytest.raises(io.RobotFileError, match="is not UTF-8 text"):
        io.load_robot(path)
    path.write_text('format = "jaxcontinuum-robot"\nversion = 1\nkind = "x"\nmodel = ' + "[" * 100000 + "]" * 100000)
    with pytest.raises(io.RobotFileError, match="nested too deeply"):
        io.load_robot(path)
    # Shallow enough for the JSON parser, too deep for the decoder's recursion.
    deep = {"format": io.FORMAT, "version": 1, "kind": "x", "model": {"type": "jaxcontinuum.TendonRobot"}}
    path = tmp_path / "robot.json"
    text = json.dumps(deep)[:-2] + ', "fields": {"gravity": ' + "[" * 900 + "]" * 900 + "}}}"
    path.write_text(text)
    with pytest.raises(io.RobotFileError, match="nested too deeply"):
        io.load_robot(path)


def test_arrays_of_other_dtypes_are_not_written(tmp_path):
    robot = eqx.tree_at(lambda r: r.gravity, jc.presets.rao2021(), np.zeros(3, np.float16))
    with pytest.raises(ValueError, match="dtype float16"):
        io.save_robot(robot, tmp_path / "r.toml")
