"""The Rucker-Webster field in its two forms: 3 x 3 matrix products (`rod_derivatives`,
for single solves) and explicit components (`rod_derivatives_components`, the form
`TendonRobot.for_batches()` gives `solve_batch` and `sweep`). Both solve the same
equations: they must agree to rounding on every kind of routing and load, under `vmap`
and through both modes of autodiff, and batched solves must use the second."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import loads, Springs, STEEL

import jaxcontinuum as jc
from jaxcontinuum.rod import CustomRouting, FlexibleSegment, HelicalRouting, straight, TendonRobot
from jaxcontinuum.rod._vector_field import (
    _materialize,
    rod_derivatives,
    rod_derivatives_components,
)


def _wavy(s, p):
    # Offsets whose r' and r'' are nonzero in all three components (z included).
    a = p["phase"] + 7.0 * s
    return jnp.stack([p["radius"] * jnp.cos(a), p["radius"] * jnp.sin(a), 1e-3 * jnp.sin(3.0 * a)], -1)


SEGMENTS = {
    "straight": FlexibleSegment(**STEEL, routing=straight(10e-3, [0.3, 2.0, 4.0])),
    "helical": FlexibleSegment(
        **STEEL,
        routing=HelicalRouting(jnp.array([8e-3, 6e-3]), jnp.array([0.0, 2.5]), jnp.array([15.0, -20.0])),
        precurvature=jnp.array([1.0, -0.5, 0.2]),
    ),
    "custom": FlexibleSegment(
        **STEEL,
        routing=CustomRouting(_wavy, {"radius": jnp.array([7e-3, 9e-3]), "phase": jnp.array([0.1, 3.0])}, 2),
    ),
}


def _states(num, tendons, seed):
    """Random bent, sheared, twisted states of a loaded rod (body-frame strains of the
    size rao2021 reaches: curvatures ~10 1/m, strains ~1e-4)."""
    rng = np.random.default_rng(seed)
    h = rng.normal(size=(num, 4))
    return dict(
        s=rng.uniform(0.0, 0.2, num),
        p=rng.normal(size=(num, 3)) * 0.05,
        h=h / np.linalg.norm(h, axis=1, keepdims=True) * rng.uniform(0.9, 1.1, (num, 1)),
        strain=rng.normal(size=(num, 3)) * 1e-4,
        u=rng.normal(size=(num, 3)) * 10.0,
        tensions=rng.uniform(0.0, 5.0, (num, tendons)) * (rng.random((num, tendons)) < 0.7),
        f_dist=rng.normal(size=(num, 3)) * 0.5,
    )


@pytest.mark.parametrize("name", sorted(SEGMENTS))
def test_components_equal_matrix_form(name):
    seg = SEGMENTS[name]
    x = _states(64, seg.routing.num_tendons, seed=len(name))
    args = (x["s"], x["p"], x["h"], x["strain"], x["u"], x["tensions"], x["f_dist"])
    ref = jax.vmap(lambda *a: rod_derivatives(seg, *a))(*args)
    flag = jnp.asarray(True)
    got = jax.vmap(lambda *a: rod_derivatives_components(seg, *a, flag))(*args)
    for r, g, what in zip(ref, got, ("dp", "dh", "dv", "du", "q")):
        assert g.shape == r.shape, what
        # Rounding of the 6 x 6 solve: |v'| ~ 1e-3..1 against stiffness ratios ~1e7.
        np.testing.assert_allclose(g, r, rtol=1e-9, atol=1e-12 * float(jnp.max(jnp.abs(r))), err_msg=what)
    # Unbatched too (a Python bool flag works there).
    one = rod_derivatives_components(seg, *(a[0] for a in args), True)
    for r, g in zip(ref, one):
        np.testing.assert_allclose(g, r[0], rtol=1e-9, atol=1e-12 * float(jnp.max(jnp.abs(r))))


def test_materialize_is_identity_and_never_silent():
    tree = (jnp.arange(3.0), {"a": jnp.ones((2, 2))})
    same = _materialize(jnp.asarray(True), tree)
    for a, b in zip(jax.tree_util.tree_leaves(same), jax.tree_util.tree_leaves(tree)):
        np.testing.assert_array_equal(a, b)
    # A false flag (never passed by the rod) gives NaN, never a plausible value.
    bad = _materialize(jnp.asarray(False), tree)
    assert all(np.isnan(x).all() for x in jax.tree_util.tree_leaves(bad))


def _small_robot(vector_field=None):
    """One segment with helical tendons ending at two places, precurvature, and gravity
    with discrete disk masses: every term of the field. (The interfaces are common to
    both forms; one segment keeps the compilations short.)"""
    routing = HelicalRouting(jnp.array([8e-3, 8e-3, 6e-3]), jnp.array([0.0, 2.1, 4.2]), jnp.array([5.0, 5.0, -8.0]))
    seg = FlexibleSegment(
        length=0.1,
        routing=routing,
        num_disks=2,
        steps_per_disk=3,
        disk_mass=2e-3,
        youngs_modulus=60e9,
        shear_modulus=60e9 / 2.6,
        outer_radius=0.6e-3,
        density=6450.0,
        precurvature=jnp.array([0.0, 2.0, 0.0]),
    )
    return TendonRobot(
        segments=(seg,), termination=(0, 0, 0), gravity=jnp.array([-9.81, 0.0, -2.0]), vector_field=vector_field
    )


@eqx.filter_jit
def _evaluations(model, v, phi):
    """Residual, outputs, forward-mode Jacobian and a reverse-mode gradient, compiled once
    per form."""

    def mix(v):
        return jnp.dot(model.residual(v, phi), jnp.arange(1.0, 7.0))

    residual, outputs = model.residual_and_outputs(v, phi)
    return residual, outputs, jax.jacfwd(model.residual)(v, phi), jax.grad(mix)(v)


def test_robot_forms_agree_in_residual_outputs_and_derivatives():
    matrix = _small_robot()
    comps = matrix.for_batches()
    assert comps.vector_field == "components" and matrix.vector_field is None
    phi = loads([1.5, 0.7, 2.0], tip_force=[0.05, -0.02, 0.01], tip_moment=[0.0, 1e-3, 0.0])
    v = matrix.initial_guess(phi) + 0.05 * jnp.sin(jnp.arange(6.0))
    r_m, out_m, jac_m, grad_m = _evaluations(matrix, v, phi)
    r_c, out_c, jac_c, grad_c = _evaluations(comps, v, phi)
    np.testing.assert_allclose(r_c, r_m, rtol=1e-10, atol=1e-13)
    for a, b in zip(jax.tree_util.tree_leaves(out_c), jax.tree_util.tree_leaves(out_m)):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-13)
    # Forward mode (Newton's Jacobian) and reverse mode (gradients) through the
    # conditionals of the component form.
    np.testing.assert_allclose(jac_c, jac_m, rtol=1e-8, atol=1e-11)
    np.testing.assert_allclose(grad_c, grad_m, rtol=1e-8, atol=1e-13)


@pytest.mark.slow  # the batched solves of both forms (solve_batch's programs)
def test_batched_solves_use_the_component_form_and_agree():
    matrix = _small_robot()
    comps = matrix.for_batches()
    assert comps.vector_field == "components"
    # Under vmap the flag stays unbatched, so the field keeps its fusion barriers: the
    # compiled batched residual holds the conditionals (4 per field evaluation, one
    # field in the body of the scan over an RK4 step's stages: 4; a batched flag would
    # turn them all into selects), where losing them would cost ~2.6x.
    phi = jax.tree_util.tree_map(lambda x: jnp.stack([x, 0.5 * x]), loads([1.0, 0.5, 1.5], tip_force=[0.02, 0, 0]))
    v = jax.vmap(comps.initial_guess)(phi)
    text = jax.jit(jax.vmap(comps.residual)).lower(v, phi).compile().as_text()
    assert text.count(" conditional(") >= 4
    # solve_batch on the component form against solves of the matrix form one at a time.
    tensions = np.array([[1.0, 0.0, 2.0], [0.0, 3.0, 0.5], [2.0, 2.0, 2.0]])
    forces = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, -0.02], [0.0, -0.08, 0.0]])
    batch = jc.RodLoads(tensions, forces, np.zeros((3, 3)))
    sol = jc.solve_batch(matrix, batch, chunk_size=8)
    assert np.all(sol.converged)
    one_at_a_time = eqx.filter_jit(lambda m, p: jc.solve(m, p))
    for i in range(3):
        one = one_at_a_time(matrix, loads(tensions[i], tip_force=forces[i]))
        assert bool(one.converged)
        # Different solvers (Broyden's from a difference Jacobian, Newton's) stop at
        # different points within the 1e-9 residual tolerance: on rao2021 the two forms
        # gave tips within 2.7e-8 m of each other over 1000 cases. A wrong term in either
        # form moves a tip by millimetres.
        np.testing.assert_allclose(sol.outputs.tip_position[i], one.outputs.tip_position, rtol=0, atol=1e-7)


def test_batch_form_without_the_hook_is_the_model():
    model = Springs(jnp.asarray(2.0))
    assert model.for_batches() is model


def test_bad_vector_field_is_refused():
    seg = SEGMENTS["straight"]
    with pytest.raises(ValueError, match="vector_field"):
        TendonRobot(segments=(seg,), termination=(0, 0, 0), vector_field="fast")
    robot = TendonRobot(segments=(seg,), termination=(0, 0, 0))
    assert robot.for_batches().vector_field == "components"
    # A form chosen explicitly is kept in batches too (e.g. to compare the two).
    for form in ("matrix", "components"):
        chosen = dataclasses.replace(robot, vector_field=form)
        assert chosen.for_batches() is chosen


def test_models_wrapping_a_rod_pass_the_form_on():
    from jaxcontinuum.presets import dong2025
    from jaxcontinuum.rod import DisplacementControlledRobot, DisplacementLoads

    seg = FlexibleSegment(**STEEL, routing=straight(8e-3, [np.pi / 2, -np.pi / 2]), num_disks=1, steps_per_disk=4)
    rod = TendonRobot(segments=(seg,), termination=(0, 0), disk_gravity="averaged")
    model = DisplacementControlledRobot(
        rod,
        stiffness=np.array([1000.0, 1.0]),
        offset=np.zeros(2),
        friction=np.array([0.1, 0.0]),
        controlled=(True, False),
    )
    batched = model.for_batches()
    assert batched.robot.vector_field == "components" and model.robot.vector_field is None
    assert batched.controlled == model.controlled
    phi = DisplacementLoads(jnp.array([2e-3, 0.0]), jnp.array([0.0, 0.5]), jnp.array([1.0, 0.0]))

    @eqx.filter_jit
    def residual(m):
        return m.residual(m.initial_guess(phi) + 0.01, phi)

    np.testing.assert_allclose(residual(batched), residual(model), rtol=1e-10, atol=1e-13)
    shaft = dong2025()
    assert shaft.for_batches().rod.vector_field == "components"
    assert shaft.for_batches().wrist is shaft.wrist and shaft.for_batches().tubes is shaft.tubes
