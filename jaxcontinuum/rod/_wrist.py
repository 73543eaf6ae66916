"""The rigid wrist of seed 001 (section 3.1.3): a pitch-roll joint driven by shaft twist
through gear trains, and a gripper opened by a lead screw and a four-bar linkage.

**Kinematics (modified DH, Table 1 and eq. 5).** With Craig's convention
`T_{i-1,i} = Rot_x(alpha_{i-1}) Trans_x(a_{i-1}) Rot_z(theta_i) Trans_z(d_i)` and the rows
of Table 1 (alpha, a, d, theta): `(0, 0, a2, 90 deg)`, `(90 deg, 0, 0, theta_R1)`,
`(-90 deg, 0, a1, theta_R2)`, `(0, 0, a0, 0)`, the product is

    T_15^11 = [[-s2, -c2,   0,  0              ],
               [c1 c2, -c1 s2, -s1, -s1 (a0 + a1)],
               [s1 c2, -s1 s2,  c1, a2 + (a0 + a1) c1],
               [0, 0, 0, 1]]

(`c1 = cos theta_R1`, ...). The OCR of Table 1 and of eq. 5 drops every minus sign. The
entries that survive with their `+` signs (`a2 + a0 c1 + a1 c1`) need the two twists of
opposite sign, but they do not fix which is which: flipping both (`alpha_12 = -90 deg`,
`alpha_13 = +90 deg`, `twist_sign=-1`) gives the same entries up to sign, with `s1` negated,
i.e. `T_15^11(theta_R1, theta_R2)` of the flipped chain is this one at `-theta_R1`: the
pitch is mirrored. The seed's pitch range (-40 to +45 deg, section 4.5, measured as the
angle between the gripper's lines before and after, in Fig. 13's photographs) is met by
both; only the side to which a positive pitch swings the gripper (-y_11 here, +y_11
flipped) tells them apart, and the text does not say it. We keep `twist_sign=+1`.

**Gear trains (eqs. 6-8).** With `i = z_driven / z_driving` per pair, the pitch is
`theta_R1 = theta_pitch_shaft / (i_12 i_23)`, the roll `theta_R2 = (theta_roll_shaft -
dtheta_s4) / i_67` (a torsion spring on the shaft), and the lead-screw nut travels
`d = lead / (2 pi) (theta_grip_shaft / i_45 - dtheta_s5)` (spring on gear g5; single-start
thread, lead 0.25 mm).

**Gripper linkage (eqs. 9-11).** In the jaw's plane (x across, z along the wrist), the jaw
pivots at `J1 = (x_1, 0)` (`x_1` = 0.5 mm), the nut carries `J3 = (0, -(z_max - d))`, and
the coupler joint `J2 = J1 + a4 (sin theta_3, cos theta_3) = J3 + a5 (sin theta_4,
cos theta_4)`:

    a4 sin theta_3 = a5 sin theta_4 - x_1,      a4 cos theta_3 = a5 cos theta_4 - (z_max - d),

solved for `(theta_3, theta_4)` by Newton from the closed state. (These signs close the
seed's linkage: at `d = 0`, `theta_3 = 154.4 deg`, `a4 = 5.1`, `x_1 = 0.5`, `z_max = 3.3`
give `|J2 - J3| = 3.000 mm = a5`.) The jaw is a rigid body turning about `J1` by
`theta_3 - theta_3i`; eq. 11 measures the angle between the two jaws' lines, each through
two points of the jaw (its tip at `a3` and a point at `a6`), so every reading of its
garbled signs that keeps both points on the jaw changes by exactly `2 (theta_3 - theta_3i)`.
We report the opening from the closed state, `alpha = 2 (theta_3 - theta_3i)`: 0 closed,
57.57 deg at the end of the stated nut range `z_max - d = 2.1 mm`, against the 53 deg the
seed measured (section 4.5).
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float

from .._checks import check_nonnegative, check_positive, is_concrete


def _scalar(x):
    return jnp.asarray(x, dtype=float)


def mdh(alpha, a, theta, d):
    """One modified-DH (Craig) transform `Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d)`,
    4x4 [m, rad]."""
    ca, sa, ct, st = jnp.cos(alpha), jnp.sin(alpha), jnp.cos(theta), jnp.sin(theta)
    zero, one = jnp.zeros_like(ct), jnp.ones_like(ct)
    return jnp.stack(
        [
            jnp.stack([ct, -st, zero, a * one]),
            jnp.stack([ca * st, ca * ct, -sa * one, -sa * d]),
            jnp.stack([sa * st, sa * ct, ca * one, ca * d]),
            jnp.stack([zero, zero, zero, one]),
        ]
    )


def _linkage_residual(y, args):
    wrist, d = args
    t3, t4 = y
    return (
        jnp.stack(
            [
                wrist.a4 * jnp.sin(t3) - wrist.a5 * jnp.sin(t4) + wrist.pivot_offset,
                wrist.a4 * jnp.cos(t3) - wrist.a5 * jnp.cos(t4) + (wrist.z_max - d),
            ]
        )
        / wrist.a4
    )


class RigidWrist(eqx.Module):
    """The pitch-roll wrist and gripper of seed 001 (Fig. 2-3, Table 1, eqs. 5-11).

    **Arguments** (lengths in m, angles in rad):

    - `a0`, `a1`, `a2`: DH lengths (Table 1): roll joint to gripper frame, pitch to roll
      joint, flexible tip to pitch axis.
    - `pitch_ratio`, `roll_ratio`, `grip_ratio`: gear ratios `i_12 i_23`, `i_67`, `i_45`
      (driven over driving teeth) [-].
    - `lead`: lead-screw advance per turn [m].
    - `a3`, `a4`, `a5`, `a6`: gripper link lengths; `theta3_closed`, `theta5_closed`: angles
      of links a4 and a6 to the z axis when closed; `pivot_offset`: x of the jaw pivot J1;
      `z_max`, `z_min`: range of the nut distance `z_max - d` (closed at `z_max`).
    - `pitch_min`, `pitch_max`: pitch range.
    - `mass` [kg], `center_of_mass` (3,) [m, in DH frame 14, which pitches and rolls with
      the gripper]: the wrist's weight (seed eq. 24).
    - `twist_sign`: static, +1 (default) for the twists `(alpha_12, alpha_13) = (+90,
      -90) deg`, -1 for the flipped pair, which mirrors the pitch (module docstring).
    """

    a0: Float[Array, ""] = eqx.field(converter=_scalar)
    a1: Float[Array, ""] = eqx.field(converter=_scalar)
    a2: Float[Array, ""] = eqx.field(converter=_scalar)
    pitch_ratio: Float[Array, ""] = eqx.field(converter=_scalar)
    roll_ratio: Float[Array, ""] = eqx.field(converter=_scalar)
    grip_ratio: Float[Array, ""] = eqx.field(converter=_scalar)
    lead: Float[Array, ""] = eqx.field(converter=_scalar)
    a3: Float[Array, ""] = eqx.field(converter=_scalar)
    a4: Float[Array, ""] = eqx.field(converter=_scalar)
    a5: Float[Array, ""] = eqx.field(converter=_scalar)
    a6: Float[Array, ""] = eqx.field(converter=_scalar)
    theta3_closed: Float[Array, ""] = eqx.field(converter=_scalar)
    theta5_closed: Float[Array, ""] = eqx.field(converter=_scalar)
    pivot_offset: Float[Array, ""] = eqx.field(converter=_scalar)
    z_max: Float[Array, ""] = eqx.field(converter=_scalar)
    z_min: Float[Array, ""] = eqx.field(converter=_scalar)
    pitch_min: Float[Array, ""] = eqx.field(converter=_scalar)
    pitch_max: Float[Array, ""] = eqx.field(converter=_scalar)
    mass: Float[Array, ""] = eqx.field(default=0.0, converter=_scalar)
    center_of_mass: Float[Array, "3"] = eqx.field(default_factory=lambda: jnp.zeros(3), converter=jnp.asarray)
    twist_sign: int = eqx.field(default=1, static=True)

    def __check_init__(self):
        if self.twist_sign not in (1, -1):
            raise ValueError(f"RigidWrist.twist_sign must be +1 or -1, got {self.twist_sign!r}.")
        lengths = (
            "a0",
            "a1",
            "a2",
            "a3",
            "a4",
            "a5",
            "a6",
            "lead",
            "z_max",
            "z_min",
            "pitch_ratio",
            "roll_ratio",
            "grip_ratio",
        )
        check_positive("RigidWrist", **{name: getattr(self, name) for name in lengths})
        check_nonnegative("RigidWrist", mass=self.mass)
        if is_concrete(self.z_min, self.z_max) and not self.z_min < self.z_max:
            raise ValueError("RigidWrist.z_min must be below z_max.")
        if self.center_of_mass.shape != (3,):
            raise ValueError("RigidWrist.center_of_mass must have shape (3,).")

    # ---- drive: shaft twist -> joint space ---------------------------------------------

    @property
    def stroke(self):
        """Largest nut travel from closed, `z_max - z_min` [m]."""
        return self.z_max - self.z_min

    def joints(self, shaft_angles, spring_twist=None):
        """`(pitch, roll, nut travel d)` [rad, rad, m] from the twists of the pitch,
        roll and gripper shafts (eqs. 6-8).

        **Arguments:**

        - `shaft_angles`: `(3,)` motor-side twist [rad] of the roll, gripper and pitch
          shafts (shafts 1, 2, 3 of section 4.5).
        - `spring_twist`: `(2,)` torsion-spring twists `(dtheta_s4, dtheta_s5)` [rad] of
          the roll and gripper drives; default 0 (rigid springs).
        """
        shaft_angles = jnp.asarray(shaft_angles)
        if spring_twist is None:
            spring_twist = jnp.zeros(2, shaft_angles.dtype)
        roll_in, grip_in, pitch_in = shaft_angles[0], shaft_angles[1], shaft_angles[2]
        pitch = pitch_in / self.pitch_ratio  # eq. 6
        roll = (roll_in - spring_twist[0]) / self.roll_ratio  # eq. 7
        travel = self.lead / (2 * jnp.pi) * (grip_in / self.grip_ratio - spring_twist[1])  # eq. 8
        return pitch, roll, travel

    def shaft_angles(self, pitch, roll, travel):
        """The inverse of `joints` with rigid springs: shaft twists [rad] for a pitch,
        roll [rad] and nut travel [m]."""
        return jnp.stack(
            [roll * self.roll_ratio, 2 * jnp.pi * travel / self.lead * self.grip_ratio, pitch * self.pitch_ratio]
        )

    # ---- the DH chain -------------------------------------------------------------------

    def frames(self, pitch, roll):
        """`(T_14, T_15)`: DH frames 14 (roll link) and 15 (gripper) in frame 11, the
        end of the flexible joint (4x4, m)."""
        half = self.twist_sign * jnp.pi / 2
        zero = jnp.zeros_like(pitch)
        t12 = mdh(zero, zero, zero + jnp.pi / 2, self.a2 + zero)
        t13 = mdh(zero + half, zero, pitch, zero)
        t14 = mdh(zero - half, zero, roll, self.a1 + zero)
        t15 = mdh(zero, zero, zero, self.a0 + zero)
        t_14 = t12 @ t13 @ t14
        return t_14, t_14 @ t15

    def gripper_transform(self, pitch, roll):
        """`T_15^11`, eq. 5 (4x4, m)."""
        return self.frames(pitch, roll)[1]

    def center_of_mass_in_tip(self, pitch, roll):
        """Centre of mass of the wrist in frame 11 [m]."""
        t14, _ = self.frames(pitch, roll)
        return t14[:3, :3] @ self.center_of_mass + t14[:3, 3]

    # ---- gripper linkage ------------------------------------------------------------------

    def closed_coupler_angle(self):
        """`theta_4` of the closed gripper, from the geometry at `d = 0` [rad]."""
        jx = self.pivot_offset + self.a4 * jnp.sin(self.theta3_closed)
        jz = self.a4 * jnp.cos(self.theta3_closed)
        return jnp.arctan2(jx, jz + self.z_max)

    def linkage(self, travel):
        """`(theta_3, theta_4, result)`: the linkage angles [rad] at nut travel `travel`
        [m], by Newton from the closed state (eqs. 9-10); `result` is an optimistix
        result code (successful unless the linkage cannot close)."""
        y0 = jnp.stack([self.theta3_closed, self.closed_coupler_angle()])
        sol = optx.root_find(
            _linkage_residual,
            optx.Newton(rtol=1e-12, atol=1e-12),
            y0,
            args=(self, travel),
            max_steps=32,
            throw=False,
        )
        return sol.value[0], sol.value[1], sol.result

    def opening_angle(self, travel):
        """Gripper opening [rad] from closed, `2 (theta_3(d) - theta_3(0))` (eq. 11).

        The closed angle is the linkage's own solution at `d = 0` (154.393 deg with the
        seed's lengths, whose stated 154.4 deg is rounded), so closed is exactly 0."""
        t3, _, _ = self.linkage(travel)
        t30, _, _ = self.linkage(jnp.zeros_like(travel))
        return 2.0 * (t3 - t30)

    # ---- limits ---------------------------------------------------------------------------

    def check(self, pitch, travel, *, where=""):
        """`ValueError` for concrete joint values past the wrist's limits: pitch outside
        `[pitch_min, pitch_max]`, nut travel below 0 (past closure) or beyond the stroke
        (past full opening)."""
        p, d = np.asarray(pitch), np.asarray(travel)
        lo, hi = float(self.pitch_min), float(self.pitch_max)
        bad = (p < lo - 1e-12) | (p > hi + 1e-12)
        if np.any(bad):
            raise ValueError(
                f"{where}pitch {np.rad2deg(p[bad] if p.ndim else p)} deg is outside the wrist's "
                f"range [{np.rad2deg(lo):.1f}, {np.rad2deg(hi):.1f}] deg (seed 001, section 4.5)."
            )
        if np.any(d < -1e-15):
            raise ValueError(
                f"{where}gripper command past closure: nut travel {d * 1e3} mm < 0 (the jaws "
                "are closed at travel 0; twist the gripper shaft the other way)."
            )
        stroke = float(self.stroke)
        if np.any(d > stroke + 1e-15):
            raise ValueError(
                f"{where}gripper command past full opening: nut travel {d * 1e3} mm > "
                f"{stroke * 1e3:.3g} mm (z_max - z_min)."
            )
