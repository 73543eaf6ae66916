"""Independent NumPy/SciPy reference for the Rucker & Webster (2011) tendon model.

This module deliberately mirrors how the continuum-robot community's MATLAB
codes solve the Cosserat-rod tendon model: an adaptive explicit Runge-Kutta
integrator (``scipy.integrate.solve_ivp``) inside a shooting method driven by
Levenberg-Marquardt with a finite-difference Jacobian
(``scipy.optimize.least_squares(method='lm')``).  It has two jobs:

1. performance baseline for the JAX implementation (``reference=False``:
   RK45, moderate tolerances, default least-squares tolerances);
2. independent accuracy reference for tests (``reference=True``: DOP853 with
   rtol=1e-10 / atol=1e-12 and xtol=ftol=gtol=1e-12).

It shares no code with ``jaxcontinuum`` on purpose, so agreement between the
two is evidence that both are right.

Conventions (SI units, base frame: origin at the base, z along the undeformed
backbone).  State ``y = (p, R row-major, v, u)`` (18 values); body-frame strains
``v`` (shear/extension, v* = e3) and ``u`` (curvature/twist, u* = 0).  Internal
force/moment (exerted by the distal on the proximal part, global frame):
``n = R Kse (v - e3)``, ``m = R Kbt u``.  Tendons are routed straight and
parallel to the backbone (r' = r'' = 0), so only the "A, B, G, H, a, b" terms
of Rucker & Webster, IEEE T-RO 27(6), 2011, Eqs. (14)-(17) survive.

Like SvenLilge/tdcr-modeling, the point force of a tendon that *passes
through* a segment boundary where v, u jump (its tangent kinks there) is
ignored; global base equilibrium is therefore off by that kink force
(~2e-4 N for rao2021 with ~4 N of tension), exact when no such tendon is loaded.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

E3 = np.array([0.0, 0.0, 1.0])
DISKS_PER_SEGMENT = 10  # positions are reported every L_j / 10 (the disks)


def hat(w):
    """Skew-symmetric matrix with hat(w) @ x == cross(w, x)."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


@dataclass(kw_only=True)
class RodSpec:
    """Geometry/material of a tendon-driven robot (construct with keywords).

    ``offsets[i]`` is the body-frame offset of tendon i (z = 0); tendon i acts
    on segments ``0..termination[i]`` and is anchored at the end of segment
    ``termination[i]``.  ``gravity`` is the base-frame gravity vector (m/s^2);
    it loads the backbone through ``density`` and the tip through ``tip_mass``.
    """

    lengths: list
    youngs_modulus: float
    poisson: float = 0.3
    radius: float
    offsets: np.ndarray
    termination: list
    gravity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    density: float = 0.0
    tip_mass: float = 0.0


def rao2021_spec():
    """Reference robot of SvenLilge/tdcr-modeling (c++/main.cpp, Rao et al. 2021).

    Two 0.2 m segments, E = 54 GPa, nu = 0.3 (G = E / 2.6), backbone radius
    0.7 mm, 10 mm pitch radius; tendons 1/4 at 90 deg, 2/5 at -30 deg, 3/6 at
    210 deg; tendons 1-3 end at segment 0, 4-6 at the tip; no gravity.
    """
    r = 10e-3
    angles = np.deg2rad([90.0, -30.0, 210.0])
    ring = np.stack([r * np.cos(angles), r * np.sin(angles), np.zeros(3)], axis=1)
    ring[np.abs(ring) < 1e-15] = 0.0  # exact (0, r, 0) for the 90-degree tendon
    return RodSpec(
        lengths=[0.2, 0.2],
        youngs_modulus=54e9,
        poisson=0.3,
        radius=0.7e-3,
        offsets=np.vstack([ring, ring]),
        termination=[0, 0, 0, 1, 1, 1],
        gravity=np.zeros(3),
    )


class _Model:
    """Quantities derived once per solve (stiffnesses, per-segment tendon sets)."""

    def __init__(self, spec, tensions):
        E, rad = float(spec.youngs_modulus), float(spec.radius)
        G = E / (2.0 * (1.0 + spec.poisson))
        area, inertia = np.pi * rad**2, np.pi * rad**4 / 4.0
        self.kse = np.array([G * area, G * area, E * area])  # diagonal of Kse
        self.kbt = np.array([E * inertia, E * inertia, 2.0 * G * inertia])
        self.Kse, self.Kbt = np.diag(self.kse), np.diag(self.kbt)
        self.gravity = np.asarray(spec.gravity, float).reshape(3)
        self.f_ext = spec.density * area * self.gravity  # rod weight per length
        self.offsets = np.asarray(spec.offsets, float).reshape(-1, 3)
        self.tau = np.asarray(tensions, float).reshape(-1)
        term = np.asarray(spec.termination, int).reshape(-1)
        if not (len(self.tau) == len(self.offsets) == len(term)):
            raise ValueError("tensions, offsets and termination must have equal length")
        self.bounds = np.concatenate([[0.0], np.cumsum(spec.lengths)])
        self.nseg = len(spec.lengths)
        # Tendon i acts in segment j iff term_i >= j; it ends at segment term_i.
        self.active = [np.flatnonzero(term >= j) for j in range(self.nseg)]
        self.ending = [np.flatnonzero(term == j) for j in range(self.nseg)]
        self.rhat = np.array([hat(r) for r in self.offsets]).reshape(-1, 3, 3)

    def rhs(self, s, y, idx):
        """Rucker-Webster ODE for the tendons ``idx`` active in this segment."""
        R = y[3:12].reshape(3, 3)
        v, u = y[12:15], y[15:18]
        U = hat(u)  # cross products via hat(): np.cross costs ~10 us per call
        nb = self.kse * (v - E3)  # body-frame internal force Kse (v - v*)
        mb = self.kbt * u  # body-frame internal moment Kbt u
        c = -U @ mb - hat(v) @ nb  # (l_ext = 0)
        d = -U @ nb - R.T @ self.f_ext
        M = np.zeros((6, 6))
        M[:3, :3], M[3:, 3:] = self.Kse, self.Kbt
        if idx.size:
            tau, rh = self.tau[idx], self.rhat[idx]
            q = v - rh @ u  # q_i = v + u x r_i (body frame)
            nq2 = np.einsum("ki,ki->k", q, q)
            # hat(q)^2 = q q^T - |q|^2 I, so A_i = -tau_i hat(q_i)^2 / |q_i|^3 is
            # tau_i/|q_i| times the projector orthogonal to the tendon.
            Ai = -(tau / nq2**1.5)[:, None, None] * (q[:, :, None] * q[:, None, :] - nq2[:, None, None] * np.eye(3))
            Bi = rh @ Ai  # B_i = hat(r_i) A_i
            ai = np.einsum("kij,kj->ki", Ai, q @ U.T)  # A_i (u x q_i)
            B = Bi.sum(0)
            M[:3, :3] += Ai.sum(0)
            M[:3, 3:] += B.T  # G_i = -A_i hat(r_i) = B_i^T
            M[3:, :3] += B
            M[3:, 3:] -= (Bi @ rh).sum(0)  # H_i = -hat(r_i) A_i hat(r_i)
            d -= ai.sum(0)
            c -= np.einsum("kij,kj->i", rh, ai)  # b_i = r_i x a_i
        vu_s = np.linalg.solve(M, np.concatenate([d, c]))
        dy = np.empty(18)
        dy[:3] = R @ v
        dy[3:12] = (R @ U).ravel()
        dy[12:] = vu_s
        return dy

    def point_loads(self, y, idx):
        """Sum of anchor forces/moments (global) of tendons ``idx`` at state y."""
        R, v, u = y[3:12].reshape(3, 3), y[12:15], y[15:18]
        if idx.size == 0:
            return np.zeros(3), np.zeros(3)
        r = self.offsets[idx]
        q = v + np.cross(u, r)
        F = -(self.tau[idx] / np.linalg.norm(q, axis=1))[:, None] * (q @ R.T)
        L = np.cross(r @ R.T, F)
        return F.sum(0), L.sum(0)

    def shoot(self, x, method, rtol, atol, dense=False):
        """Integrate base -> tip from base strains x; return tip wrench residual."""
        y = np.concatenate([np.zeros(3), np.eye(3).ravel(), x[:3], x[3:]])
        nodes = [y[:3]]
        for j in range(self.nseg):
            s0, s1 = self.bounds[j], self.bounds[j + 1]
            t_eval = np.linspace(s0, s1, DISKS_PER_SEGMENT + 1) if dense else None
            sol = solve_ivp(
                self.rhs, (s0, s1), y, method=method, rtol=rtol, atol=atol, t_eval=t_eval, args=(self.active[j],)
            )
            if sol.status != 0:
                raise RuntimeError(f"integration failed in segment {j}: {sol.message}")
            y = sol.y[:, -1].copy()
            if dense:
                nodes.extend(sol.y[:3, 1:].T)
            # Anchors at the end of segment j: n+ = n- - sum F, m+ = m- - sum L.
            F, L = self.point_loads(y, self.ending[j])
            R = y[3:12].reshape(3, 3)
            y[12:15] -= (R.T @ F) / self.kse
            y[15:18] -= (R.T @ L) / self.kbt
        R, v, u = y[3:12].reshape(3, 3), y[12:15], y[15:18]
        # After the tip anchors were applied, n(L+) and m(L+) must equal the tip load.
        residual = np.concatenate([R @ (self.kse * (v - E3)) - self.f_tip, R @ (self.kbt * u) - self.l_tip])
        return residual, y, (np.array(nodes) if dense else None)


def solve(spec, tensions, tip_force=None, tip_moment=None, guess=None, reference=False, *, rtol=None, atol=None):
    """Solve the static shooting problem for tendon ``tensions`` (N, >= 0).

    ``tip_force``/``tip_moment`` are base-frame external tip loads; the tip
    point mass adds ``tip_mass * gravity``.  ``guess`` is the 6-vector (v(0),
    u(0)); default is the straight rod (0, 0, 1, 0, 0, 0).  ``reference=True``
    selects DOP853 and tight tolerances (test oracle); otherwise RK45 with
    rtol=1e-6, atol=1e-9 (benchmark baseline).  ``rtol``/``atol`` override.
    Returns a dict (see keys below); ``success`` means |residual| < 1e-6 (SI).
    """
    model = _Model(spec, tensions)
    if np.any(model.tau < 0):
        raise ValueError("tendon tensions must be non-negative")
    f_tip = np.zeros(3) if tip_force is None else np.asarray(tip_force, float)
    model.f_tip = f_tip + spec.tip_mass * model.gravity
    model.l_tip = np.zeros(3) if tip_moment is None else np.asarray(tip_moment, float)
    if reference:
        method, rt, at, tol = "DOP853", 1e-10, 1e-12, 1e-12
    else:
        method, rt, at, tol = "RK45", 1e-6, 1e-9, 1e-8  # 1e-8: scipy's defaults
    rt, at = rtol or rt, atol or at
    x0 = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]) if guess is None else np.asarray(guess, float).reshape(6)
    counter = [0]

    def fun(x):
        counter[0] += 1
        return model.shoot(x, method, rt, at)[0]

    # MINPACK LM with forward-difference Jacobian, as in fsolve/lsqnonlin codes.
    ls = least_squares(fun, x0, method="lm", xtol=tol, ftol=tol, gtol=tol)
    residual, y, nodes = model.shoot(ls.x, method, rt, at, dense=True)
    rnorm = float(np.linalg.norm(residual))
    return {
        "tip_position": y[:3].copy(),
        "tip_rotation": y[3:12].reshape(3, 3).copy(),
        "base_strains": ls.x.copy(),
        "base_force": model.kse * (ls.x[:3] - E3),  # n(0) (R(0) = I)
        "base_moment": model.kbt * ls.x[3:],  # m(0)
        "residual": residual,
        "residual_norm": rnorm,
        "success": bool(rnorm < 1e-6),
        "nfev": counter[0],  # shooting integrations, FD-Jacobian ones included
        "positions": nodes,
        "message": ls.message,
    }


if __name__ == "__main__":
    spec = rao2021_spec()
    tensions = np.array([4.0, 0.0, 0.0, 0.0, 2.0, 0.0])
    for ref in (False, True):
        solve(spec, tensions, reference=ref)  # warm-up (imports, caches)
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            out = solve(spec, tensions, reference=ref)
            times.append(time.perf_counter() - t0)
        print(
            f"reference={ref}: tip = {out['tip_position']} m, "
            f"success = {out['success']}, residual = {out['residual_norm']:.2e}, "
            f"nfev = {out['nfev']}, median time = {np.median(times) * 1e3:.1f} ms"
        )
