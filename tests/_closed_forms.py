"""Closed-form / semi-analytic reference solutions for the Cosserat rod tests.

NumPy + SciPy only (no JAX), so the references are independent of the solver.

Common convention: the rod is clamped at s = 0 with its tangent along +z and
bends in the x-z plane.  ``theta(s)`` is the tangent angle measured from +z
towards +x, i.e. a rotation about +y, so ``x' = sin(theta)`` and
``z' = cos(theta)`` (per unit arc length of the inextensible centreline).
All functions return ``(lateral, axial, angle)`` of the tip as Python floats.
"""

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.special import ellipeinc, ellipkinc

__all__ = [
    "elastica_tip_force",
    "elastica_tip_force_numeric",
    "euler_bernoulli_tip_force",
    "tip_moment_arc",
    "tendon_arc",
]

_HALF_PI = 0.5 * np.pi


def elastica_tip_force(L, EI, P):
    """Large-deflection cantilever (Euler elastica) under a lateral tip dead load.

    Inextensible, unshearable planar rod, clamped along +z at s = 0, force
    ``P e_x`` applied at the free tip s = L.  Moment balance of the distal
    segment about r(s): ``EI theta'(s) = P (z(L) - z(s))``, hence

        theta'' = -lam^2 cos(theta),   lam^2 = P / EI,
        theta(0) = 0,  theta'(L) = 0.

    First integral: ``theta'^2 = 2 lam^2 (sin theta_L - sin theta)``.  With the
    substitution ``1 + sin(theta) = 2 k^2 sin^2(phi)``, ``k^2 = (1 + sin theta_L)/2``
    one finds ``theta' = 2 lam k cos(phi)`` and ``ds = dphi / (lam Delta)``,
    ``Delta = sqrt(1 - k^2 sin^2 phi)``; the clamp maps to
    ``sin(phi0) = 1 / (k sqrt 2)`` and the tip to ``phi = pi/2``.  Therefore

        lam L = K(k) - F(phi0, k)                       (fixes k, via brentq)
        x_L   = L - 2 (E(k) - E(phi0, k)) / lam         (sin theta = 1 - 2 Delta^2)
        z_L   = sqrt(2 sin theta_L) / lam = EI theta'(0) / P

    These differences cancel badly for small loads, so they are evaluated with
    Legendre's complementary-amplitude identities (DLMF 19.11): for
    ``tan(phi0) tan(psi) = 1/k'`` one has ``F(phi0) + F(psi) = K`` and
    ``E(phi0) + E(psi) = E + k^2 sin(phi0) sin(psi)``; here
    ``tan(psi) = sqrt(2 sin theta_L / (1 - sin theta_L))``, so

        lam L    = F(psi, k)
        lam x_L  = F(psi, k) - 2 E(psi, k) + 2 k^2 sin(phi0) sin(psi)

    (remaining relative round-off ~ eps / (lam L)^2).  SciPy's elliptic
    integrals take the parameter m = k^2.  theta_L is found by brentq in
    (0, pi/2), the physical (first-mode) branch.

    Returns ``(dx, dz, theta_tip)``: lateral tip deflection, axial tip
    position, tip slope angle [rad].
    """
    L, EI, P = float(L), float(EI), float(P)
    if P == 0.0:
        return 0.0, L, 0.0
    sgn, P = np.sign(P), abs(P)
    lam = np.sqrt(P / EI)

    def params(th):
        st = np.sin(th)
        one_minus_st = 2.0 * np.sin(0.25 * np.pi - 0.5 * th) ** 2  # 1 - sin(th)
        psi = np.arctan2(np.sqrt(2.0 * st), np.sqrt(one_minus_st))
        return 0.5 * (1.0 + st), psi, 1.0 / np.sqrt(1.0 + st)

    def resid(th):
        m, psi, _ = params(th)
        return ellipkinc(psi, m) - lam * L

    hi = _HALF_PI * (1.0 - 1e-15)
    th_L = brentq(resid, 0.0, hi, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=500)
    m, psi, s0 = params(th_L)
    dx = (ellipkinc(psi, m) - 2.0 * ellipeinc(psi, m) + 2.0 * m * s0 * np.sin(psi)) / lam
    dz = np.sqrt(2.0 * np.sin(th_L)) / lam
    return float(sgn * dx), float(dz), float(sgn * th_L)


def elastica_tip_force_numeric(L, EI, P, rtol=1e-13, atol=1e-15):
    """Same problem as :func:`elastica_tip_force`, by numerical shooting.

    Integrates ``theta'' = -(P/EI) cos(theta)``, ``x' = sin theta``,
    ``z' = cos theta`` *backwards* from the tip, where ``theta'(L) = 0`` is
    known, with the tip angle ``theta_L`` as the shooting unknown; brentq then
    enforces the clamp ``theta(0) = 0``.  The bracket [0, pi/2] is valid because
    theta_L = 0 gives theta(0) < 0 and theta_L = pi/2 is an equilibrium
    (theta(0) = pi/2 > 0).  The tip coordinates are the negated increments of
    x and z over the backward integration.  Independent of the elliptic
    formulas; used to cross-check them.
    """
    L, EI, P = float(L), float(EI), float(P)
    if P == 0.0:
        return 0.0, L, 0.0
    sgn, lam2 = np.sign(P), abs(P) / EI

    def rhs(s, y):
        th, w = y[0], y[1]
        return [w, -lam2 * np.cos(th), np.sin(th), np.cos(th)]

    def integrate(th_L):
        return solve_ivp(rhs, (L, 0.0), [th_L, 0.0, 0.0, 0.0], method="DOP853", rtol=rtol, atol=atol).y[:, -1]

    th_L = brentq(lambda t: integrate(t)[0], 0.0, _HALF_PI, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=500)
    y0 = integrate(th_L)
    return float(-sgn * y0[2]), float(-y0[3]), float(sgn * th_L)


def euler_bernoulli_tip_force(L, EI, P):
    """Linear (small-deflection) cantilever with tip load P.

    ``EI w'' = P (L - s)`` with ``w(0) = w'(0) = 0`` gives
    ``w(L) = P L^3 / (3 EI)`` and ``w'(L) = P L^2 / (2 EI)``.

    Returns ``(deflection, slope)``.
    """
    return float(P * L**3 / (3.0 * EI)), float(P * L**2 / (2.0 * EI))


def _arc(length, kappa, stretch=1.0):
    """Tip of a planar circular arc: reference length ``length``, curvature
    ``kappa`` per unit reference arc length, tangent stretch ``stretch``.
    theta(s) = kappa s and p' = stretch (sin theta, 0, cos theta), hence
    x = stretch (1 - cos theta)/kappa, z = stretch sin(theta)/kappa."""
    th = kappa * length
    if abs(th) < 1e-8:  # series to avoid 0/0; error O(th^4)
        return (float(stretch * length * th / 2.0), float(stretch * length * (1.0 - th * th / 6.0)), float(th))
    return (float(stretch * (1.0 - np.cos(th)) / kappa), float(stretch * np.sin(th) / kappa), float(th))


def tip_moment_arc(L, EI, M):
    """Pure tip moment M about +y on an inextensible rod.

    The internal moment is M everywhere, so the curvature ``theta' = M / EI`` is
    constant and the centreline is a circular arc of radius EI/M (exact, large
    deflection).  Returns ``(x_tip, z_tip, theta_tip)`` with
    x = (1 - cos(theta))/kappa, z = sin(theta)/kappa, theta = M L / EI.
    """
    return _arc(float(L), float(M) / float(EI))


def tendon_arc(L, E, G, r_backbone, tau, r_offset):
    """Single straight tendon on a shearable, extensible circular rod.

    Section: A = pi r^2, I = pi r^4 / 4; Kse = diag(GA, GA, EA),
    Kbt = diag(EI, EI, 2GI).  Tendon at body offset ``r = r_offset e_x``,
    routed parallel to the backbone (straight in the body frame), tension tau.

    Guess constant body curvature ``u = kappa e_y`` and strain ``v = v_z e_z``.
    The tendon tangent in the body frame is ``v + u x r = (v_z - kappa r) e_z``,
    parallel to the backbone, so cutting rod + tendon at any s the tendon only
    contributes an axial pull: internal force ``n = -tau e_z`` (body) and
    internal moment ``m = r x (-tau e_z) = tau r_offset e_y`` (body).  The
    constitutive laws then give exactly

        v = (0, 0, 1 - tau/(EA))  (compression, zero shear),
        u = (0, tau r_offset / (EI), 0)  (bend towards the tendon),

    both constant, consistent with the guess; the equilibrium equations hold
    identically.  With ``theta(s) = kappa s`` and ``p' = v_z R e_z`` the
    centreline is a circular arc of radius v_z/kappa and bend angle kappa L.

    Returns ``(lateral, axial, theta)``: tip offset toward the tendon side
    (positive), axial tip position, bend angle [rad].
    """
    A = np.pi * r_backbone**2
    I = 0.25 * np.pi * r_backbone**4
    kappa = tau * abs(r_offset) / (E * I)
    v_z = 1.0 - tau / (E * A)
    return _arc(float(L), float(kappa), float(v_z))


if __name__ == "__main__":
    L, r, E, P = 0.2, 0.5e-3, 200e9, 0.1
    EI = E * np.pi * r**4 / 4.0
    a, b = elastica_tip_force(L, EI, P), elastica_tip_force_numeric(L, EI, P)
    print("elliptic:", a, "\nshooting:", b, "\nEuler-Bernoulli:", euler_bernoulli_tip_force(L, EI, P))
    print("tip deflection [mm]: %.9f" % (1e3 * a[0]))
