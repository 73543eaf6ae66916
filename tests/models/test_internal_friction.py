"""Friction inside the robot (`DisplacementControlledRobot.internal_friction`, capstan
friction at the disks lumped at each segment's end) against a second formulation.

A tendon whose tension drops from `tau` to `tau f` at the end of segment 0 loads the rod
exactly as two tendons on the same path would: one carrying `tau f` to its own
termination and one carrying `tau (1 - f)` that ends at segment 0 (the rod's equations are
linear in the tensions for a given state; the interface loads too). So the shape solved
with internal friction must equal that of a plain tension-controlled `TendonRobot` with
that extra tendon, loaded with the solved tensions and `f = exp(-mu s theta_0)`, where
`theta_0` is the bend angle of segment 0 read from the solved shape.

Tolerances: both are the same fixed-step integration of the same loads, so they agree to
Newton's tolerance (1e-9 dimensionless residual, i.e. about 1e-9 L at the tip): 1e-9 m.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcontinuum as jc
from jaxcontinuum.rod import (
    DisplacementControlledRobot,
    DisplacementLoads,
    FlexibleSegment,
    straight,
    TendonRobot,
)
from jaxcontinuum.rod._integrate import _bend_angle, _WRAP_SMOOTHING

E, RADIUS, R_T = 60e9, 0.5e-3, 5e-3
ANGLES = [np.pi / 2, np.pi / 2 + 0.3, -np.pi / 2]  # tendon 2 opposes tendon 0
TERMINATION = (0, 1, 1)


def _segments(angles):
    common = dict(
        youngs_modulus=E,
        shear_modulus=E / 2.6,
        outer_radius=RADIUS,
        routing=straight(R_T, angles),
        num_disks=1,
        steps_per_disk=6,
    )
    return (FlexibleSegment(length=0.08, **common), FlexibleSegment(length=0.07, **common))


def _model(mu):
    rod = TendonRobot(segments=_segments(ANGLES), termination=TERMINATION, disk_gravity="averaged")
    return DisplacementControlledRobot(
        rod,
        stiffness=np.full(3, 2000.0),
        offset=np.full(3, 0.2e-3),
        friction=np.zeros(3),
        internal_friction=None if mu is None else jnp.asarray(mu),
    )


D = jnp.array([1.5e-3, 2.5e-3, 0.0])


@eqx.filter_jit
def _solve(model, direction):
    sol = jc.solve(model, DisplacementLoads(D, direction=direction))
    return sol.converged, sol.outputs, sol.value


def test_bend_angle_is_the_smoothed_tangent_angle():
    e = _WRAP_SMOOTHING
    for theta in (0.0, 1e-3, 0.4, 2.0):
        h0 = jnp.array([1.0, 0.0, 0.0, 0.0])
        h1 = jnp.array([np.cos(theta / 2), np.sin(theta / 2), 0.0, 0.0])  # about x
        a = float(_bend_angle(h0, h1))
        exact = np.arctan2(np.sqrt(np.sin(theta) ** 2 + e**2), np.cos(theta)) - np.arctan2(e, 1)
        assert a == pytest.approx(exact, abs=1e-14)
        assert abs(a - theta) <= 1.01 * e  # within the smoothing width (theta < pi)
    # Differentiable at the straight pose (the true angle has a kink there).
    g = jax.grad(lambda t: _bend_angle(jnp.array([1.0, 0, 0, 0]), jnp.array([jnp.cos(t / 2), jnp.sin(t / 2), 0, 0])))(
        0.0
    )
    assert np.isfinite(g) and g == 0.0


@pytest.mark.slow  # two robots' solves and gradients, compiled once each
@pytest.mark.parametrize("s", [1.0, -1.0])
def test_equals_an_extra_tendon_that_ends_where_the_tension_drops(s):
    mu = np.array([0.0, 0.4, 0.4])
    direction = jnp.array([0.0, s, s])
    ok, out, v = _solve(_model(mu), direction)
    assert bool(ok)
    tau = np.asarray(out.tensions)
    assert tau[1] > 0.5 and tau[0] > 0.5  # both pulled tendons taut
    # Bend angle of segment 0 from the solved shape (disk 1 is segment 0's end).
    R1 = np.asarray(out.rod.disk_frames[1, :3, :3])
    c = np.cross([0.0, 0.0, 1.0], R1[:, 2])
    theta0 = np.arctan2(np.sqrt(c @ c + _WRAP_SMOOTHING**2), R1[2, 2]) - np.arctan2(_WRAP_SMOOTHING, 1)
    assert theta0 > 0.2  # a real bend, so the drop is large
    f = np.exp(-mu * s * theta0)
    # Equivalent robot: the distal tendons carry tau f; copies of them on the same paths
    # carry tau (1 - f) and end at segment 0.
    rod = TendonRobot(
        segments=_segments(ANGLES + ANGLES[1:]), termination=TERMINATION + (0, 0), disk_gravity="averaged"
    )
    t_eq = jnp.asarray(np.concatenate([tau * np.where(np.array(TERMINATION) == 1, f, 1.0), tau[1:] * (1 - f[1:])]))
    # Releasing (s < 0), the tension grows distally and the copies carry negative
    # tensions, which `solve` rejects as actuation: there the equivalent robot's residual
    # at our solution is checked instead (zero there, with a regular Jacobian, means the
    # same equilibrium).
    res, out_eq = rod.shoot(v[:6], jc.RodLoads(t_eq), record=True)
    assert float(jnp.max(jnp.abs(res))) < 1e-8
    np.testing.assert_allclose(np.asarray(out_eq.tip_position), np.asarray(out.tip_position), rtol=0, atol=1e-12)
    if s > 0:
        sol = jc.solve(rod, jc.RodLoads(t_eq))
        assert bool(sol.converged)
        np.testing.assert_allclose(
            np.asarray(sol.outputs.tip_position), np.asarray(out.tip_position), rtol=0, atol=1e-9
        )
        np.testing.assert_allclose(
            np.asarray(sol.outputs.disk_frames), np.asarray(out.rod.disk_frames), rtol=0, atol=1e-8
        )


def test_direction_orders_the_bend_and_zero_friction_is_none():
    mu = np.array([0.0, 0.4, 0.4])
    tips = {}
    for s in (1.0, 0.0, -1.0):
        ok, out, _ = _solve(_model(mu), jnp.array([0.0, s, s]))
        assert bool(ok)
        tips[s] = np.asarray(out.tip_position)
    ok, out_none, _ = _solve(_model(None), jnp.array([0.0, 0.0, 0.0]))
    assert bool(ok)
    # s = 0: no friction, the same robot as without the field.
    np.testing.assert_allclose(tips[0.0], np.asarray(out_none.tip_position), rtol=0, atol=1e-12)
    # Pulling, less tension reaches segment 1: the tip bends less (its lateral
    # displacement, along -y here, is smaller); releasing, more.
    lateral = {s: np.hypot(*tips[s][:2]) for s in tips}
    # (The stiff cables keep the change small, 0.05 mm here, against a 1e-9 m solve.)
    assert lateral[1.0] < lateral[0.0] - 1e-5 and lateral[0.0] < lateral[-1.0] - 1e-5


@pytest.mark.slow  # compiles a gradient through the solve (~90 s)
def test_gradient_in_the_friction_coefficient_matches_finite_differences():
    direction = jnp.array([0.0, 1.0, 1.0])

    def tip_y(m):
        ok, out, _ = _solve(_model(jnp.stack([0.0, m, m])), direction)
        return out.tip_position[1]

    g = float(jax.grad(tip_y)(jnp.asarray(0.3)))
    h = 1e-3
    fd = (float(tip_y(jnp.asarray(0.3 + h))) - float(tip_y(jnp.asarray(0.3 - h)))) / (2 * h)
    # Central differences of a 1e-9-converged solve: truncation ~h^2 |f'''| / 6 (f''' of
    # the order of f'), noise ~1e-12 m / h = 1e-9.
    assert abs(g) > 5e-5
    assert g == pytest.approx(fd, rel=1e-4, abs=2e-9)


def test_shape_is_checked():
    with pytest.raises(ValueError, match="internal_friction must have shape"):
        _model(np.zeros(2))
