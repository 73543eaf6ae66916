"""The rod families in the description format: `TendonRobot` (family `"tendon"`),
`DisplacementControlledRobot` (`"tendon-displacement"`) and `ShaftDrivenRobot`
(`"shaft"`).

A rod robot is its `[[segments]]` (base first), its `[[tendons]]` (`[[shafts]]` for a
shaft-driven robot) by name, `gravity`, a `[tip]` body, a `[wrist]` (shaft-driven) and an
optional `[numerics]` table. Each tendon keeps one offset along the whole robot (its
`angle` and `radius` on the disks, or an `offset` vector), or a `[tendon_pattern]` gives
every offset at once; a segment whose offsets differ is kept in `[advanced]`.
"""

import diffrax as dfx
import jax.numpy as jnp
import numpy as np

from ..rod import (
    DisplacementControlledRobot,
    FlexibleSegment,
    GuideTubes,
    HelicalRouting,
    RigidSegment,
    RigidWrist,
    RK4,
    ShaftDrivenRobot,
    straight,
    StraightRouting,
    TendonRobot,
)
from ._tables import Table

SEGMENT_KEYS = (
    "kind",
    "name",
    "length",
    "youngs_modulus",
    "shear_modulus",
    "poisson_ratio",
    "outer_radius",
    "inner_radius",
    "density",
    "precurvature",
    "disks",
    "mass",
    "center_of_mass",
)
DISK_KEYS = ("count", "spacing", "mass", "radius", "thickness", "density")
TENDON_KEYS = ("name", "angle", "radius", "offset", "twist_rate", "helix_pitch", "ends_at", "max_tension")
DISPLACEMENT_KEYS = ("stiffness", "zero_offset", "friction", "internal_friction", "controlled")
SHAFT_KEYS = ("static_friction", "friction_coefficient", "wrap_angle")
NUMERICS = {
    "steps_per_disk": 5,
    "integrator": "RK4",
    "disk_gravity": "discrete",
    "interface_iterations": 2,
    "interface_derivative": "implicit",
    "pass_through_loads": True,
    "vector_field": "auto",
    "guess_iterations": 3,
}
PATTERN_KEYS = ("radius", "twist", "per_group")
# RigidWrist's fields, each with its dimension (seed 001, section 3.1.3).
WRIST = {
    **{k: "length" for k in ("a0", "a1", "a2", "lead", "a3", "a4", "a5", "a6", "pivot_offset", "z_max", "z_min")},
    **{k: "dimensionless" for k in ("pitch_ratio", "roll_ratio", "grip_ratio")},
    **{k: "angle" for k in ("theta3_closed", "theta5_closed", "pitch_min", "pitch_max")},
    "mass": "mass",
}


def _pattern_class():
    from ..presets._ftdcr_v4 import PatternRouting

    return PatternRouting


# ---- reading ----------------------------------------------------------------------------


def _straight_offsets(geometries):
    """`(tendons, 3)` offsets from each tendon's `angle`+`radius` or `offset` (plain
    dictionaries of parsed or written values); all angles go through one `straight`."""
    from ._units import parse, parse_array

    n = len(geometries)
    angles, radii, vectors = np.zeros(n), np.zeros(n), {}
    for i, g in enumerate(geometries):
        if "offset" in g:
            vectors[i] = parse_array(g["offset"], "length", (3,))
        else:
            angles[i], radii[i] = parse(g["angle"], "angle"), parse(g["radius"], "length")
    offsets = straight(radii, angles).offsets_
    if vectors:
        rows = np.asarray(offsets).copy()
        for i, v in vectors.items():
            rows[i] = v
        offsets = jnp.asarray(rows)
    return offsets


def _read_tendon(t: Table, names: list):
    """A tendon's routing keys and the index of the segment it ends at (`names`: the
    segments' names, None where unnamed)."""
    geometry = {}
    if t.has("offset"):
        for key in ("angle", "radius", "twist_rate", "helix_pitch"):
            if t.has(key):
                t.fail(key, "cannot be given with 'offset' (give angle and radius, or an offset vector)")
        geometry["offset"] = list(t.array("offset", "length", (3,)))
    elif t.has("angle") or t.has("radius"):
        geometry["angle"] = t.quantity("angle", "angle", required=True)
        geometry["radius"] = t.quantity("radius", "length", required=True, nonnegative=True)
        if t.has("twist_rate") and t.has("helix_pitch"):
            t.fail("helix_pitch", "cannot be given with 'twist_rate' (one or the other)")
        if t.has("twist_rate"):
            geometry["twist_rate"] = t.quantity("twist_rate", "curvature")
        elif t.has("helix_pitch"):
            pitch = t.quantity("helix_pitch", "length")
            if pitch == 0:
                t.fail("helix_pitch", "must not be 0 (the length of one turn, m; negative turns the other way)")
            geometry["twist_rate"] = 2 * np.pi / pitch
    ends = t.raw("ends_at", required=True)
    if isinstance(ends, str):
        if ends not in names:
            known = ", ".join(repr(n) for n in names if n is not None) or "none is named"
            t.fail("ends_at", f"= {ends!r}: there is no segment of that name (segments named: {known})")
        ends = names.index(ends) + 1
    if isinstance(ends, bool) or not isinstance(ends, int):
        t.fail("ends_at", f"= {ends!r} must be a segment's number (1 = the first from the base) or name")
    if not 1 <= ends <= len(names):
        t.fail("ends_at", f"= {ends}: there is no segment {ends} (the robot has {len(names)}, numbered from 1)")
    return geometry, ends - 1


def _read_segment(s: Table, steps):
    kind = s.string("kind", ("flexible", "rigid"), default="flexible")
    s.string("name")
    rigid_keys = {"kind", "name", "length", "mass", "center_of_mass"}
    s.allowed = rigid_keys if kind == "rigid" else set(SEGMENT_KEYS) - (rigid_keys - {"kind", "name", "length"})
    s.done()
    if kind == "rigid":
        length = s.quantity("length", "length", required=True, positive=True)
        com = s.array("center_of_mass", "length", (3,))
        try:
            seg = RigidSegment(length, mass=s.quantity("mass", "mass", 0.0, nonnegative=True), center_of_mass=com)
        except ValueError as e:
            s.fail(None, f"is not a valid rigid segment: {e}")
        return seg, None
    length = s.quantity("length", "length", required=True, positive=True)
    e = s.quantity("youngs_modulus", "modulus", required=True, positive=True)
    if s.has("shear_modulus") and s.has("poisson_ratio"):
        s.fail("poisson_ratio", "cannot be given with 'shear_modulus' (one or the other)")
    if s.has("poisson_ratio"):
        nu = s.quantity("poisson_ratio", "dimensionless")
        if not -1 < nu <= 0.5:
            s.fail("poisson_ratio", f"= {nu} must be in (-1, 0.5]")
        g = e / (2 * (1 + nu))
    elif s.has("shear_modulus"):
        g = s.quantity("shear_modulus", "modulus", positive=True)
    else:
        s.fail(None, "is missing the key 'shear_modulus' or 'poisson_ratio' (one of them)")
    outer = s.quantity("outer_radius", "length", required=True, positive=True)
    inner = s.quantity("inner_radius", "length", 0.0, nonnegative=True)
    if inner >= outer:
        s.fail("inner_radius", f"= {inner} m must be below outer_radius = {outer} m")
    disks = s.table("disks", allowed=DISK_KEYS) or Table({}, s.where("disks"), s.source, DISK_KEYS)
    if disks.has("count") and disks.has("spacing"):
        disks.fail("spacing", "cannot be given with 'count' (one or the other)")
    if disks.has("spacing"):
        spacing = disks.quantity("spacing", "length", positive=True)
        count = round(length / spacing)
        if count < 1 or abs(count * spacing - length) > 1e-9 * length:
            disks.fail("spacing", f"= {spacing} m does not divide the length {length} m into whole disk intervals")
    else:
        count = disks.integer("count", 1, minimum=1)
    disk_radius = disks.quantity("radius", "length", positive=True)
    disk_mass = disks.quantity("mass", "mass", 0.0, nonnegative=True)
    if disks.has("thickness") or disks.has("density"):
        # A disk given by its size and material: a full disc of that radius and thickness.
        if disks.has("mass"):
            disks.fail("thickness", "cannot be given with 'mass' (the mass, or thickness and density)")
        if disk_radius is None:
            disks.fail(None, "is missing the key 'radius' (the mass of a disk of given thickness needs it)")
        thickness = disks.quantity("thickness", "length", required=True, positive=True)
        density = disks.quantity("density", "density", required=True, nonnegative=True)
        disk_mass = density * np.pi * disk_radius**2 * thickness
    fields = dict(
        length=length,
        youngs_modulus=e,
        shear_modulus=g,
        outer_radius=outer,
        inner_radius=inner,
        density=s.quantity("density", "density", 0.0, nonnegative=True),
        disk_mass=disk_mass,
        precurvature=s.array("precurvature", "curvature", (3,), default=np.zeros(3)),
        num_disks=count,
        steps_per_disk=steps,
        disk_radius=disk_radius,
    )
    disks.done()
    return None, (fields, disks)


def build_rod(doc: Table, family: str):
    """The model of a rod family's description (`doc` the top-level table)."""
    numerics = doc.table("numerics", allowed=tuple(NUMERICS)) or Table({}, "numerics", doc.source, NUMERICS)
    seg_tables = doc.tables("segments", required=True, allowed=SEGMENT_KEYS)
    if not seg_tables:
        doc.fail("segments", "must hold at least one segment")
    n_flex = sum(1 for s in seg_tables if s.data.get("kind", "flexible") == "flexible")
    steps = numerics.raw("steps_per_disk", NUMERICS["steps_per_disk"])
    if isinstance(steps, list):
        if len(steps) != n_flex:
            numerics.fail("steps_per_disk", f"has {len(steps)} entries for {n_flex} flexible segments")
    else:
        steps = [steps] * n_flex
    for k in steps:
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            numerics.fail("steps_per_disk", f"= {k!r} must be an integer >= 1 (or one per flexible segment)")
    parts, k = [], 0
    for s in seg_tables:
        rigid, flex = _read_segment(s, steps[k] if k < len(steps) else 1)
        k += flex is not None
        parts.append(rigid if rigid is not None else flex)
    list_key = "shafts" if family == "shaft" else "tendons"
    keys = TENDON_KEYS + (DISPLACEMENT_KEYS if family == "tendon-displacement" else ())
    keys += SHAFT_KEYS if family == "shaft" else ()
    tendons = doc.tables(list_key, required=True, allowed=keys)
    if not tendons:
        doc.fail(list_key, f"must hold at least one {list_key[:-1]}")
    names = [t.string("name", default=f"{list_key[0]}{i + 1}") for i, t in enumerate(tendons)]
    for i, name in enumerate(names):
        if name in names[:i]:
            tendons[i].fail("name", f"= {name!r} is the name of {list_key}[{names.index(name)}] too")
    segment_names = [s.data.get("name") for s in seg_tables]
    for j, name in enumerate(segment_names):
        if name is not None and name in segment_names[:j]:
            seg_tables[j].fail("name", f"= {name!r} is the name of segments[{segment_names.index(name)}] too")
    read = [_read_tendon(t, segment_names) for t in tendons]
    for (_, j), t in zip(read, tendons):
        if not isinstance(parts[j], tuple):
            t.fail("ends_at", f"= {j + 1} is a rigid segment; a tendon ends at a flexible one")
    pattern = doc.table("tendon_pattern", allowed=PATTERN_KEYS)
    if pattern is not None:
        for t, (geometry, _) in zip(tendons, read):
            if geometry:
                t.fail(next(iter(geometry)), "cannot be given with [tendon_pattern] (it gives every offset)")
        radius = pattern.quantity("radius", "length", required=True, positive=True)
        twist = pattern.array("twist", "angle", required=True)
        per_group = pattern.integer("per_group", 3, minimum=1)
        if twist.ndim != 1 or twist.size * per_group != len(tendons):
            pattern.fail(
                "twist",
                f"must hold one angle per group of {per_group} tendons: {len(tendons)} tendons are listed",
            )
        routing = _pattern_class()(jnp.asarray(radius), jnp.asarray(twist), per_group)
        pattern.done()
        reach = np.full(len(tendons), float(routing.radius))
    else:
        for t, (geometry, _) in zip(tendons, read):
            if not geometry:
                t.fail(None, "is missing its routing: 'angle' and 'radius', or 'offset' (or a [tendon_pattern])")
        helical = any("twist_rate" in g for g, _ in read)
        if helical:
            for t, (g, _) in zip(tendons, read):
                if "offset" in g:
                    t.fail("offset", "cannot route a helical robot's tendon: give 'angle' and 'radius'")
            routing = HelicalRouting(
                jnp.asarray([g["radius"] for g, _ in read]),
                jnp.asarray([g["angle"] for g, _ in read]),
                jnp.asarray([g.get("twist_rate", 0.0) for g, _ in read]),
            )
            reach = np.asarray(routing.radius)
        else:
            routing = StraightRouting(_straight_offsets([g for g, _ in read]))
            reach = np.linalg.norm(np.asarray(routing.offsets_)[:, :2], axis=-1)
    segments = []
    for j, (part, s) in enumerate(zip(parts, seg_tables)):
        if not isinstance(part, tuple):
            segments.append(part)
            s.done()
            continue
        fields, disks = part
        radius = fields["disk_radius"]
        if radius is not None:
            for i, r in enumerate(reach):
                if r > radius and read[i][1] >= j:
                    tendons[i].fail(
                        None,
                        f"lies outside its disk: it runs {r:.6g} m from the backbone, beyond "
                        f"{disks.where('radius')} = {radius:.6g} m",
                    )
        try:
            segments.append(FlexibleSegment(routing=routing, **fields))
        except ValueError as e:
            s.fail(None, f"is not a valid segment: {e}")
        s.done()
    if not isinstance(segments[0], FlexibleSegment):
        seg_tables[0].fail("kind", "must be 'flexible': the first segment from the base bends")
    max_tension = [t.quantity("max_tension", "force", nonnegative=True) for t in tendons]
    if any(m is None for m in max_tension) and not all(m is None for m in max_tension):
        i = max_tension.index(None)
        tendons[i].fail(None, "is missing 'max_tension' (give it for every tendon or for none)")
    tip = doc.table("tip", allowed=("mass", "center_of_mass"))
    tip_mass, tip_com = 0.0, np.zeros(3)
    if tip is not None:
        tip_mass = tip.quantity("mass", "mass", 0.0, nonnegative=True)
        tip_com = tip.array("center_of_mass", "length", (3,), default=np.zeros(3))
        tip.done()
    integrator = numerics.string("integrator", default="RK4")
    if integrator == "RK4":
        solver = RK4()
    else:
        cls = getattr(dfx, integrator, None)
        if not isinstance(cls, type):
            numerics.fail("integrator", f"= {integrator!r} is not 'RK4' or the name of a diffrax solver (e.g. 'Tsit5')")
        solver = cls()
    vector_field = numerics.string("vector_field", ("auto", "matrix", "components"), default="auto")
    try:
        rod = TendonRobot(
            segments=tuple(segments),
            termination=tuple(j for _, j in read),
            gravity=doc.array("gravity", "acceleration", (3,), default=np.zeros(3)),
            tip_mass=tip_mass,
            tip_center_of_mass=tip_com,
            max_tension=None if max_tension[0] is None else jnp.asarray(max_tension),
            disk_gravity=numerics.string("disk_gravity", ("discrete", "averaged"), default="discrete"),
            solver=solver,
            interface_iterations=numerics.integer("interface_iterations", 2, minimum=0),
            interface_derivative=numerics.string(
                "interface_derivative", ("implicit", "iterations"), default="implicit"
            ),
            pass_through_loads=numerics.boolean("pass_through_loads", True),
            vector_field=None if vector_field == "auto" else vector_field,
        )
    except ValueError as e:
        doc.fail(None, f"does not describe a valid robot: {e}")
    model = rod
    if family == "tendon-displacement":
        stiffness = [t.quantity("stiffness", "stiffness", required=True, positive=True) for t in tendons]
        offset = [t.quantity("zero_offset", "length", 0.0) for t in tendons]
        friction = [t.quantity("friction", "dimensionless", 0.0, nonnegative=True) for t in tendons]
        internal = [t.quantity("internal_friction", "dimensionless", nonnegative=True) for t in tendons]
        if any(m is None for m in internal) and not all(m is None for m in internal):
            tendons[internal.index(None)].fail(
                None, "is missing 'internal_friction' (give it for every tendon or none)"
            )
        controlled = tuple(t.boolean("controlled", True) for t in tendons)
        try:
            model = DisplacementControlledRobot(
                rod,
                stiffness=jnp.asarray(stiffness),
                offset=jnp.asarray(offset),
                friction=jnp.asarray(friction),
                controlled=controlled,
                guess_iterations=numerics.integer("guess_iterations", 3, minimum=0),
                internal_friction=None if internal[0] is None else jnp.asarray(internal),
            )
        except ValueError as e:
            doc.fail(None, f"does not describe a valid robot: {e}")
    elif family == "shaft":
        tubes = (
            [t.quantity("static_friction", "force", required=True, nonnegative=True) for t in tendons],
            [t.quantity("friction_coefficient", "dimensionless", required=True, nonnegative=True) for t in tendons],
            [t.quantity("wrap_angle", "angle", required=True, nonnegative=True) for t in tendons],
        )
        w = doc.table("wrist", required=True, allowed=(*WRIST, "center_of_mass", "twist_sign"))
        kwargs = {k: w.quantity(k, dim, required=k != "mass") for k, dim in WRIST.items()}
        kwargs["mass"] = 0.0 if kwargs["mass"] is None else kwargs["mass"]
        kwargs["center_of_mass"] = w.array("center_of_mass", "length", (3,), default=np.zeros(3))
        kwargs["twist_sign"] = w.integer("twist_sign", 1)
        w.done()
        try:
            model = ShaftDrivenRobot(rod=rod, tubes=GuideTubes(*tubes), wrist=RigidWrist(**kwargs))
        except ValueError as e:
            doc.fail(None, f"does not describe a valid robot: {e}")
    for t in tendons:
        t.done()
    numerics.done()
    return model
