"""NumPy/SciPy model of the robot of seed 001 (`jaxcontinuum.presets.dong2025`), written the
way the seed's MATLAB code works (section 3.5): an adaptive Runge-Kutta integration
(`solve_ivp` RK45, the seed's ode45) of the Rucker-Webster rod inside a shooting method, the
base strains found by Levenberg-Marquardt with a finite-difference Jacobian
(`least_squares(method="lm")`, the seed's fsolve/LM), disk weights *averaged* over each
flexible segment (eq. 24: the seed's choice, since ode45 could not integrate the discrete
disk loads).

It reuses only the rod vector field of `scipy_baseline.py`; the multi-segment shooting with
the rigid connection segment, the guide-tube capstan law, the shafts' kinks where they pass
the rigid segment, and the wrist's weight (its centre of mass from eq. 5 written out) are
written here, sharing no code with `jaxcontinuum`, so that agreement between the two is a
check of both.

Robot description: the same numbers as the preset (imported as plain constants).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scipy_baseline as sb  # noqa: E402

E3 = np.array([0.0, 0.0, 1.0])


class DongBaseline:
    """The dong2025 robot with averaged disk gravity, as plain NumPy.

    **Arguments:** the physical numbers, all SI (defaults: the preset's).
    """

    def __init__(
        self,
        *,
        seg_length,
        conn_length,
        youngs,
        poisson,
        radius,
        offsets,
        rod_line_density,
        shaft_line_density,
        disk_mass,
        disks_per_segment,
        static_friction,
        friction_coefficient,
        wrap_angle,
        wrist_mass,
        a0,
        a1,
        a2,
        gravity,
        shaft_youngs=0.0,
        shaft_poisson=0.32,
        shaft_radius=0.5e-3,
    ):
        self.seg_length, self.conn_length = seg_length, conn_length
        self.spec = sb.RodSpec(
            lengths=[seg_length, seg_length],
            youngs_modulus=youngs,
            poisson=poisson,
            radius=radius,
            offsets=np.asarray(offsets),
            termination=[1, 1, 1, 0, 0, 0],
            gravity=np.asarray(gravity),
        )
        self.gravity = np.asarray(gravity, float)
        self.disk_mass = disk_mass
        # Line weight of each flexible segment: spine + its shafts + its disks, averaged.
        self.line_mass = [
            rod_line_density + 6 * shaft_line_density + disks_per_segment * disk_mass / seg_length,
            rod_line_density + 3 * shaft_line_density + disks_per_segment * disk_mass / seg_length,
        ]
        self.conn_mass = 5 * disk_mass
        # Stiffness per flexible segment: spine plus the shafts present (6, then 3) as
        # parallel beams bending about their own axes (shaft_youngs = 0: bare spine).
        area, inertia = np.pi * radius**2, np.pi * radius**4 / 4
        ratio = (shaft_radius / radius) ** 4
        self.stiff = []
        for n in (6, 3):
            E = youngs + n * shaft_youngs * ratio
            G = youngs / (2 * (1 + poisson)) + n * shaft_youngs / (2 * (1 + shaft_poisson)) * ratio
            self.stiff.append(
                (np.array([G * area, G * area, E * area]), np.array([E * inertia, E * inertia, 2 * G * inertia]))
            )
        self.f_s, self.mu, self.phi = map(np.asarray, (static_friction, friction_coefficient, wrap_angle))
        self.wrist_mass, self.a = wrist_mass, (a0, a1, a2)

    @classmethod
    def from_preset_constants(cls, **overrides):
        from jaxcontinuum.presets import _dong2025 as d

        seg = 0.5 * (d.TOTAL_LENGTH - 10e-3)
        ang = np.deg2rad(d.SHAFT_ANGLES_DEG)
        offsets = np.stack([5e-3 * np.cos(ang), 5e-3 * np.sin(ang), np.zeros(6)], -1)
        area = np.pi * d.ROD_RADIUS**2
        kw = dict(
            seg_length=seg,
            conn_length=10e-3,
            youngs=d.ROD_E,
            poisson=d.ROD_NU,
            radius=d.ROD_RADIUS,
            offsets=offsets,
            rod_line_density=d.ROD_LINE_WEIGHT / d.GRAVITY,
            shaft_line_density=d.SHAFT_DENSITY * np.pi * d.SHAFT_RADIUS**2,
            disk_mass=d.DISK_LINE_WEIGHT * 1e-3 / d.GRAVITY,
            disks_per_segment=5,
            static_friction=d.STATIC_FRICTION,
            friction_coefficient=d.FRICTION_COEFFICIENT,
            wrap_angle=np.deg2rad(d.BEND_ANGLES_DEG),
            wrist_mass=5e-3,
            a0=13.63e-3,
            a1=14.7e-3,
            a2=7.36e-3,
            gravity=np.array([0.0, -d.GRAVITY, 0.0]),
            shaft_youngs=d.SHAFT_E,
            shaft_poisson=d.SHAFT_NU,
            shaft_radius=d.SHAFT_RADIUS,
        )
        del area
        kw.update(overrides)
        return cls(**kw)

    def tensions(self, shaft_forces):
        """Pulling capstan law, eq. 30: `max(0, (F - f_s) e^{-mu phi})`."""
        return np.maximum(np.asarray(shaft_forces, float) - self.f_s, 0.0) * np.exp(-self.mu * self.phi)

    def tip_body(self, tip_mass, pitch):
        """Mass [kg] and centre of mass in the flexible tip frame [m]: the wrist at DH
        frame 14, the payload at frame 15 (eq. 5, translation column)."""
        a0, a1, a2 = self.a
        s1, c1 = np.sin(pitch), np.cos(pitch)
        c14 = np.array([0.0, -s1 * a1, a2 + a1 * c1])
        c15 = np.array([0.0, -s1 * (a0 + a1), a2 + (a0 + a1) * c1])
        m = self.wrist_mass + tip_mass
        return m, (self.wrist_mass * c14 + tip_mass * c15) / m if m > 0 else c14

    def _tangents(self, model, R, v, u, idx):
        r = model.offsets[idx]
        q = v + np.cross(u, r)
        t = q @ R.T
        return t / np.linalg.norm(t, axis=1, keepdims=True)

    def _set_segment(self, model, j):
        model.kse, model.kbt = self.stiff[j]
        model.Kse, model.Kbt = np.diag(model.kse), np.diag(model.kbt)
        model.f_ext = self.line_mass[j] * self.gravity

    def shoot(self, x, model, tip, method="RK45", rtol=1e-6, atol=1e-9, dense=False):
        """Integrate from the base wrench `x = (n(0), m(0))` [N, N m]; returns the tip
        residual wrench [N, N m], the tip state and (if `dense`) the disk positions."""
        mass, com = tip
        g = self.gravity
        kse0, kbt0 = self.stiff[0]
        y = np.concatenate([np.zeros(3), np.eye(3).ravel(), x[:3] / kse0 + E3, x[3:] / kbt0])
        nodes = [y[:3]]
        ends = [np.array([3, 4, 5]), np.array([0, 1, 2])]
        active = [np.arange(6), np.array([0, 1, 2])]
        for j in range(2):
            self._set_segment(model, j)
            t_eval = np.linspace(0.0, self.seg_length, 6) if dense else None
            sol = solve_ivp(
                model.rhs,
                (0.0, self.seg_length),
                y,
                method=method,
                rtol=rtol,
                atol=atol,
                t_eval=t_eval,
                args=(active[j],),
            )
            if sol.status != 0:
                raise RuntimeError(sol.message)
            y = sol.y[:, -1].copy()
            if dense:
                nodes.extend(sol.y[:3, 1:].T)
            p, R, v, u = y[:3], y[3:12].reshape(3, 3), y[12:15], y[15:18]
            n_m = R @ (model.kse * (v - E3))
            m_m = R @ (model.kbt * u)
            tau = model.tau
            # Point forces (position relative to p, force), world frame.
            pts = []
            t_end = self._tangents(model, R, v, u, ends[j])
            for k, i in enumerate(ends[j]):
                pts.append((R @ model.offsets[i], -tau[i] * t_end[k]))
            if j == 1:  # the tip: the wrist and payload
                pts.append((R @ com, mass * g))
                force = sum(f for _, f in pts)
                moment = sum(np.cross(xk, f) for xk, f in pts)
                res = np.concatenate([n_m - force, m_m - moment])
                return res, y, (np.array(nodes) if dense else None)
            # The rigid connection segment: its weight, and shafts 1-3 running straight
            # through it, kinking at both ends; the kink at its far end depends on the
            # strains after it (fixed-point sweeps; each contracts by ~0.1).
            e = R @ E3
            dp = self.conn_length * e
            pts.append((0.5 * dp, self.conn_mass * g))
            through = active[1]
            t_in = self._tangents(model, R, v, u, through)
            for k, i in enumerate(through):
                pts.append((R @ model.offsets[i], tau[i] * (e - t_in[k])))
            force0 = sum(f for _, f in pts)
            moment0 = sum(np.cross(xk, f) for xk, f in pts)
            t_out = t_in
            for _ in range(12):
                f_b = tau[through][:, None] * (t_out - e)
                x_b = dp + (R @ model.offsets[through].T).T
                n_p = n_m - force0 - f_b.sum(0)
                m_p = m_m - moment0 - np.cross(x_b, f_b).sum(0) - np.cross(dp, n_p)
                v_p = R.T @ n_p / self.stiff[1][0] + E3
                u_p = R.T @ m_p / self.stiff[1][1]
                t_out = self._tangents(model, R, v_p, u_p, through)
            y = np.concatenate([p + dp, R.ravel(), v_p, u_p])
            if dense:
                nodes.append(y[:3].copy())
        raise AssertionError("unreachable")

    def solve(self, shaft_forces, tip_mass=0.0, pitch=0.0, guess=None, method="RK45", rtol=1e-6, atol=1e-9, tol=1e-8):
        """The equilibrium for motor-side `shaft_forces` [N], a payload [kg] and the wrist
        pitch [rad]. Returns a dict with the flexible tip `tip_position`, `positions` (base,
        disks, connection end), `success` and `nfev`."""
        model = sb._Model(self.spec, self.tensions(shaft_forces))
        tip = self.tip_body(tip_mass, pitch)
        # Unknowns: the base wrench (the seed's n(0), m(0), starting from zero, 3.5).
        x0 = np.zeros(6) if guess is None else np.asarray(guess, float)
        count = [0]

        def fun(x):
            count[0] += 1
            return self.shoot(x, model, tip, method, rtol, atol)[0]

        ls = least_squares(fun, x0, method="lm", xtol=tol, ftol=tol, gtol=tol, x_scale="jac")
        res, y, nodes = self.shoot(ls.x, model, tip, method, rtol, atol, dense=True)
        return {
            "tip_position": y[:3].copy(),
            "positions": nodes,
            "base_wrench": ls.x.copy(),
            "residual_norm": float(np.linalg.norm(res)),
            "success": bool(np.linalg.norm(res) < 1e-6),
            "nfev": count[0],
        }
