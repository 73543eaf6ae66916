"""Slow checks of the dong2025 robot: agreement with the independent SciPy model of the same
robot (`benchmarks/dong2025_baseline.py`), the actuation Jacobian (through the guide tubes)
and the parameter gradient (friction, stiffness) against central differences.

One compiled structure: `dong2025("averaged")` (the baseline averages the disks too). Every
solve passes a `guess` (the unloaded state where there is no better one), so all forward
solves of the module share one compilation."""

import sys

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import BENCHMARKS, central_difference

import jaxcontinuum as jc
from jaxcontinuum.presets._dong2025 import dong2025
from jaxcontinuum.rod import ShaftLoads

CASES = [
    ((0.0,) * 6, 0.0, 0.0),
    ((0.0, 15.0, 0.0, 0.0, 26.0, 0.0), 0.0, 0.0),  # in-plane 5/2 (section 4.4)
    ((5.0, 0.0, 8.0, 16.0, 0.0, 0.0), 0.02, 0.5),  # out-of-plane 4/3/1, 20 g, pitched
]


@pytest.fixture(scope="module")
def robot():
    return dong2025("averaged", steps_per_disk=8)


def solve(robot, phi, guess=None):
    """`jc.solve` with an explicit guess: one compiled program for every call here."""
    return jc.solve(robot, phi, guess=robot.initial_guess(phi) if guess is None else guess)


def loads(forces, tip_mass=0.0, pitch=0.0):
    return ShaftLoads(jnp.asarray(forces, float), jnp.asarray([0.0, 0.0, pitch]), jnp.asarray(tip_mass))


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
def test_agrees_with_scipy_model(robot, case):
    # Two formulations of one model: fixed-step RK4 (1.7 mm) with exact interface Newton in
    # JAX vs adaptive RK45 (rtol 1e-9) with LM and fixed-point kinks in SciPy. Disk
    # positions agree to 2 um, i.e. 1.5e-5 of the length: the RK4 error at these steps
    # (1e-7 of the scales) times the sensitivity of these soft shapes, and the SciPy
    # tolerance.
    sys.path.insert(0, str(BENCHMARKS))
    from dong2025_baseline import DongBaseline

    base = DongBaseline.from_preset_constants()
    forces, mass, pitch = case
    ref = base.solve(forces, mass, pitch, rtol=1e-9, atol=1e-12, tol=1e-12)
    assert ref["success"]
    sol = solve(robot, loads(forces, mass, pitch))
    assert sol.converged
    disks = np.asarray(sol.outputs.rod.disk_frames[:, :3, 3])
    # The baseline records base, 5 disks, the connection end, 5 disks.
    ref_disks = np.delete(ref["positions"], 6, axis=0)
    np.testing.assert_allclose(disks, ref_disks, atol=2e-6)
    np.testing.assert_allclose(sol.outputs.rod.tip_position, ref["tip_position"], atol=2e-6)


@pytest.mark.slow
def test_actuation_jacobian_vs_finite_differences(robot):
    # d gripper position / d motor forces, through the capstan law and the implicit
    # function theorem, vs central differences of full solves (h = 1e-4 N: truncation
    # ~h^2 |p'''| and solver noise 1e-9 / h, both well below 1e-5 relative of the
    # largest column).
    forces = np.array([5.0, 0.0, 8.0, 16.0, 0.0, 0.0])
    phi = loads(forces, 0.02, 0.5)
    sol = solve(robot, phi)

    def grip(o):
        return o.gripper_frame[:3, 3]

    jac = np.asarray(jc.actuation_jacobian(robot, sol, phi, grip))
    jac = jac[:, :6]  # shaft_forces come first in the flattened ShaftLoads

    def pos(f):
        s = solve(robot, loads(f, 0.02, 0.5), guess=sol.value)
        assert s.converged
        return np.asarray(s.outputs.gripper_frame[:3, 3])

    active = [0, 2, 3]  # shafts whose force is above the static friction
    fd = central_difference(lambda f: pos(np.where(np.isin(np.arange(6), active), f, forces)), forces, 1e-4)
    scale = np.max(np.abs(fd))
    np.testing.assert_allclose(jac[:, active], fd[:, active], atol=1e-5 * scale)
    # Idle shafts (0 N, below their static friction) move nothing: a zero column.
    np.testing.assert_array_equal(jac[:, [1, 4, 5]], 0.0)


@pytest.mark.slow
def test_parameter_gradient_vs_finite_differences(robot):
    # Gradient of the gripper's height with respect to the friction coefficient of tube 4,
    # the static friction of tube 3 and the proximal segment's (effective) Young's
    # modulus, by the implicit
    # function theorem through the solve, vs central differences (relative steps 1e-5).
    phi = loads([5.0, 0.0, 8.0, 16.0, 0.0, 0.0], 0.02, 0.5)
    sol0 = solve(robot, phi)

    def height(model):
        return solve(model, phi, guess=sol0.value).outputs.gripper_frame[1, 3]

    grads = eqx.filter_grad(height)(robot)
    got = np.array(
        [
            float(grads.tubes.friction_coefficient[3]),
            float(grads.tubes.static_friction[2]),
            float(grads.rod.segments[0].youngs_modulus),
        ]
    )

    def with_params(x):
        mu = robot.tubes.friction_coefficient.at[3].set(x[0])
        fs = robot.tubes.static_friction.at[2].set(x[1])
        m = eqx.tree_at(
            lambda r: (r.tubes.friction_coefficient, r.tubes.static_friction, r.rod.segments[0].youngs_modulus),
            robot,
            (mu, fs, jnp.asarray(x[2])),
        )
        return np.asarray(height(m))

    x0 = np.array(
        [
            float(robot.tubes.friction_coefficient[3]),
            float(robot.tubes.static_friction[2]),
            float(robot.rod.segments[0].youngs_modulus),
        ]
    )
    steps = 1e-5 * x0
    fd = np.array(
        [
            (with_params(x0 + steps[i] * np.eye(3)[i]) - with_params(x0 - steps[i] * np.eye(3)[i])) / (2 * steps[i])
            for i in range(3)
        ]
    )
    np.testing.assert_allclose(got, fd, rtol=1e-4)
    assert np.all(np.abs(got) > 0)
