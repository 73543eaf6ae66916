"""Constant-curvature kinematics and the MINIR-II robot (seed 002)."""

from ._cc import (
    arc_parameters as arc_parameters,
    arc_points as arc_points,
    arc_transform as arc_transform,
    arc_transform_kappa_phi as arc_transform_kappa_phi,
    chord_angles as chord_angles,
    compose as compose,
    curvature_vector as curvature_vector,
    peripheral_curvature as peripheral_curvature,
    peripheral_length_change as peripheral_length_change,
)
from ._inverse import (
    cc_inverse_kinematics as cc_inverse_kinematics,
    cc_tendon_displacements as cc_tendon_displacements,
    CCKinematics as CCKinematics,
    default_starts as default_starts,
    IKSolution as IKSolution,
    minir_inverse_kinematics as minir_inverse_kinematics,
    MinirKinematics as MinirKinematics,
    solve_ik as solve_ik,
)
from ._minir import (
    blocked_force_ratio as blocked_force_ratio,
    MinirII as MinirII,
    MinirOutputs as MinirOutputs,
    SLACK_TOL as SLACK_TOL,
    spring_flexural_rigidity as spring_flexural_rigidity,
    TENDON_ANGLES as TENDON_ANGLES,
)
from ._poe import (
    elastic_energy as elastic_energy,
    poe_frames as poe_frames,
    segment_joints as segment_joints,
    segment_transforms as segment_transforms,
    spatial_jacobian as spatial_jacobian,
    tip_generalized_forces as tip_generalized_forces,
)
from ._routing import (
    chord_length as chord_length,
    exact_chord_length as exact_chord_length,
    straight_chord_length as straight_chord_length,
    tendon_displacements as tendon_displacements,
)
