"""Bad input: clear errors naming the field, never silent NaNs."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import loads, rao, STEEL

import jaxcontinuum as jc
from jaxcontinuum.rod import FlexibleSegment, RigidSegment, straight, TendonRobot


def test_negative_tension_raises():
    with pytest.raises(Exception, match="tensions must be >= 0"):
        jc.solve(rao(), loads([-1.0, 0, 0, 0, 0, 0]))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nonfinite_tension_raises(bad):
    with pytest.raises(Exception, match="tensions must be finite"):
        jc.solve(rao(), loads([bad, 0, 0, 0, 0, 0]))


def test_nonfinite_tip_force_raises():
    with pytest.raises(Exception, match="tip_force must be finite"):
        jc.solve(rao(), loads([0.0] * 6, tip_force=[np.nan, 0, 0]))


def test_wrong_number_of_tensions():
    with pytest.raises(ValueError, match=r"tensions must have shape \(6,\)"):
        jc.solve(rao(), loads([1.0, 2.0]))


@pytest.mark.parametrize("field", ["length", "youngs_modulus", "shear_modulus", "outer_radius"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_nonpositive_segment_parameters(field, value):
    kwargs = dict(STEEL, routing=straight(0.01, [0.0]))
    kwargs[field] = value
    with pytest.raises(ValueError, match=f"FlexibleSegment.{field} must be positive"):
        FlexibleSegment(**kwargs)


def test_nonpositive_parameter_inside_jit():
    # Traced parameters cannot be checked eagerly; the solve checks them with error_if.
    # (Strongly typed like the preset's field, so the solve compiled above is reused.)
    robot = eqx.tree_at(lambda r: r.segments[1].length, rao(), jnp.asarray(-0.1, jnp.float64))
    with pytest.raises(Exception, match=r"segments\[1\]: length, moduli and radii must be positive"):
        jc.solve(robot, loads([0.0] * 6))


def test_offsets_beyond_disk_radius():
    with pytest.raises(ValueError, match="beyond disk_radius"):
        FlexibleSegment(**STEEL, routing=straight(0.01, [0.0]), disk_radius=0.005)


def test_structural_mistakes():
    seg = FlexibleSegment(**STEEL, routing=straight(0.01, [0.0, 1.0]))
    with pytest.raises(ValueError, match="termination has 1 entries for 2 tendons"):
        TendonRobot(segments=(seg,), termination=(0,))
    with pytest.raises(ValueError, match="not the index of a FlexibleSegment"):
        TendonRobot(segments=(seg, RigidSegment(0.01), seg), termination=(0, 1))
    with pytest.raises(ValueError, match=r"segments\[0\] must be a FlexibleSegment"):
        TendonRobot(segments=(RigidSegment(0.01), seg), termination=(1, 1))
    with pytest.raises(ValueError, match="RigidSegment.length must be positive"):
        RigidSegment(0.0)
    with pytest.raises(ValueError, match="disk_gravity"):
        TendonRobot(segments=(seg,), termination=(0, 0), disk_gravity="smeared")


def test_unknown_preset_lists_known_ones():
    with pytest.raises(ValueError, match="known presets: ") as info:
        jc.presets.get("nope")
    for name in jc.presets.PRESETS:
        assert name in str(info.value)
