"""A tendon rod robot as a MuJoCo model (MJCF): a rigid-link chain with the backbone's
stiffness in its joints.

The flexible backbone between two neighbouring bodies, a piece of length `l` (the disk
spacing, divided by `links_per_gap`), is lumped into one rotational spring at its middle.
Under a bending moment `m` the piece takes the constant curvature `m / EI` (seed 001,
eq. 2, `m = K_bt u`), so the two ends turn by `theta = m l / EI` against each other: the
joint's stiffness is `EI / l` about the two bending axes and `GJ / l` (`GJ = 2 G I`, the
rod's `K_bt[2]`) about the backbone axis. With the joint at the middle, a body carries the
straight halves of the pieces on either side of it, the disk and body frames are those of
the rod at the bodies' arc lengths, and a bend of `theta` per piece shortens the chord by
`theta^2 l / 12` against the arc's: positions converge as `1 / links^2`. Shear is left
out, which is exact as `GA -> inf`; extension too unless `extensible` (a slide joint of
stiffness `EA / l` along each link, by the same argument).

Tendons are MuJoCo spatial tendons through a site per body at the tendon's hole (its
routing offset there), straight between sites: the disk-and-eyelet picture, which tends to
the rod model's continuous routing (seed 001 eqs. 11-17) as the links get shorter.
"""

import dataclasses
import math
import xml.etree.ElementTree as ET

import numpy as np

from ..rod import DisplacementControlledRobot, FlexibleSegment, RigidSegment, TendonRobot

# The joint kinds `to_mjcf` writes.
JOINTS = ("hinge", "ball")
# Links over the whole robot, at least, by default: rao2021's 20 disks with a link each
# keep its moderate bends within 0.6 % of its length (docs/export.md).
MIN_LINKS = 20
# Visual geometry only: neighbouring links overlap, and contacts are off anyway.
_NO_CONTACT = {"contype": "0", "conaffinity": "0"}


def _num(x) -> str:
    return repr(float(x))


def _vec(x) -> str:
    return " ".join(_num(v) for v in np.asarray(x, dtype=float).reshape(-1))


@dataclasses.dataclass
class _Mass:
    """Point masses and rigid pieces of one body, combined into one inertia."""

    parts: list = dataclasses.field(default_factory=list)  # (mass, com (3,), inertia about com (3, 3))

    def add(self, mass, com, inertia=None):
        if mass > 0:
            self.parts.append((float(mass), np.asarray(com, float), np.zeros((3, 3)) if inertia is None else inertia))

    def total(self):
        mass = sum(m for m, _, _ in self.parts)
        if mass == 0:
            return 0.0, np.zeros(3), np.zeros((3, 3))
        com = sum(m * c for m, c, _ in self.parts) / mass
        inertia = np.zeros((3, 3))
        for m, c, j in self.parts:
            d = c - com
            inertia += j + m * (d @ d * np.eye(3) - np.outer(d, d))  # parallel axes
        return mass, com, inertia


def _rod_inertia(mass, length):
    """A thin straight rod along z, about its centre."""
    t = mass * length**2 / 12.0
    return np.diag([t, t, 0.0])


def _disk_inertia(mass, radius):
    """A thin disk in the x-y plane, about its centre."""
    return np.diag([mass * radius**2 / 4, mass * radius**2 / 4, mass * radius**2 / 2])


def _arc(precurvature, s):
    """`(p, R)`: the end of a piece of length `s` [m] with constant body-frame curvature
    `u` [1/m], in the frame at its start: `R = exp(s hat(u))`, `p = int_0^s R(t) e3 dt`."""
    u = np.asarray(precurvature, float)
    w = float(np.linalg.norm(u))
    U = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    t = w * s
    if t < 1e-4:  # the series of the coefficients below, exact to rounding there
        sin_w, cos_w2, rest_w3 = s * (1 - t**2 / 6), s**2 * (0.5 - t**2 / 24), s**3 * (1 / 6 - t**2 / 120)
    else:
        sin_w, cos_w2, rest_w3 = math.sin(t) / w, (1 - math.cos(t)) / w**2, (t - math.sin(t)) / w**3
    R = np.eye(3) + sin_w * U + cos_w2 * (U @ U)
    p = (s * np.eye(3) + cos_w2 * U + rest_w3 * (U @ U)) @ np.array([0.0, 0.0, 1.0])
    return p, R


def _quat(R):
    """MuJoCo's `w x y z` quaternion of a rotation matrix."""
    from ._poses import rotation_to_quaternion

    x, y, z, w = rotation_to_quaternion(R)
    return np.array([w, x, y, z])


def _check(robot, links_per_gap, joint, damping, timestep, min_mass):
    if not isinstance(robot, (TendonRobot, DisplacementControlledRobot)):
        hint = ""
        for field in ("rod", "robot"):
            if isinstance(getattr(robot, field, None), TendonRobot):
                hint = (
                    f" Its tendon rod, `{field}`, can be exported (driven by tendon tensions, without "
                    f"what the {type(robot).__name__} adds to it)."
                )
        raise ValueError(
            "to_mjcf exports a jaxcontinuum.rod.TendonRobot (the presets rao2021 and rao2021_small) "
            "or DisplacementControlledRobot (ftdcr_v4), or a robot file of one; got a "
            f"{type(robot).__name__}.{hint}"
        )
    if links_per_gap is not None and (
        isinstance(links_per_gap, bool) or not isinstance(links_per_gap, int) or links_per_gap < 1
    ):
        raise ValueError(f"to_mjcf: links_per_gap must be an integer >= 1, got {links_per_gap!r}.")
    if joint not in JOINTS:
        raise ValueError(f"to_mjcf: joint must be one of {', '.join(map(repr, JOINTS))}, got {joint!r}.")
    for name, value in (("damping", damping), ("timestep", timestep), ("min_mass", min_mass)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"to_mjcf: {name} must be a positive finite number, got {value!r}.")


def links_for(robot) -> int:
    """The default links per disk spacing of `to_mjcf`: the fewest that give the robot at
    least `MIN_LINKS` links (1 for rao2021's 20 disks, 7 for ftdcr_v4's 3)."""
    rod = robot.robot if isinstance(robot, DisplacementControlledRobot) else robot
    return max(1, math.ceil(MIN_LINKS / (rod.num_disks - 1)))


def to_mjcf(
    robot: TendonRobot | DisplacementControlledRobot,
    *,
    links_per_gap: int | None = None,
    extensible: bool | None = None,
    joint: str = "hinge",
    damping: float = 0.01,
    timestep: float = 1e-4,
    min_mass: float = 1e-6,
    name: str = "jaxcontinuum_robot",
) -> str:
    """A tendon rod robot (`TendonRobot`, `DisplacementControlledRobot`) as a MuJoCo
    model: the text of an MJCF file.

    One body per disk (and `links_per_gap - 1` more between neighbouring disks), each
    joined to the previous one at the middle of the backbone between them by a spring with
    the stiffness of that piece of backbone of length `l`: `EI / l` in bending, `GJ / l`
    in torsion [N m / rad] (derivation in the module docstring; the precurvature of a
    segment is the springs' rest angle). Every tendon is a spatial tendon through a site at
    its hole on each body from the base to its termination, driven by a force actuator
    `tension_<i>`: its control is the tendon's tension [N], pulling (`gear = -1`: a
    positive MuJoCo tendon force pushes), limited to `[0, max_tension]` where the robot
    has `max_tension`. Gravity is the robot's; each body carries its disk's mass, the
    backbone's mass between its two joints and, at the end, the tip body and the rigid
    segments' masses. Contacts are off (the chain's neighbours overlap).

    A `DisplacementControlledRobot`'s displacement-controlled tendons get instead an
    actuator `displacement_<i>` whose control is the displacement `d` [m] (positive
    pulled in): the elastic cable's tension `k max(0, d + d0 - (L0 - L))` (stiffness `k`,
    offset `d0`, `L` the tendon's length and `L0` its unloaded length in the model), as
    MuJoCo's affine actuator force cut at zero. Its friction (the capstan factors at the
    guides and inside the robot) is not written: the model is the robot at direction 0.

    Bodies are named `disk_<k>` (`disk_0` the fixed base, `k` as in `disk_frames`) and
    `link_<k>_<j>` between them; the frame of `disk_<k>` is the robot's disk frame `k`.

    **Arguments:**

    - `robot`: a `jaxcontinuum.rod.TendonRobot` or `DisplacementControlledRobot` with
      concrete (not traced) parameters.
    - `links_per_gap`: links per disk spacing (>= 1); more links approach the rod model.
      Default `links_for(robot)`: at least `MIN_LINKS` (20) links over the robot.
    - `extensible`: also a slide joint along each link with the backbone's axial
      stiffness `EA / l` [N/m] (default: only for a `DisplacementControlledRobot`, whose
      tensions follow the tendons' lengths, which the backbone's compression shortens).
    - `joint`: `"hinge"` (three hinges per link, about the body's x, y and z axes, with
      the bending and torsion stiffness) or `"ball"` (one ball joint, MuJoCo's single
      stiffness: the bending one, so torsion is as stiff as bending).
    - `damping`: the joints' damping as a time constant [s]: damping = stiffness x
      `damping`, so that the chain settles to its static shape.
    - `timestep`: the model's time step [s] (implicit-fast integrator). Each joint gets
      the armature (rotor inertia) stiffness x (10 timestep)^2, which changes no static
      shape and keeps every joint's own period at 20 pi steps, so that the explicit
      springs stay stable however light the links are.
    - `min_mass`: the least mass of a moving body [kg] (MuJoCo needs some mass to move
      it; a massless robot gets this much per body, which matters only with gravity).
    - `name`: the model's name.

    **Returns:**

    The MJCF text (load it with `mujoco.MjModel.from_xml_string`).
    """
    _check(robot, links_per_gap, joint, damping, timestep, min_mass)
    drive = None
    if isinstance(robot, DisplacementControlledRobot):
        drive, robot = robot, robot.robot
    if extensible is None:
        extensible = drive is not None
    if links_per_gap is None:
        links_per_gap = links_for(robot)
    tendons = robot.num_tendons
    termination = np.asarray(robot.termination)
    radii = [
        float(s.disk_radius) for s in robot.segments if isinstance(s, FlexibleSegment) and s.disk_radius is not None
    ]

    root = ET.Element("mujoco", model=name)
    ET.SubElement(
        root,
        "compiler",
        angle="radian",
        inertiafromgeom="false",
        boundmass=_num(min_mass),
        boundinertia=_num(min_mass * 1e-6),
    )
    option = ET.SubElement(root, "option", timestep=_num(timestep), integrator="implicitfast")
    option.set("gravity", _vec(robot.gravity))
    ET.SubElement(option, "flag", contact="disable")
    world = ET.SubElement(root, "worldbody")
    sites = [[] for _ in range(tendons)]  # site names along each tendon, base first
    points = [[] for _ in range(tendons)]  # their positions on the unloaded robot
    poses = {}  # each body's unloaded frame (R, p) in the base frame

    def add_site(body, i, name, offset):
        ET.SubElement(body, "site", name=name, pos=_vec(offset), size="0.0005")
        sites[i].append(name)
        R, p = poses[body]
        points[i].append(p + R @ offset)

    def add_sites(body, label, segment_index, offsets):
        for i in range(tendons):
            if segment_index <= termination[i]:
                add_site(body, i, f"t{i}_{label}", offsets[i])

    def add_body(parent, name, pos, rotation=None):
        child = ET.SubElement(parent, "body", name=name, pos=_vec(pos))
        R, p = poses[parent]
        if rotation is not None and np.any(rotation != np.eye(3)):
            child.set("quat", _vec(_quat(rotation)))
            poses[child] = (R @ rotation, p + R @ pos)
        else:
            poses[child] = (R, p + R @ pos)
        return child

    first = robot.segments[0]
    body = ET.SubElement(world, "body", name="disk_0", pos="0 0 0")
    poses[body] = (np.eye(3), np.zeros(3))
    add_sites(body, "disk_0", 0, np.asarray(first.routing.offsets(np.asarray(0.0))))
    disk = 0
    # The piece of backbone this body carries on its distal side, filled in by the next link.
    masses = {}
    mass = _Mass()
    masses["disk_0"] = (body, mass)
    for j, seg in enumerate(robot.segments):
        if isinstance(seg, RigidSegment):
            length = float(seg.length)
            child = add_body(body, f"rigid_{j}", [0.0, 0.0, length])
            mass = _Mass()
            mass.add(float(seg.mass), np.asarray(seg.center_of_mass) - [0, 0, length])
            masses[f"rigid_{j}"] = (child, mass)
            after = [(k, s) for k, s in enumerate(robot.segments) if k > j and isinstance(s, FlexibleSegment)]
            if after:
                # The entry holes of the next flexible segment, at this segment's end.
                index, nxt = after[0]
                add_sites(child, f"rigid_{j}", index, np.asarray(nxt.routing.offsets(np.asarray(0.0))))
            body = child
            continue
        n = seg.num_disks * links_per_gap
        l = float(seg.length) / n
        ei, _, gj = (float(x) for x in np.asarray(seg.k_bt))
        ea = float(seg.k_se[2])
        line_mass = float(seg.density) * float(seg.area)
        radius = float(seg.outer_radius)
        if j > 0 and isinstance(robot.segments[j - 1], FlexibleSegment):
            # The entry holes of this segment on the last disk of the previous one, where
            # they are not its exit holes.
            prev = robot.segments[j - 1]
            exit_, entry = (
                np.asarray(prev.routing.offsets(np.asarray(float(prev.length)))),
                np.asarray(seg.routing.offsets(np.asarray(0.0))),
            )
            moved = np.linalg.norm(exit_ - entry, axis=-1) > 1e-12 * max(radius, 1e-3)
            if np.any(moved):
                for i in np.flatnonzero(moved & (j <= termination)):
                    add_site(body, i, f"t{i}_disk_{disk}_entry", entry[i])
        # The rest shape of one link (constant precurvature): the child's frame and the
        # middle of the piece, where the joint is, in the parent's frame.
        end, rest_rot = _arc(seg.precurvature, l)
        middle, _ = _arc(seg.precurvature, l / 2)
        joint_at = rest_rot.T @ (middle - end)  # in the child's frame
        for step in range(1, n + 1):
            is_disk = step % links_per_gap == 0
            k, sub = divmod(step, links_per_gap)
            label = f"disk_{disk + k}" if is_disk else f"link_{disk + k}_{sub}"
            # This link's proximal half-piece belongs to the parent.
            mass.add(line_mass * l / 2, middle / 2, _rod_inertia(line_mass * l / 2, l / 2))
            ET.SubElement(
                body, "geom", type="capsule", fromto=_vec([0, 0, 0, *middle]), size=_num(radius), **_NO_CONTACT
            )
            child = add_body(body, label, end, rest_rot)
            at = _vec(joint_at)
            if extensible:
                ET.SubElement(
                    child,
                    "joint",
                    name=f"{label}_extension",
                    type="slide",
                    pos=at,
                    axis="0 0 1",
                    stiffness=_num(ea / l),
                    damping=_num(ea / l * damping),
                    armature=_num(ea / l * (10 * timestep) ** 2),
                )
            if joint == "hinge":
                for axis, stiff in zip("xyz", (ei / l, ei / l, gj / l)):
                    ET.SubElement(
                        child,
                        "joint",
                        name=f"{label}_{axis}",
                        type="hinge",
                        pos=at,
                        axis={"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}[axis],
                        stiffness=_num(stiff),
                        damping=_num(stiff * damping),
                        armature=_num(stiff * (10 * timestep) ** 2),
                    )
            else:
                ET.SubElement(
                    child,
                    "joint",
                    name=f"{label}_ball",
                    type="ball",
                    pos=at,
                    stiffness=_num(ei / l),
                    damping=_num(ei / l * damping),
                    armature=_num(ei / l * (10 * timestep) ** 2),
                )
            ET.SubElement(
                child, "geom", type="capsule", fromto=_vec([*joint_at, 0, 0, 0]), size=_num(radius), **_NO_CONTACT
            )
            mass = _Mass()
            mass.add(line_mass * l / 2, joint_at / 2, _rod_inertia(line_mass * l / 2, l / 2))
            s = float(seg.length) * step / n
            if is_disk:
                disk_mass = float(seg.disk_mass)
                disk_radius = float(seg.disk_radius) if seg.disk_radius is not None else None
                offsets = np.asarray(seg.routing.offsets(np.asarray(s)))
                if disk_radius is None:
                    reach = np.linalg.norm(offsets[:, :2], axis=-1).max(initial=0.0)
                    disk_radius = 1.2 * reach if reach > 0 else (max(radii) if radii else 5 * radius)
                mass.add(disk_mass, [0, 0, 0], _disk_inertia(disk_mass, disk_radius))
                ET.SubElement(child, "geom", type="cylinder", size=f"{_num(disk_radius)} {_num(radius)}", **_NO_CONTACT)
            add_sites(child, label, j, np.asarray(seg.routing.offsets(np.asarray(s))))
            masses[label] = (child, mass)
            body = child
        disk += seg.num_disks
    # The tip body, in the frame at the robot's end.
    mass.add(float(robot.tip_mass), np.asarray(robot.tip_center_of_mass))

    for label, (element, m) in masses.items():
        if label == "disk_0":
            continue  # fixed to the world: its mass does nothing
        total, com, inertia = m.total()
        if total == 0:
            total, com, inertia = min_mass, np.zeros(3), np.eye(3) * min_mass * 1e-6
        full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
        # Before the first child element, where MuJoCo's schema puts it.
        element.insert(0, ET.Element("inertial", pos=_vec(com), mass=_num(total), fullinertia=_vec(full)))

    tendon_root = ET.SubElement(root, "tendon")
    actuator = ET.SubElement(root, "actuator")
    max_tension = None if robot.max_tension is None else np.asarray(robot.max_tension, float)
    for i in range(tendons):
        spatial = ET.SubElement(tendon_root, "spatial", name=f"tendon_{i}", width="0.0003")
        for site in sites[i]:
            ET.SubElement(spatial, "site", site=site)
        if drive is not None and drive.controlled[i]:
            # The cable's tension k max(0, d + d0 - (L0 - L)) (`DisplacementControlledRobot`,
            # eq. 1) as MuJoCo's tendon force gain * ctrl + b0 + b1 * L with ctrl = d, pulling
            # (negative), cut at zero when slack.
            k, d0 = float(drive.stiffness[i]), float(drive.offset[i])
            rest = float(np.sum(np.linalg.norm(np.diff(np.asarray(points[i]), axis=0), axis=-1)))
            ET.SubElement(
                actuator,
                "general",
                name=f"displacement_{i}",
                tendon=f"tendon_{i}",
                gaintype="fixed",
                gainprm=_num(-k),
                biastype="affine",
                biasprm=f"{_num(k * (rest - d0))} {_num(-k)} 0",
                forcelimited="true",
                forcerange=f"{_num(-1e3 * k * rest)} 0",
            )
            continue
        motor = ET.SubElement(actuator, "motor", name=f"tension_{i}", tendon=f"tendon_{i}", gear="-1")
        if max_tension is not None:
            motor.set("ctrlrange", f"0 {_num(max_tension[i])}")
            motor.set("ctrllimited", "true")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"
