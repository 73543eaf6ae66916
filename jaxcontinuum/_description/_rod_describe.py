"""Writing a rod robot (`TendonRobot`, `DisplacementControlledRobot`, `ShaftDrivenRobot`)
as a description: each quantity in the friendliest form that reads back to the same
float (`_rod.py` reads it)."""

import diffrax as dfx
import numpy as np

from ..rod import DisplacementControlledRobot, HelicalRouting, RigidSegment, RK4, ShaftDrivenRobot, StraightRouting
from ._rod import _pattern_class, _straight_offsets, NUMERICS, WRIST
from ._units import format_array as _arr, format_quantity as _q


def _tendon_geometry(routing) -> list[dict]:
    """Each tendon's routing keys, the friendliest form that reads back to the same
    offsets (`angle` in degrees, else in radians, else the `offset` vector)."""
    if isinstance(routing, HelicalRouting):
        return [
            {"angle": _q(a, "angle"), "radius": _q(r, "length"), "twist_rate": float(w)}
            for r, a, w in zip(np.asarray(routing.radius), np.asarray(routing.phase), np.asarray(routing.twist_rate))
        ]
    offsets = np.asarray(routing.offsets_)
    forms = []
    for x, y, z in offsets:
        angle, radius = float(np.arctan2(y, x)), float(np.hypot(x, y))
        candidates = []
        if z == 0 and radius > 0:
            r = _q(radius, "length")
            degrees = float(f"{np.rad2deg(angle):.9g}")
            # The angle in degrees as a person would write it (210 rather than -150), then
            # in radians, each tried within one turn.
            for d in sorted((degrees, degrees + 360, degrees - 360), key=lambda d: (d < 0, abs(d))):
                candidates.append({"angle": f"{d:.9g} deg", "radius": r})
            for a in (angle, angle + 2 * np.pi, angle - 2 * np.pi):
                candidates.append({"angle": float(a), "radius": r})
        candidates.append({"offset": _arr(np.asarray([x, y, z]), "length")})
        forms.append(candidates)
    # Take, per tendon, the first candidate whose offsets read back bit for bit (the
    # offsets are computed for all tendons at once, as the reader does).
    choice = [0] * len(forms)
    for _ in range(max(len(c) for c in forms) if forms else 0):
        got = _straight_offsets([forms[i][choice[i]] for i in range(len(forms))])
        bad = [i for i in range(len(forms)) if not np.array_equal(got[i], offsets[i])]
        if not bad:
            break
        for i in bad:
            choice[i] = min(choice[i] + 1, len(forms[i]) - 1)
    return [forms[i][choice[i]] for i in range(len(forms))]


def _segment_doc(seg, steps) -> dict:
    if isinstance(seg, RigidSegment):
        return {
            "kind": "rigid",
            "length": _q(seg.length, "length"),
            "mass": _q(seg.mass, "mass"),
            "center_of_mass": _arr(seg.center_of_mass, "length"),
        }
    steps.append(seg.steps_per_disk)
    doc = {"length": _q(seg.length, "length"), "youngs_modulus": _q(seg.youngs_modulus, "modulus")}
    e, g = float(seg.youngs_modulus), float(seg.shear_modulus)
    nu = _poisson_candidate(e, g)
    if nu is not None:
        doc["poisson_ratio"] = nu
    else:
        doc["shear_modulus"] = _q(g, "modulus")
    doc["outer_radius"] = _q(seg.outer_radius, "length")
    if float(seg.inner_radius) != 0:
        doc["inner_radius"] = _q(seg.inner_radius, "length")
    doc["density"] = float(seg.density)
    if np.any(np.asarray(seg.precurvature) != 0):
        doc["precurvature"] = _arr(seg.precurvature, "curvature")
    disks = {"count": seg.num_disks, "mass": _q(seg.disk_mass, "mass")}
    if seg.disk_radius is not None:
        disks["radius"] = _q(seg.disk_radius, "length")
    doc["disks"] = disks
    return doc


def _poisson_candidate(e, g):
    """A short Poisson ratio `nu` with `E / (2 (1 + nu)) == G` exactly, or None."""
    nu = e / (2 * g) - 1
    for digits in (3, 6, 9):
        c = float(f"{nu:.{digits}g}")
        if -1 < c <= 0.5 and e / (2 * (1 + c)) == g:
            return c
    return None


def _integrator_name(solver):
    if type(solver) is RK4:
        return "RK4"
    cls = getattr(dfx, type(solver).__name__, None)
    if cls is type(solver):
        try:
            if cls() == solver:
                return type(solver).__name__
        except TypeError:
            pass
    return None


def describe_rod(model) -> dict:
    """The description of a rod robot (a dictionary in the format's vocabulary)."""
    if isinstance(model, DisplacementControlledRobot):
        family, rod = "tendon-displacement", model.robot
    elif isinstance(model, ShaftDrivenRobot):
        family, rod = "shaft", model.rod
    else:
        family, rod = "tendon", model
    doc = {"family": family, "gravity": _arr(rod.gravity, "acceleration")}
    if family != "shaft" and (float(rod.tip_mass) != 0 or np.any(np.asarray(rod.tip_center_of_mass) != 0)):
        doc["tip"] = {"mass": _q(rod.tip_mass, "mass"), "center_of_mass": _arr(rod.tip_center_of_mass, "length")}
    steps = []
    doc["segments"] = [_segment_doc(s, steps) for s in rod.segments]
    routing = rod.segments[0].routing
    pattern = _pattern_class()
    tendons = [{"name": f"{'s' if family == 'shaft' else 't'}{i + 1}"} for i in range(rod.num_tendons)]
    if isinstance(routing, pattern):
        doc["tendon_pattern"] = {
            "radius": _q(routing.radius, "length"),
            "twist": _arr(routing.twist, "angle"),
            "per_group": routing.per_group,
        }
    else:
        if not isinstance(routing, (StraightRouting, HelicalRouting)):
            # Another routing class: the tendons at their base offsets here, and the
            # routing itself in [advanced] (where functions cannot be written).
            routing = StraightRouting(np.asarray(routing.offsets(np.zeros(()))))
        for t, geometry in zip(tendons, _tendon_geometry(routing)):
            t.update(geometry)
    for i, t in enumerate(tendons):
        t["ends_at"] = rod.termination[i] + 1
        if rod.max_tension is not None:
            t["max_tension"] = float(np.asarray(rod.max_tension)[i])
    if family == "tendon-displacement":
        for i, t in enumerate(tendons):
            t["stiffness"] = float(model.stiffness[i])
            t["zero_offset"] = _q(model.offset[i], "length")
            t["friction"] = float(model.friction[i])
            if model.internal_friction is not None:
                t["internal_friction"] = float(model.internal_friction[i])
            if not model.controlled[i]:
                t["controlled"] = False
    if family == "shaft":
        tubes = model.tubes
        for i, t in enumerate(tendons):
            t["static_friction"] = float(tubes.static_friction[i])
            t["friction_coefficient"] = float(tubes.friction_coefficient[i])
            t["wrap_angle"] = _q(tubes.wrap_angle[i], "angle")
        wrist = {k: _q(getattr(model.wrist, k), dim) for k, dim in WRIST.items()}
        wrist["center_of_mass"] = _arr(model.wrist.center_of_mass, "length")
        wrist["twist_sign"] = model.wrist.twist_sign
        doc["wrist"] = wrist
    doc["shafts" if family == "shaft" else "tendons"] = tendons
    numerics = {
        "steps_per_disk": steps[0] if len(set(steps)) == 1 else steps,
        "integrator": _integrator_name(rod.solver) or "RK4",
        "disk_gravity": rod.disk_gravity,
        "interface_iterations": rod.interface_iterations,
        "interface_derivative": rod.interface_derivative,
        "pass_through_loads": rod.pass_through_loads,
        "vector_field": rod.vector_field or "auto",
    }
    if family == "tendon-displacement":
        numerics["guess_iterations"] = model.guess_iterations
    doc["numerics"] = {k: v for k, v in numerics.items() if v != NUMERICS[k]}
    if not doc["numerics"]:
        del doc["numerics"]
    return doc
