"""TakoBot: a lumped wire-driven robot of rigid rods, universal joints and sliding discs.

Seed 000 (sections 2-3). `n` rigid rods are joined by universal joints; on every rod a
disc may slide along it (linear bearing) and turn about it. Four compression springs
join neighbouring discs; wires run inside the springs (and, in the proximal section,
through further eyelets) from the base disc to the disc where they end. Every wire is
tensioned by a pretension mechanism and driven by a lead-screw motor that pulls one wire
of a pair and releases the other.

**Kinematics** (seed eqs. 1-7). Rod `i = 1..n` has the frame
`R_i = R_{i-1} R_y(theta_y,i) R_x(theta_x,i)`, `R_0 = I`; its universal joint sits at
`u_1 = (0, 0, l_0)`, `u_{i+1} = u_i + L R_i e_z`. Disc `i` has its centre at
`p_i = u_i + l_i R_i e_z` (slide `l_i`; the tip disc `n` has the fixed `l_n`) and the frame
`D_i = R_i R_z(psi_i)` (twist `psi_i` about its rod). The base disc `0` is the base frame.
Eyelet `w` of disc `i` is at `e_{i,w} = p_i + D_i r (cos alpha_w, sin alpha_w, 0)`.

**Potential energy.** Every force is conservative:

- springs (eq. 10): chord `g = |e_{j,s} - e_{j-1,s}|` of spring `s` in gap `j`, force
  `S = k (L_s - g)` (positive in compression), energy `k (L_s - g)^2 / 2`;
- wires and pretension springs (eqs. 13-15, derived below): energy `k_p u_w^2 / 2`;
- gravity of discs, rods and payload: `-m g . x`.

**Pretension mechanism (eqs. 13-15, derived; the OCR of eqs. 14-15 is garbled).** A wire
runs half round a roller on the roller holder, which a pretension spring of stiffness
`k_p` pushes: the spring carries both strands, `2 f = k_p u_p` (eq. 13). The roller is a
movable pulley, so taking up a length `Delta` of wire moves it, and compresses the spring,
by `Delta / 2`. Two things take up wire: the motor, pulling wire `sigma` by
`s = lambda phi / (2 pi)` (lead `lambda`) and paying out its partner `sigma^` by the same
`s`; and the robot, whose eyelet-to-eyelet path `P_w = sum_j |e_{j,w} - e_{j-1,w}|`
exceeds its straight length `P_w0`. Hence

    u_p,sigma  = u_p0 + s / 2 + (P_sigma  - P_sigma0 ) / 2,
    u_p,sigma^ = u_p0 - s / 2 + (P_sigma^ - P_sigma^0) / 2,      (eq. 14 divided by 2)
    f_w = k_p u_p,w / 2.                                          (eq. 15)

(The printed eq. 15 carries `2 u_p0` where eq. 14 gives `u_p0`; we use eq. 14.) The energy
`k_p u^2 / 2` gives the generalised force `k_p u du/dv = f dP/dv`: a frictionless wire of
tension `f` along its path, and `dV/dphi = (f_sigma - f_sigma^) lambda / (2 pi)`, the motor
torque.

**Residual** (the seed's eqs. 8-11, in generalised coordinates). With `F_k`, `N_k` the net
force on disc `k` and its moment about the origin (springs, wires, weight, payload),
`W_k` the weight of rod `k` at its midpoint `c_k`:

- joint `i`: the moment of everything distal, `M_i = sum_{k>=i} (N_k + c_k x W_k) -
  u_i x sum_{k>=i} (F_k + W_k)` (reverse cumulative sums), projected on the joint's two
  axes `R_{i-1} R_y e_x` and `R_{i-1} e_y` (the third component is carried by the
  universal joint as torsion). The seed's eq. 9 balances only the spring forces on disc
  `i` about `u_i`: it omits the wire loads `f (t_{i+1} - t_i)` on the eyelets a wire
  passes and the loads on the discs beyond, which a free body of everything distal of
  the joint must include (and which the energy gradient confirms);
- disc twist: the moment on disc `i` about its own centre along `R_i e_z`;
- disc slide: the force on disc `i` along `R_i e_z` (eq. 11).

Each is the generalised force `-dV/dq` by virtual work, which the tests check against
`jax.grad` of the energy. Moments are divided by `k L * L`, forces by `k L` (`k` the spring
stiffness, `L` the joint spacing), and the slides are the unknowns `(l - l_ref) / L`, so
that `residual = -grad V / (k L^2)` exactly.

**The seed's balance, as printed (`balance="seed"`).** For comparison with the seed's own
results, `balance="seed"` replaces the residual by the seed's eqs. 8, 9, 11 and 12 read
literally (same unknowns, tensions, outputs and status flags; only the balance differs).
Notation: `t_{j,w}` the unit chord of wire/eyelet column `w` in gap `j` (disc `j-1` to
`j`), `S_{j,w}` the spring force there (eq. 10, zero where no spring is fitted),
`e_{i,w}` the eyelets, `f_w` the tensions (eqs. 13-15 as above), `m_w` the payload,
`m_p` "the mass of one unit including the plate, the rod and the universal joint" (we
take `disc_mass + rod_mass`, lumped at the disc centre `p_k` as the printed terms put
it). How each printed equation is read:

- eq. 8, joint `u_n` (tip): `sum_w (e_{n,w} - u_n) x (S_{n,w} - f_w) t_{n,w} + m_w (p_n - u_n)
  x g = 0` over the distal wires. The print writes the spring/wire terms as
  `(S - f) t x (e - u)` but the gravity term as `(p - u) x g`: with one cross-product
  order for both, as here (`arm x force`), gravity pulls down; with the orders as printed
  it would push the robot up. We take this as a typesetting slip, not a claim.
- eq. 9, joint `u_i` of the distal section (`i = m+1..n-1`): `sum_w (e_{i,w} - u_i) x
  (S_{i,w} t_{i,w} - S_{i+1,w} t_{i+1,w}) + (m_w (p_n - u_i) + m_p sum_{k=i+1}^{n-1} (p_k -
  u_i)) x g = 0`: the springs of the two gaps at disc `i` only, no wire term, gravity of
  the payload and of units `i+1..n-1` (as printed: neither unit `i` itself nor the tip
  unit). OCR: the overbar `(overline{a_{i+1}} - overline{a_i})`, and the hatted terms'
  `(overline{hat a_{i+1}} - hat a_i)`, are read as the unit vector of the difference,
  `overline{a_{i+1} - a_i}`, as eq. 8 defines it.
- eq. 11, slide of disc `i`: `(sum_w (S_{i,w} t_{i,w} - S_{i+1,w} t_{i+1,w}) + (n - i) m_p g)
  . (p_i - u_i) = 0`; we project on the unit rod axis instead of `p_i - u_i = l_i R_i e_z`
  (the same zero set for `l_i > 0`, better scaled). Note the weight of `n - i` units on
  disc `i`.
- eq. 12 (unnumbered in the OCR, "equilibrium in moments at U_m"), the boundary joint:
  `sum_{w distal} (e_{m,w} - u_m) x (-S_{m+1,w} t_{m+1,w}) + sum_{w proximal} (e_{m,w} - u_m)
  x (S_{m,w} - f_w) t_{m,w} + (m_w (p_n - u_m) + m_p sum_{k=m+1}^{n-1} (p_k - u_m)) x g = 0`:
  the distal springs above disc `m` push it down, the proximal springs below push it up,
  the proximal wires end on it; the distal wires passing it are absent.
- the proximal section, "similar equations as (9), (10) and (11)" with the proximal
  eyelets: eq. 9 with the proximal springs for joints `i = 1..m-1` (the distal wires
  that pass through these discs appear nowhere) and eq. 11 for discs `i = 1..m-1`.
  For the boundary disc's slide (sliding only with `fixed_boundary=False`) the literal
  substitution would drop the distal springs above it; we take the loads eq. 12 lists on
  disc `m` (both springs and the ending proximal wires) plus `(n - m) m_p g`.
- with `twisting=True`, the third component of the seed's vector moment equation (its
  `theta_z` row), on the rod axis, plus the optional twist springs.

In short: a wire's tension enters only at the disc where it ends; the loads that a
free body of everything distal of joint `i` carries (wire forces `f (t_{i+1} - t_i)` on
the eyelets it passes, the loads of discs `i+1..n`) are absent, and spring forces of gap
`i+1` act on joint `i` through disc `i`. This residual is not the gradient of any
energy (its Jacobian is not symmetric, tested), so for it `residual_jacobian` is
forward mode (`jax.jacfwd` of `residual`), and `hessian` / `stability` raise: its
equilibria are not stationary points of the energy. The tensions are never checked
for slack by the seed; `status` still reports it. The tip unit is the only one where
the two balances coincide (with massless discs and rods: the seed gives the tip unit no
mass of its own), tested.

**Capstan friction at the eyelets (`capstan=True`).** The seed assumes the wires slide
freely (assumption 3.1 (1)) and then blames the fixed-disc robot's behaviour on eyelet
friction (sec. 4.1, Figs. 20 and 27). With `capstan=True` a wire passing eyelet `k` is
bent by the wrap angle `beta_k`, the angle between its unit chords `t_k` below and
`t_{k+1}` above (at the base disc the wire arrives along the base axis `e_z`, an
assumption: the actuation unit sits behind the base disc), and the Euler-Eytelwein law
with friction coefficient `mu` (`eyelet_friction`) relates the tensions on either side:

    T_{k+1} = T_k exp(-sigma_w mu beta_k),   T_1 = f_w exp(-sigma_w mu beta_0),

`f_w` the tension the pretension mechanism holds at the base (eqs. 13-15, unchanged: the
wire is inextensible, so the take-up is still its path). `sigma_w = +1` for a wire the
motor pulls in (it slides towards the base; friction holds it back, so its tension falls
towards its end), `-1` for one paid out (it slides outwards, its tension grows towards
its end), `0` for a wire at rest (uniform tension: one of the states its stick band
allows). The slip is taken to be the way the motor drives the wire:
`sigma_w = WIRE_SIGN_w * sign(d_motor)` with `d = motor_direction` where it is nonzero
and `sign(phi)` where it is 0 (the default: every motor turned monotonically from the
straight rest state, as in the seed's Figs. 20-22). The eyelet then carries
`T_{k+1} t_{k+1} - T_k t_k`, whose part along the wire is the friction force; the
residual keeps its free-body form with the gap tension `T_j` in place of `f_w`, so the
friction is internal to any free body that contains the wire (tested). Everything is
smooth in `mu` and in the state except the wrap of a straight wire (`beta = 0`, a cone
point of the angle; its derivative is taken as 0 there) and a motor that reverses: with
`motor_direction` 0 the slip flips where its angle crosses 0, so the tensions jump there
(the wire crosses its stick band) and derivatives at that point are the wire-at-rest
ones; give `motor_direction` to differentiate on one side. Friction is not conservative:
with `capstan=True` the residual is not an energy gradient, `residual_jacobian` is
forward mode and `hessian` / `stability` raise. `mu = 0` gives today's residual to the
bit; `capstan=False` (the default) runs today's program.

**Unknowns.** `theta_x, theta_y` of every joint, then `psi_i` of every disc that turns and
`(l_i - l_ref) / L` of every disc that slides. The base and tip discs never slide. By
default (the real robot, sec. 2.1, and assumption 3.1 (2): "all discs do not rotate about
a backbone shaft") the section-boundary disc does not slide either and no disc turns:
`3n - 2` unknowns; `fixed_boundary=False` is the seed's simulation, `3n - 1` (sec. 4: 20
equations for n = 7; the `takobot` preset's default).
`twisting=True` adds the disc turns: the seed's springs push along their chord only, so a
turned disc between compressed springs is pushed further round, and without
`twist_stiffness` the distal discs' twist is *unstable* (a negative eigenvalue of the
energy Hessian, see `stability`); that is why the seed assumes it away.
`twisting=True, fixed_boundary=False, tip_twists=True` is the seed's count `4n - 1` of
sec. 3.3. With the boundary disc free, the proximal wires ending on it drag it towards
the base (by 14 mm in the preset; `status` reports a disc that leaves its rod).
`sliding=False` (the prototype) has `2n`.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from .._lie import rot_x, rot_y, rot_z
from .._model import AbstractEquilibriumModel
from ._takobot_jacobian import residual_jacobian as _structured_jacobian
from ._wires import capstan_tensions, WIRE_ANGLES, WIRE_MOTOR, WIRE_SIGN, wrap_angles

# `TakoBot.balance`: the residual's moment/force balance (see the module docstring).
BALANCES = ("consistent", "seed")

# Status bits of `TakoBotOutputs.status` (0: physical).
STATUS_WIRE_SLACK = 1
STATUS_SPRING_SOLID = 2
STATUS_DISC_PAST_ROD_END = 4
STATUS_MESSAGES = {
    STATUS_WIRE_SLACK: (
        "a wire went slack (it would need negative tension): its pretension spring is past its free "
        "length (the motor paid out more wire than the pretension holds); reduce that "
        "motor angle or raise `pretension_compression`"
    ),
    STATUS_SPRING_SOLID: ("a spring is compressed below its solid length; reduce the motor angles"),
    STATUS_DISC_PAST_ROD_END: ("a disc slid past the end of its rod (outside [slide_min, slide_max])"),
}


def status_message(code: int) -> str:
    """Human-readable meaning of a `status` bit field; `"ok"` for 0."""
    code = int(code)
    if code == 0:
        return "ok"
    return "; ".join(msg for bit, msg in STATUS_MESSAGES.items() if code & bit)


class TakoBotOutputs(eqx.Module):
    """The state of a TakoBot at equilibrium (SI units, base frame).

    - `tip_position` (3,) [m], `tip_rotation` (3, 3): the tip disc frame.
    - `disc_frames` (n + 1, 4, 4): homogeneous frames of the base disc and discs 1..n.
    - `joint_positions` (n, 3) [m]: the universal joints `u_1..u_n`.
    - `slides` (n,) [m]: `l_i`, rod joint to disc, for discs 1..n (the tip's is fixed).
    - `twists` (n,) [rad]: disc turn about its rod.
    - `wire_tensions` (8,) [N]: wires a, a^, c, c^, b, b^, d, d^ at the base disc (the
      pretension mechanism's side; negative = would be slack).
    - `gap_tensions` (n, 8) [N]: each wire's tension in gap j = 1..n (0 where it does not
      run); equal to `wire_tensions` along the wire unless `capstan=True`.
    - `wire_lengths` (8,) [m]: eyelet-to-eyelet path in the robot.
    - `spring_forces` (n, 4) [N]: gap j = 1..n (disc j-1 to j), positive in compression.
    - `spring_lengths` (n, 4) [m].
    - `motor_torques` (4,) [N m]: motors a, b, c, d (ideal lead screws).
    - `status` (): bit field, 0 if physical, else `STATUS_*` bits (`status_message`).
    - `coordinates` (num_unknowns,): the unknowns `v` (to evaluate e.g. `stability`).
    """

    tip_position: Float[Array, "3"]
    tip_rotation: Float[Array, "3 3"]
    disc_frames: Float[Array, "discs 4 4"]
    joint_positions: Float[Array, "joints 3"]
    slides: Float[Array, " joints"]
    twists: Float[Array, " joints"]
    wire_tensions: Float[Array, "8"]
    gap_tensions: Float[Array, "joints 8"]
    wire_lengths: Float[Array, "8"]
    spring_forces: Float[Array, "joints 4"]
    spring_lengths: Float[Array, "joints 4"]
    motor_torques: Float[Array, "4"]
    status: Int[Array, ""]
    coordinates: Float[Array, " v"]


class _State(eqx.Module):
    rods: Array  # (n, 3, 3) R_i
    prev: Array  # (n, 3, 3) R_{i-1}
    joints: Array  # (n, 3) u_i
    centres: Array  # (n + 1, 3) p_0..p_n
    frames: Array  # (n + 1, 3, 3) D_0..D_n
    eyelets: Array  # (n + 1, 8, 3)
    chords: Array  # (n, 8, 3): gap j = 1..n, eyelet j minus eyelet j - 1
    slides: Array  # (n,)
    twists: Array  # (n,)
    theta_y: Array  # (n,)


class TakoBot(AbstractEquilibriumModel):
    """The TakoBot equilibrium model (seed 000, eqs. 1-15); actuation: the motor angles
    `(4,)` [rad] of motors a, b, c, d.

    **Fields** (SI units; `n` units, of which the `num_proximal` nearest the base form the
    proximal section driven by motors b and d, the rest the distal one, motors a and c):

    - `segment_length` [m]: joint spacing `L` (Table 1: 35 mm).
    - `base_offset` [m]: base disc to the first joint, `l_0`.
    - `tip_offset` [m]: last joint to the tip disc, `l_n`.
    - `reference_slide` [m]: joint to disc of every fixed disc, and of the sliding
      discs at `v = 0`.
    - `eyelet_radius` [m]: radius of the eyelets and springs on the discs.
    - `spring_stiffness` [N/m], `spring_free_length` [m], `spring_solid_length` [m].
    - `pretension_stiffness` [N/m] (`k_p`), `pretension_compression` [m] (`u_p0`, the
      pretension spring's compression with the motors at 0 and the robot straight).
    - `lead` [m]: lead-screw advance per motor revolution (`lambda`).
    - `disc_mass`, `rod_mass`, `payload` [kg]: per disc (at its centre), per rod (at its
      midpoint), at the tip disc centre.
    - `gravity` (3,) [m/s^2].
    - `slide_min`, `slide_max` [m]: the travel of a sliding disc on its rod.
    - `num_units`, `num_proximal`, `sliding`, `fixed_boundary`, `twisting`,
      `tip_twists`: static structure (see the module docstring).
    - `twist_stiffness` [N m/rad]: a torsion spring `k_psi (psi_j - psi_{j-1})^2 / 2`
      between neighbouring discs (only with `twisting=True`; default 0, the seed's
      springs that push along their chord only).
    - `balance` (static): `"consistent"` (default: the free-body balance of everything
      distal of each joint, equal to `-grad energy`) or `"seed"` (the seed's eqs. 8, 9,
      11, 12 as printed, for comparison; not an energy gradient, so `hessian` and
      `stability` raise for it). See the module docstring.
    - `eyelet_friction` [-]: wire-eyelet friction coefficient `mu` of the capstan law
      (default 0; a nonzero value needs `capstan=True`).
    - `motor_direction` (4,) [-]: the sign each motor last turned (motors a, b, c, d),
      which sets which way its wires slide through the eyelets; 0 (the default) takes
      `sign(phi)`, monotonic loading from the straight rest state.
    - `capstan` (static): capstan friction at the eyelets (see the module docstring);
      default `False`, the seed's frictionless wires (assumption 3.1 (1)).
    """

    segment_length: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    base_offset: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    tip_offset: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    reference_slide: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    eyelet_radius: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    spring_stiffness: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    spring_free_length: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    spring_solid_length: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    pretension_stiffness: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    pretension_compression: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    lead: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    disc_mass: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    rod_mass: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    payload: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    gravity: Float[Array, "3"] = eqx.field(converter=jnp.asarray)
    slide_min: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    slide_max: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    num_units: int = eqx.field(static=True)
    num_proximal: int = eqx.field(static=True)
    sliding: bool = eqx.field(static=True, default=True)
    fixed_boundary: bool = eqx.field(static=True, default=True)
    twisting: bool = eqx.field(static=True, default=False)
    tip_twists: bool = eqx.field(static=True, default=False)
    twist_stiffness: Float[Array, ""] = eqx.field(converter=jnp.asarray, default=0.0)
    balance: str = eqx.field(static=True, default="consistent")
    eyelet_friction: Float[Array, ""] = eqx.field(converter=jnp.asarray, default=0.0)
    motor_direction: Float[Array, "4"] = eqx.field(converter=jnp.asarray, default=(0.0, 0.0, 0.0, 0.0))
    capstan: bool = eqx.field(static=True, default=False)

    def __check_init__(self):
        if not isinstance(self.num_units, int) or self.num_units < 2:
            raise ValueError(f"TakoBot needs num_units >= 2 (one unit per section at least), got {self.num_units!r}.")
        if not 1 <= self.num_proximal <= self.num_units - 1:
            raise ValueError(
                f"num_proximal must be in [1, num_units - 1] = [1, {self.num_units - 1}] "
                f"(both sections need a unit), got {self.num_proximal!r}."
            )
        if self.balance not in BALANCES:
            raise ValueError(
                f"balance must be one of {BALANCES} ('consistent': the free-body balance, "
                f"equal to the energy gradient; 'seed': the seed's eqs. 8, 9, 11, 12 as "
                f"printed), got {self.balance!r}."
            )
        if jnp.shape(self.gravity) != (3,):
            raise ValueError(f"gravity must be a 3-vector [m/s^2], got shape {jnp.shape(self.gravity)}.")
        if jnp.shape(self.motor_direction) != (4,):
            raise ValueError(
                f"motor_direction must be a (4,) array (motors a, b, c, d: +1, -1 or 0), got shape "
                f"{jnp.shape(self.motor_direction)}."
            )
        if self.capstan and self.balance != "consistent":
            raise ValueError(
                f"capstan=True needs balance='consistent': the seed's printed balance applies a wire's "
                f"tension only where it ends, so friction at the eyelets it passes has nothing to act "
                f"on; got balance={self.balance!r}."
            )
        mu = self.eyelet_friction
        if not isinstance(mu, jax.core.Tracer):
            if np.any(np.asarray(mu) < 0):
                raise ValueError(f"eyelet_friction must be >= 0 (a friction coefficient), got {np.asarray(mu)!r}.")
            if not self.capstan and np.any(np.asarray(mu) != 0):
                raise ValueError(
                    f"eyelet_friction={np.asarray(mu)!r} has no effect with capstan=False; set "
                    f"capstan=True to add the capstan friction at the eyelets."
                )

    # ---- structure (static NumPy) --------------------------------------------------

    @property
    def _slide_free(self) -> np.ndarray:
        """(n,) which discs 1..n slide."""
        i = np.arange(1, self.num_units + 1)
        free = (i < self.num_units) & self.sliding
        if self.fixed_boundary:
            free &= i != self.num_proximal
        return free

    @property
    def _twist_free(self) -> np.ndarray:
        i = np.arange(1, self.num_units + 1)
        free = ((i < self.num_units) | self.tip_twists) & self.sliding & self.twisting
        if self.fixed_boundary:
            free &= i != self.num_proximal
        return free

    @property
    def num_unknowns(self) -> int:
        return 2 * self.num_units + int(self._twist_free.sum()) + int(self._slide_free.sum())

    @property
    def _wire_present(self) -> np.ndarray:
        """(n, 8): whether wire w crosses gap j (disc j-1 to disc j), j = 1..n."""
        j = np.arange(1, self.num_units + 1)[:, None]
        distal = np.arange(8)[None, :] < 4
        return distal | (j <= self.num_proximal)

    @property
    def _spring_wire(self) -> np.ndarray:
        """(n, 4): the eyelet (wire index) each spring of gap j is fitted round: the
        proximal wires' in the proximal section, the distal wires' in the distal one."""
        j = np.arange(1, self.num_units + 1)[:, None]
        return np.where(j <= self.num_proximal, np.arange(4, 8)[None], np.arange(4)[None])

    @property
    def _spring_mask(self) -> np.ndarray:
        """(n, 8): whether a spring is fitted round eyelet column w in gap j. Dense masks
        rather than gathers/scatters: under `jacfwd` (Newton's Jacobian) batched
        scatters cost far more than the residual on the CPU."""
        mask = np.zeros((self.num_units, 8), bool)
        np.put_along_axis(mask, self._spring_wire, True, axis=1)
        return mask

    def _selection(self, free: np.ndarray) -> np.ndarray:
        """(n, k) 0/1 matrix placing k free unknowns into an n-vector (a matmul, not a
        scatter, for the same reason)."""
        idx = np.nonzero(free)[0]
        e = np.zeros((self.num_units, idx.size))
        e[idx, np.arange(idx.size)] = 1.0
        return e

    # ---- scales and unknowns -------------------------------------------------------

    def _force_scale(self):
        return self.spring_stiffness * self.segment_length

    def _unpack(self, v):
        n = self.num_units
        tx, ty = v[:n], v[n : 2 * n]
        nt = int(self._twist_free.sum())
        tw = v[2 * n : 2 * n + nt]
        sl = v[2 * n + nt :]
        twists = jnp.asarray(self._selection(self._twist_free), v.dtype) @ tw
        fixed = jnp.where(np.arange(n) == n - 1, self.tip_offset, self.reference_slide)
        slides = fixed.astype(v.dtype) + self.segment_length * (
            jnp.asarray(self._selection(self._slide_free), v.dtype) @ sl
        )
        return tx, ty, twists, slides

    def _state(self, v) -> _State:
        tx, ty, twists, slides = self._unpack(v)
        ry = rot_y(ty)
        local = ry @ rot_x(tx)  # eq. 1-3: R_y(theta_y) R_x(theta_x)
        # A sequential scan: under `jacfwd` it is cheaper than `associative_scan`.
        rods = jax.lax.scan(lambda r, q: (r @ q, r @ q), jnp.eye(3, dtype=v.dtype), local)[1]
        eye = jnp.eye(3, dtype=v.dtype)
        prev = jnp.concatenate([eye[None], rods[:-1]], 0)
        axis = rods[:, :, 2]
        base = jnp.zeros(3, v.dtype).at[2].set(self.base_offset)
        steps = self.segment_length * axis[:-1]
        joints = base + jnp.concatenate([jnp.zeros((1, 3), v.dtype), jnp.cumsum(steps, 0)], 0)
        centres = joints + slides[:, None] * axis  # eq. 4
        frames = rods @ rot_z(twists)
        centres = jnp.concatenate([jnp.zeros((1, 3), v.dtype), centres], 0)
        frames = jnp.concatenate([eye[None], frames], 0)
        local_eyelets = self.eyelet_radius * jnp.stack(
            [jnp.cos(WIRE_ANGLES), jnp.sin(WIRE_ANGLES), jnp.zeros(8)], -1
        ).astype(v.dtype)
        eyelets = centres[:, None, :] + jnp.einsum("dab,wb->dwa", frames, local_eyelets)  # eq. 6
        chords = eyelets[1:] - eyelets[:-1]
        return _State(rods, prev, joints, centres, frames, eyelets, chords, slides, twists, ty)

    # ---- physics --------------------------------------------------------------------

    def _straight_wire_lengths(self, dtype):
        """Wire paths of the straight robot [m]: the span from the base disc to the
        disc where each wire ends (sliding does not change it while straight)."""
        n, m = self.num_units, self.num_proximal
        tip = self.base_offset + (n - 1) * self.segment_length + self.tip_offset
        boundary = self.base_offset + (m - 1) * self.segment_length + self.reference_slide
        return jnp.where(jnp.arange(8) < 4, tip, boundary).astype(dtype)

    def _wire_forces(self, st: _State, phi):
        present = jnp.asarray(self._wire_present)
        lengths = jnp.linalg.norm(st.chords, axis=-1)  # (n, 8)
        paths = jnp.sum(jnp.where(present, lengths, 0.0), 0)
        pull = self.lead * phi / (2 * jnp.pi)  # lead screw: wire pulled per motor angle
        take_up = WIRE_SIGN * pull[WIRE_MOTOR] + paths - self._straight_wire_lengths(st.chords.dtype)
        compression = self.pretension_compression + 0.5 * take_up  # eq. 14 / 2
        tension = 0.5 * self.pretension_stiffness * compression  # eq. 13
        return tension, compression, paths, lengths

    def _gap_tensions(self, st: _State, phi, tension, lengths):
        """(n, 8) tension [N] of wire w in gap j (0 where it does not run): `tension`
        throughout for frictionless eyelets, the capstan law with `capstan=True` (each
        wire slides the way its motor drives it, see `TakoBot`)."""
        present = jnp.asarray(self._wire_present)
        if not self.capstan:  # static: the frictionless program is unchanged
            return jnp.where(present, tension[None, :], 0.0)
        units = st.chords / lengths[..., None]
        drive = jnp.where(self.motor_direction != 0, jnp.sign(self.motor_direction), jnp.sign(phi))
        slip = WIRE_SIGN * drive[WIRE_MOTOR]
        gap = capstan_tensions(tension, wrap_angles(units), slip, self.eyelet_friction)
        return jnp.where(present, gap, 0.0)

    def _spring_lengths(self, lengths):
        """(n, 4) spring lengths from the (n, 8) chord lengths: the proximal wires'
        eyelets in the proximal section, the distal wires' in the distal one (static
        slices, no gather)."""
        proximal = (np.arange(1, self.num_units + 1) <= self.num_proximal)[:, None]
        return jnp.where(proximal, lengths[:, 4:], lengths[:, :4])

    def energy(self, v: Float[Array, " v"], phi: Float[Array, "4"]) -> Float[Array, ""]:
        """Potential energy [J]: springs, pretension springs, gravity. Its gradient with
        respect to the unknowns is `-residual * k L^2` (see the module docstring) for
        `balance="consistent"` without eyelet friction; neither the `"seed"` residual nor
        one with `capstan=True` (friction is not conservative) is its gradient."""
        st = self._state(v)
        g = self._spring_lengths(jnp.linalg.norm(st.chords, axis=-1))
        e_spring = 0.5 * self.spring_stiffness * jnp.sum((self.spring_free_length - g) ** 2)
        _, compression, _, _ = self._wire_forces(st, phi)
        e_wire = 0.5 * self.pretension_stiffness * jnp.sum(compression**2)
        mids = st.joints + 0.5 * self.segment_length * st.rods[:, :, 2]
        height = -(
            self.disc_mass * jnp.sum(st.centres[1:] @ self.gravity)
            + self.rod_mass * jnp.sum(mids @ self.gravity)
            + self.payload * (st.centres[-1] @ self.gravity)
        )
        e_twist = 0.5 * self.twist_stiffness * jnp.sum(jnp.diff(st.twists, prepend=0.0) ** 2)
        return e_spring + e_wire + height + e_twist

    def _loads(self, st: _State, phi):
        """Per disc 0..n: net force, moment about the origin and about its centre."""
        n = self.num_units
        dtype = st.chords.dtype
        tension, _, _, lengths = self._wire_forces(st, phi)
        t = st.chords / lengths[..., None]
        # Wire w pulls eyelet (k, w) towards both neighbours: f (t_{k+1} - t_k); where it
        # ends only the incoming strand pulls (eq. 8); the base disc's load is not used.
        # Springs (eq. 10) push the two discs of their gap apart along the chord.
        push = jnp.where(self._spring_mask, self.spring_stiffness * (self.spring_free_length - lengths), 0.0)
        # Per gap: the pull on its lower eyelet (the upper one gets the opposite).
        pull = (self._gap_tensions(st, phi, tension, lengths) - push)[..., None] * t
        zero = jnp.zeros((1, 8, 3), dtype)
        eyelet_force = jnp.concatenate([pull, zero], 0) - jnp.concatenate([zero, pull], 0)
        weight = self.disc_mass * self.gravity
        weights = jnp.broadcast_to(weight, (n + 1, 3)).at[-1].add(self.payload * self.gravity)
        force = eyelet_force.sum(1) + weights
        arm = st.eyelets - st.centres[:, None]
        own = jnp.cross(arm, eyelet_force).sum(1)  # about the disc centre
        moment = own + jnp.cross(st.centres, force)  # about the origin
        return force, moment, own

    def _generalised_forces(self, v, phi):
        """`-dV/dq` by hand (eqs. 8-11): joint moments on their axes, disc twist
        torques, disc slide forces; units N m, N m, N."""
        st = self._state(v)
        force, moment, own = self._loads(st, phi)
        force, moment, own = force[1:], moment[1:], own[1:]
        mids = st.joints + 0.5 * self.segment_length * st.rods[:, :, 2]
        w_rod = jnp.broadcast_to(self.rod_mass * self.gravity, mids.shape)
        f_tot = force + w_rod
        m_tot = moment + jnp.cross(mids, w_rod)
        # Reverse cumulative sums: the loads of everything distal to joint i.
        # (as a product with the upper-triangular ones matrix: BLAS, fast under jacfwd).
        upper = jnp.asarray(np.triu(np.ones((self.num_units, self.num_units))), v.dtype)
        f_dist = upper @ f_tot
        m_dist = upper @ m_tot
        m_joint = m_dist - jnp.cross(st.joints, f_dist)
        q_x, q_y, q_twist = self._on_joint_axes(st, m_joint, own)
        q_slide = jnp.sum(force * st.rods[:, :, 2], -1)
        return q_x, q_y, q_twist, q_slide

    def _on_joint_axes(self, st: _State, moment, twist_moment):
        """`moment` (n, 3) on each universal joint's two axes, `R_{i-1} R_y e_x` and
        `R_{i-1} e_y`, and `twist_moment` on each rod axis with the twist springs between
        neighbouring discs (base disc: `psi_0 = 0`)."""
        axis_y = st.prev[:, :, 1]
        axis_x = (st.prev @ rot_y(st.theta_y))[:, :, 0]
        rel = jnp.diff(st.twists, prepend=0.0)
        q_twist = (
            jnp.sum(twist_moment * st.rods[:, :, 2], -1)
            - self.twist_stiffness * rel
            + self.twist_stiffness * jnp.append(rel[1:], 0.0)
        )
        return jnp.sum(moment * axis_x, -1), jnp.sum(moment * axis_y, -1), q_twist

    @property
    def _wire_end(self) -> np.ndarray:
        """(n, 8): whether wire w ends at disc i (i = 1..n): the distal wires at the tip
        disc, the proximal ones at the boundary disc m."""
        i = np.arange(1, self.num_units + 1)[:, None]
        distal = np.arange(8)[None, :] < 4
        return np.where(distal, i == self.num_units, i == self.num_proximal)

    def _seed_generalised_forces(self, v, phi):
        """The seed's eqs. 8, 9, 11, 12 as printed (`balance="seed"`; see the module
        docstring): per joint the moment about `u_i` of the spring forces on disc `i`
        alone, of the tension of the wires that end on disc `i`, and of the seed's
        gravity terms; per sliding disc eq. 11. Same units and signs as
        `_generalised_forces`."""
        n = self.num_units
        st = self._state(v)
        tension, _, _, lengths = self._wire_forces(st, phi)
        t = st.chords / lengths[..., None]  # (n, 8, 3): gap j, unit chord disc j-1 -> j
        push = jnp.where(self._spring_mask, self.spring_stiffness * (self.spring_free_length - lengths), 0.0)
        # Springs on disc i: S_i t_i (gap i, below) - S_{i+1} t_{i+1} (gap i + 1, above).
        below = push[..., None] * t
        above = jnp.concatenate([below[1:], jnp.zeros((1, 8, 3), v.dtype)], 0)
        # Wires only where they end (eqs. 8, 12): -f t_i.
        ends = jnp.where(jnp.asarray(self._wire_end), tension[None, :], 0.0)
        load = below - above - ends[..., None] * t  # (n, 8, 3) on the eyelets of disc i
        arm = st.eyelets[1:] - st.joints[:, None]
        m_load = jnp.cross(arm, load).sum(1)
        # Gravity (eqs. 8, 9, 12): the payload at p_n and m_p = disc + rod at p_k for
        # k = i + 1..n - 1 (as printed: neither disc i nor the tip unit).
        m_p = self.disc_mass + self.rod_mass
        beyond = np.triu(np.ones((n, n)), 1)
        beyond[:, -1] = 0.0
        count = jnp.asarray(beyond.sum(1), v.dtype)
        centres = st.centres[1:]
        lever = self.payload * (centres[-1] - st.joints) + m_p * (
            jnp.asarray(beyond, v.dtype) @ centres - count[:, None] * st.joints
        )
        moment = m_load + jnp.cross(lever, jnp.broadcast_to(self.gravity, lever.shape))
        q_x, q_y, q_twist = self._on_joint_axes(st, moment, moment)
        # Eq. 11: the spring (and ending-wire) forces on disc i plus (n - i) m_p g along
        # its rod.
        units_beyond = jnp.asarray(n - np.arange(1, n + 1), v.dtype)
        f_slide = load.sum(1) + units_beyond[:, None] * m_p * self.gravity
        q_slide = jnp.sum(f_slide * st.rods[:, :, 2], -1)
        return q_x, q_y, q_twist, q_slide

    def residual(self, v, phi):
        if self.balance == "seed":  # static: the default's program is unchanged
            q_x, q_y, q_twist, q_slide = self._seed_generalised_forces(v, phi)
        else:
            q_x, q_y, q_twist, q_slide = self._generalised_forces(v, phi)
        fs = self._force_scale()
        ms = fs * self.segment_length
        et = jnp.asarray(self._selection(self._twist_free), v.dtype)
        es = jnp.asarray(self._selection(self._slide_free), v.dtype)
        parts = [q_x / ms, q_y / ms, (q_twist @ et) / ms, (q_slide @ es) / fs]
        return jnp.concatenate(parts)

    def residual_jacobian(self, v, phi):
        """`d residual / d v`, `(v, v)`, assembled from the energy's structure (local
        6 x 6 blocks per gap, a rank-8 wire term and the gravity term; see
        `_takobot_jacobian.py`) instead of forward mode: the shared solve's Newton
        iteration and implicit differentiation use it."""
        if self.balance == "seed" or self.capstan:
            # Not an energy gradient: no structure to assemble; forward mode.
            return jax.jacfwd(self.residual)(v, phi)
        return _structured_jacobian(self, v, phi)

    def initial_guess(self, phi):
        """The straight robot with every disc at `reference_slide`."""
        return jnp.zeros(self.num_unknowns, jnp.result_type(phi, float))

    def check_actuation(self, phi):
        if jnp.shape(phi) != (4,):
            raise ValueError(
                f"TakoBot takes the motor angles of motors a, b, c, d as a (4,) array [rad], "
                f"got shape {jnp.shape(phi)}."
            )
        return phi

    def outputs(self, v, phi) -> TakoBotOutputs:
        st = self._state(v)
        tension, _, paths, lengths = self._wire_forces(st, phi)
        sg = self._spring_lengths(lengths)
        spring = self.spring_stiffness * (self.spring_free_length - sg)
        torque = jnp.zeros(4, v.dtype).at[WIRE_MOTOR].add(WIRE_SIGN * tension) * self.lead / (2 * jnp.pi)
        free = jnp.asarray(self._slide_free)
        past = jnp.any(free & ((st.slides < self.slide_min) | (st.slides > self.slide_max)))
        status = (
            STATUS_WIRE_SLACK * jnp.any(tension < 0)
            + STATUS_SPRING_SOLID * jnp.any(sg < self.spring_solid_length)
            + STATUS_DISC_PAST_ROD_END * past
        ).astype(jnp.int32)
        frames = jnp.zeros((self.num_units + 1, 4, 4), v.dtype)
        frames = frames.at[:, :3, :3].set(st.frames).at[:, :3, 3].set(st.centres).at[:, 3, 3].set(1.0)
        return TakoBotOutputs(
            tip_position=st.centres[-1],
            tip_rotation=st.frames[-1],
            disc_frames=frames,
            joint_positions=st.joints,
            slides=st.slides,
            twists=st.twists,
            wire_tensions=tension,
            gap_tensions=self._gap_tensions(st, phi, tension, lengths),
            wire_lengths=paths,
            spring_forces=spring,
            spring_lengths=sg,
            motor_torques=torque,
            status=status,
            coordinates=v,
        )

    def hessian(self, v, phi) -> Float[Array, "v v"]:
        """Hessian of the energy in the (dimensionless) unknowns, divided by `k L^2`.

        Only for `balance="consistent"`: a `"seed"` residual is not the energy's
        gradient, so its solutions are not stationary points of the energy and the
        energy Hessian says nothing about them (raises `ValueError`)."""
        if self.capstan:
            raise ValueError(
                "hessian/stability need capstan=False: friction at the eyelets is not "
                "conservative, so the equilibria are not stationary points of the potential "
                "energy; use model.residual_jacobian(v, phi) for the linearisation."
            )
        if self.balance != "consistent":
            raise ValueError(
                f"hessian/stability need balance='consistent': the {self.balance!r} residual "
                f"is not the gradient of the potential energy, so its equilibria are not "
                f"stationary points of it and have no energy Hessian to judge stability by; "
                f"use model.residual_jacobian(v, phi) for its (non-symmetric) linearisation."
            )
        return jax.hessian(self.energy)(v, phi) / (self._force_scale() * self.segment_length)


@eqx.filter_jit
def stability(model: TakoBot, v: Float[Array, " v"], phi: Float[Array, "4"]) -> Float[Array, ""]:
    """Smallest eigenvalue of `model.hessian(v, phi)`: > 0 for a stable equilibrium
    (a strict local minimum of the potential energy), < 0 for an unstable one.
    Dimensionless (energy / (k L^2) per unit of the dimensionless unknowns).
    Raises `ValueError` for `balance="seed"` (see `TakoBot.hessian`)."""
    return jnp.linalg.eigvalsh(model.hessian(v, phi))[0]
