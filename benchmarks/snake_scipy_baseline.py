"""A NumPy/SciPy snake model written the way the seed's MATLAB code works (seed 003).

Frictionless (the seed neglects friction for gait generation, section 2.2.3), with the
stops as a clip of the angles like the JAX model. The equilibrium `K z - Q(u) = 0` is
solved by `scipy.optimize.fsolve` (MINPACK hybrd, a trust-region dogleg like MATLAB's
`fsolve`) with its finite-difference Jacobian; the generalized forces `Q = -dV/du` are
central finite differences of the potential energy (tendons `F L`, weight less buoyancy),
evaluated for all perturbations at once with NumPy broadcasting. The trajectory
optimisation is `scipy.optimize.differential_evolution` on the four tendon forces per
goal point with the seed's penalties (eqs. 46-53).
"""

import numpy as np
import scipy.optimize


def robot_arrays(robot):
    """NumPy copies of a `VertebraRobot`'s parameters."""
    g = lambda x: np.asarray(x, dtype=float)  # noqa: E731
    return dict(
        lengths=g(robot.lengths),
        stiffness=g(robot.stiffness),
        limits=g(robot.limits),
        offset=g(robot.tendon_offset),
        angles=g(robot.tendon_angles),
        w_disk=(g(robot.disk_masses) - g(robot.fluid_density) * g(robot.disk_volumes))[:, None] * g(robot.gravity),
        w_joint=(g(robot.joint_masses) - g(robot.fluid_density) * g(robot.joint_volumes))[:, None] * g(robot.gravity),
    )


def _arc(ux, uy, l):
    """Batched eqs. 1-4: rotation (..., 3, 3) and position (..., 3)."""
    t2 = ux * ux + uy * uy
    t = np.sqrt(t2)
    small = t2 < 1e-6
    ts = np.where(small, 1.0, t)
    a = np.where(small, 1 - t2 / 6 + t2**2 / 120, np.sin(ts) / ts)
    b = np.where(small, 0.5 - t2 / 24 + t2**2 / 720, (1 - np.cos(ts)) / ts**2)
    z = np.zeros_like(ux)
    W = np.stack([np.stack([z, z, uy], -1), np.stack([z, z, -ux], -1), np.stack([-uy, ux, z], -1)], -2)
    R = np.eye(3) + a[..., None, None] * W + b[..., None, None] * (W @ W)
    d = l * np.stack([b * uy, -b * ux, a], -1)
    return R, d


def potential(p, u, tensions):
    """External potential energy (..., ) of angles u (..., v, 2)."""
    nv = u.shape[-2]
    holes = p["offset"][:, None, None] * np.stack([np.cos(p["angles"]), np.sin(p["angles"]), 0 * p["angles"]], -1)[None]
    R = np.broadcast_to(np.eye(3), u.shape[:-2] + (3, 3))
    O = np.zeros(u.shape[:-2] + (3,))
    P_prev = O[..., None, :] + holes[0]
    V = np.zeros(u.shape[:-2])
    for i in range(nv):
        ux, uy = u[..., i, 0], u[..., i, 1]
        Rm, dm = _arc(ux / 2, uy / 2, p["lengths"][i] / 2)
        V -= np.einsum("...j,j->...", O + np.einsum("...ij,...j->...i", R, dm), p["w_joint"][i])
        Rl, dl = _arc(ux, uy, p["lengths"][i])
        O = O + np.einsum("...ij,...j->...i", R, dl)
        R = R @ Rl
        P = O[..., None, :] + np.einsum("...ij,tj->...ti", R, holes[i + 1])
        V += np.einsum("...t,t->...", np.linalg.norm(P - P_prev, axis=-1), tensions)
        V -= np.einsum("...j,j->...", O, p["w_disk"][i])
        P_prev = P
    return V, O


def residual(z, p, tensions, h=1e-7):
    nv = p["lengths"].shape[0]
    z = z.reshape(nv, 2)
    u = np.clip(z, -p["limits"], p["limits"])
    # Central differences of V for all 2v perturbations at once (MATLAB-style gradient).
    E = np.eye(2 * nv).reshape(2 * nv, nv, 2) * h
    Vp, _ = potential(p, u[None] + E, tensions)
    Vm, _ = potential(p, u[None] - E, tensions)
    dV = ((Vp - Vm) / (2 * h)).reshape(nv, 2)
    return ((p["stiffness"] * z + dV) / p["stiffness"].mean()).reshape(-1)


def solve(p, tensions, guess=None):
    """Equilibrium angles and tip position; `ok` if fsolve converged."""
    nv = p["lengths"].shape[0]
    x0 = np.zeros(2 * nv) if guess is None else guess
    z, info, ier, _ = scipy.optimize.fsolve(residual, x0, args=(p, tensions), full_output=True, xtol=1e-10)
    u = np.clip(z.reshape(nv, 2), -p["limits"], p["limits"])
    _, tip = potential(p, u, tensions)
    return z, tip, ier == 1


def pair_tensions(s):
    """Signed pair variables (s_14, s_23) -> tensions of tendons 1-4 (one pulls per pair)."""
    return np.array([max(s[0], 0.0), max(s[1], 0.0), max(-s[1], 0.0), max(-s[0], 0.0)])


def de_point(p, goal, maxiter, popsize, seed=0, alpha=0.5):
    """Differential evolution for one goal (eqs. 45-48 with alpha_f = 1/2).

    The seed's GA searches the four forces with penalties C1, C2 (eqs. 51-53) for pulling
    both tendons of a pair; a uniformly random population almost never has a zero force,
    so every member would be penalised. To give the baseline a fair chance we search the
    same two signed pair variables as our optimiser (`pair_tensions`), which satisfy
    eqs. 49-50 by construction, in [-2.5, 2.5] N."""
    evals = [0]

    def f(s):
        evals[0] += 1
        _, tip, ok = solve(p, pair_tensions(s))
        e = alpha * 0.5 * (goal[0] - tip[0]) ** 2 + (1 - alpha) * 0.5 * (goal[1] - tip[1]) ** 2
        return e if ok else 1e3

    res = scipy.optimize.differential_evolution(
        f, [(-2.5, 2.5)] * 2, maxiter=maxiter, popsize=popsize, seed=seed, tol=0.0, polish=False, init="latinhypercube"
    )
    F = pair_tensions(res.x)
    _, tip, _ = solve(p, F)
    return F, tip, float(np.hypot(*(tip[:2] - goal))), evals[0]
