"""Robot descriptions (issue 26): the format people write, read into the same models as
the presets, its JSON Schema, and errors that name the file, the key and what was
expected. Nothing here solves, except the one command-line test at the end."""

import json

import jax
import jsonschema
import numpy as np
import pytest

import jaxcontinuum as jc
from jaxcontinuum import io
from jaxcontinuum._description import _schema
from jaxcontinuum._description._document import differences

HAND_WRITTEN = """
format = "jaxcontinuum-robot"
version = 2
family = "tendon"
gravity = [0, 0, -9.81]

[tip]
mass = "5 g"

[[segments]]
length = "120 mm"
youngs_modulus = "60 GPa"
poisson_ratio = 0.3
outer_radius = "0.6 mm"
density = 6450
disks = { spacing = "20 mm", mass = "0.5 g", radius = "8 mm" }

[[segments]]
kind = "rigid"
length = "10 mm"
mass = "2 g"

[[segments]]
length = "80 mm"
youngs_modulus = "60 GPa"
shear_modulus = "23 GPa"
outer_radius = "0.5 mm"
disks = { count = 4, radius = "8 mm" }

[[tendons]]
name = "up"
angle = "90 deg"
radius = "6 mm"
ends_at = 1
max_tension = "4 N"

[[tendons]]
name = "left"
offset = ["-6 mm", 0, 0]
ends_at = 3
max_tension = 4

[numerics]
steps_per_disk = [2, 2]
"""


def _write(tmp_path, text, name="robot.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_hand_written_description_reads_as_its_design(tmp_path):
    robot, kind = io.load_robot(_write(tmp_path, HAND_WRITTEN))
    assert kind == "rao2021" and isinstance(robot, jc.TendonRobot)
    flex1, rigid, flex2 = robot.segments
    assert float(flex1.length) == 0.12 and flex1.num_disks == 6  # 120 mm / 20 mm spacing
    assert float(flex1.shear_modulus) == 60e9 / 2.6 and float(flex2.shear_modulus) == 23e9
    assert float(flex1.disk_mass) == 0.5e-3 and float(rigid.mass) == 2e-3 and float(robot.tip_mass) == 5e-3
    # The rigid segment's centre of mass defaults to its midpoint, as in code.
    np.testing.assert_array_equal(rigid.center_of_mass, [0.0, 0.0, 0.005])
    assert robot.termination == (0, 2)  # 1-based segment numbers in the file
    np.testing.assert_allclose(flex1.routing.offsets_, [[0.0, 6e-3, 0.0], [-6e-3, 0.0, 0.0]], atol=1e-18)
    np.testing.assert_array_equal(robot.max_tension, [4.0, 4.0])
    assert flex1.steps_per_disk == 2 and robot.disk_gravity == "discrete"  # numerics defaults
    # Written back and read again: the same robot, and a document the schema accepts.
    doc = io.describe_robot(robot)
    jsonschema.validate(json.loads(json.dumps(doc)), io.robot_schema())
    back, _ = io.build_robot(doc)
    assert differences(robot, back) == []
    # A disk by its size and material: a full 8 mm disc, 1 mm thick, of aluminium.
    disks = HAND_WRITTEN.replace('mass = "0.5 g", radius', 'thickness = "1 mm", density = 2700, radius')
    seg = io.load_robot(_write(tmp_path, disks))[0].segments[0]
    assert float(seg.disk_mass) == pytest.approx(2700 * np.pi * 8e-3**2 * 1e-3, rel=1e-15)
    # A tendon may name the segment it ends at.
    named = HAND_WRITTEN.replace('length = "80 mm"', 'name = "distal"\nlength = "80 mm"').replace(
        "ends_at = 3", 'ends_at = "distal"'
    )
    assert io.load_robot(_write(tmp_path, named))[0].termination == (0, 2)
    with pytest.raises(io.RobotFileError, match=r"tendons\[1\]\.ends_at = 'distl': there is no segment of that name"):
        io.load_robot(_write(tmp_path, named.replace('"distal"\nmax', '"distl"\nmax')))


def test_the_docs_example_is_a_valid_description(tmp_path):
    """The full example of docs/robot-files.md reads, as the page says it does."""
    from pathlib import Path

    page = (Path(__file__).resolve().parents[2] / "docs" / "robot-files.md").read_text()
    example = page.split("```toml\n", 1)[1].split("```", 1)[0]
    robot, kind = io.load_robot(_write(tmp_path, example))
    assert kind == "rao2021" and robot.num_tendons == 2 and robot.termination == (0, 2)
    assert robot.segments[0].num_disks == 6 and float(robot.tip_center_of_mass[2]) == 2e-3


@pytest.mark.parametrize("name", sorted(jc.presets.PRESETS))
def test_every_preset_is_described_exactly_and_validates(name):
    """preset -> document -> model: leaf-by-leaf equal, with nothing left to [advanced]
    (every preset is said in the vocabulary), and valid against the shipped schema."""
    robot = jc.presets.get(name)
    doc = io.describe_robot(robot, kind=name)
    assert "advanced" not in doc and "model" not in doc
    jsonschema.validate(json.loads(json.dumps(doc)), io.robot_schema())
    back, kind = io.build_robot(doc)
    assert kind == name and jax.tree.structure(back) == jax.tree.structure(robot)
    for x, y in zip(jax.tree.leaves(robot), jax.tree.leaves(back)):
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype and x.shape == y.shape
        np.testing.assert_array_equal(x, y)


def _variants():
    p = jc.presets
    return {
        "rao2021 (R-W convention, 1 step)": p.rao2021(steps_per_disk=1, pass_through_loads=False),
        "ftdcr_v4 (weight, disk friction)": p.ftdcr_v4(density=37708.0, internal_friction=True),
        "ftdcr_v4_calibration model": p.ftdcr_v4_calibration(gravity=True, internal_friction=True)[0].model,
        "dong2025 (averaged, bare spine)": p.dong2025("averaged", shaft_bending_stiffness=False, gravity=False),
        "takobot (fixed, twisting)": p.takobot(False, fixed_boundary=True, twisting=True, twist_stiffness=0.01),
        "minir2 (formula, arc)": p.minir2("formula", "arc"),
        "snake (water, no stops)": p.snake("water", stops=False, antagonistic="allow", twist=True),
    }


def test_preset_options_are_described_exactly(tmp_path):
    """The presets' options (other numerics, masses, friction laws, structure flags) in a
    file and back: the same pytree and leaves, in the vocabulary (no [advanced])."""
    for label, robot in _variants().items():
        path = io.save_robot(robot, tmp_path / "v.toml")
        assert "[advanced]" not in path.read_text(), label
        back, _ = io.load_robot(path)
        assert differences(robot, back) == [], label


def test_shipped_schema_is_the_formats_own():
    jsonschema.Draft202012Validator.check_schema(io.robot_schema())
    assert io.robot_schema() == json.loads(json.dumps(_schema.build_schema()))


def test_what_the_vocabulary_cannot_say_goes_to_advanced(tmp_path):
    """A segment whose tendon offsets differ from the first segment's (the description
    gives each tendon one offset along the robot) is kept in [advanced], exactly."""
    from helpers import hybrid_robot

    robot = hybrid_robot()
    other = jc.rod.straight(5e-3, [0.1, 1.0, 2.0, 3.0])
    robot = jc.TendonRobot(
        segments=(
            robot.segments[0],
            robot.segments[1],
            jc.rod.FlexibleSegment(
                **{
                    **{
                        f: getattr(robot.segments[2], f)
                        for f in ("length", "youngs_modulus", "shear_modulus", "outer_radius")
                    },
                    "routing": other,
                }
            ),
        ),
        termination=robot.termination,
        gravity=robot.gravity,
    )
    for fmt in ("toml", "json"):
        path = io.save_robot(robot, tmp_path / f"r.{fmt}")
        doc = io.read_robot_document(path)
        assert list(doc["advanced"]) == ["segments[2].routing.offsets_"]
        back, _ = io.load_robot(path)
        assert differences(robot, back) == []


# ---- errors: one per kind, each naming the file, the key with its table path, and what
# was expected ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "old, new, message",
    [
        # a missing key
        ('length = "80 mm"\n', "", "segments[2] is missing the key 'length'"),
        # an unknown key, with the nearest valid one
        (
            'youngs_modulus = "60 GPa"\nshear',
            'youngs_modulus = "60 GPa"\nsheer_modulus = 1\nshear',
            "segments[2] has an unknown key 'sheer_modulus'; did you mean 'shear_modulus'?",
        ),
        ("[tip]", "[tips]", "the top level has an unknown key 'tips'; did you mean 'tip'?"),
        # a wrong type, and a unit of another quantity
        ('outer_radius = "0.5 mm"', "outer_radius = true", "segments[2].outer_radius must be a number in m"),
        (
            'mass = "5 g"',
            'mass = "5 mm"',
            "tip.mass must be a number in kg or a string with a unit among 'kg', 'g', 'mg'",
        ),
        ("count = 4", "count = 4.5", "segments[2].disks.count = 4.5 must be an integer"),
        # a negative length
        ('length = "80 mm"', 'length = "-80 mm"', "segments[2].length = '-80 mm' must be > 0 (m)"),
        # zero stiffness
        (
            'youngs_modulus = "60 GPa"\nshear',
            "youngs_modulus = 0\nshear",
            "segments[2].youngs_modulus = 0 must be > 0 (Pa)",
        ),
        # a tendon outside its disk
        (
            'radius = "6 mm"',
            'radius = "9 mm"',
            "tendons[0] lies outside its disk: it runs 0.009 m from the backbone, beyond segments[0].disks.radius = 0.008 m",
        ),
        # a tendon ending at a segment that does not exist, or at a rigid one
        (
            "ends_at = 3",
            "ends_at = 4",
            "tendons[1].ends_at = 4: there is no segment 4 (the robot has 3, numbered from 1)",
        ),
        ("ends_at = 3", "ends_at = 2", "tendons[1].ends_at = 2 is a rigid segment"),
    ],
)
def test_errors_name_file_key_and_expectation(tmp_path, old, new, message):
    assert old in HAND_WRITTEN
    path = _write(tmp_path, HAND_WRITTEN.replace(old, new, 1))
    with pytest.raises(io.RobotFileError) as e:
        io.load_robot(path)
    assert str(e.value).startswith(repr(str(path)) + ": ") and message in str(e.value)


def test_json_descriptions_and_their_errors(tmp_path):
    """JSON is the same format; its non-finite numbers are strings ("inf")."""
    snake = jc.presets.snake()
    path = io.save_robot(snake, tmp_path / "s.json")
    back, _ = io.load_robot(path)
    assert differences(snake, back) == []
    doc = json.loads(path.read_text())
    doc["vertebra"]["lenghts"] = doc["vertebra"].pop("lengths")
    path.write_text(json.dumps(doc))
    with pytest.raises(io.RobotFileError, match=r"vertebra has an unknown key 'lenghts'; did you mean 'lengths'\?"):
        io.load_robot(path)


# ---- the command line ---------------------------------------------------------------------


@pytest.mark.slow  # one solve program compiled by the command line (about 20 s)
def test_cli_writes_descriptions_and_solves_a_hand_written_robot(tmp_path, capsys):
    """`robot PRESET -o F.toml` writes a description; `solve` takes a hand-written one (a
    single straight segment, tendon pulled: the tip bends towards the tendon)."""
    from jaxcontinuum.cli import main

    out = tmp_path / "rao.toml"
    assert main(["robot", "rao2021_small", "-o", str(out)]) == 0
    assert 'family = "tendon"' in out.read_text() and "[model" not in out.read_text()
    text = """
format = "jaxcontinuum-robot"
version = 2
family = "tendon"
[[segments]]
length = "150 mm"
youngs_modulus = "50 GPa"
poisson_ratio = 0.3
outer_radius = "0.5 mm"
disks = { count = 3 }
[[tendons]]
name = "up"
angle = "90 deg"
radius = "5 mm"
ends_at = 1
max_tension = 2
[numerics]
steps_per_disk = 2
"""
    robot = _write(tmp_path, text, "mine.toml")
    cases = tmp_path / "cases.json"
    cases.write_text(json.dumps({"cases": [{"tensions": [0.5]}]}))
    results = tmp_path / "results.json"
    assert main(["solve", str(robot), "-i", str(cases), "-o", str(results)]) == 0
    (result,) = json.loads(results.read_text())["results"]
    assert result["converged"]
    x, y, z = result["tip_position"]
    # Constant curvature kappa = tau r / EI (pure-moment bending, the tendon's axial load
    # aside): the tip at y = (1 - cos kappa L) / kappa towards the tendon, within 5 %.
    kappa = 0.5 * 5e-3 / (50e9 * np.pi * 0.5e-3**4 / 4)
    assert abs(x) < 1e-9 and 0 < z < 0.15
    assert y == pytest.approx((1 - np.cos(kappa * 0.15)) / kappa, rel=0.05)
