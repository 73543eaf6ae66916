"""NumPy/SciPy baseline of the TakoBot equilibrium, solved the way the seed did (sec. 4:
"Newton's method was employed"): the same residual (joint moments on the joint axes,
disc slide forces; no disc turns), Newton with a forward-difference Jacobian, one
`numpy.linalg.solve` per iteration. Written independently of `jaxcontinuum.lumped`
(NumPy only) so that the benchmark also cross-checks the two implementations.
"""

import numpy as np

ANGLES = np.deg2rad([90.0, 270.0, 0.0, 180.0, 45.0, 225.0, 135.0, 315.0])
MOTOR = np.array([0, 0, 2, 2, 1, 1, 3, 3])
SIGN = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])


def params_of(model) -> dict:
    """The numbers of a `TakoBot` as floats (and its structure), for the baseline."""
    names = [
        "segment_length",
        "base_offset",
        "tip_offset",
        "reference_slide",
        "eyelet_radius",
        "spring_stiffness",
        "spring_free_length",
        "pretension_stiffness",
        "pretension_compression",
        "lead",
        "disc_mass",
        "rod_mass",
        "payload",
    ]
    p = {k: float(getattr(model, k)) for k in names}
    p["gravity"] = np.asarray(model.gravity, dtype=float)
    p["n"], p["m"], p["sliding"] = model.num_units, model.num_proximal, model.sliding
    p["fixed_boundary"] = model.fixed_boundary
    if model.twisting:
        raise ValueError("the baseline has no disc turns")
    return p


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def slide_mask(p):
    i = np.arange(1, p["n"] + 1)
    free = (i < p["n"]) & p["sliding"]
    if p["fixed_boundary"]:
        free &= i != p["m"]
    return free


def residual(v, phi, p):
    n, m, L = p["n"], p["m"], p["segment_length"]
    tx, ty = v[:n], v[n : 2 * n]
    free = slide_mask(p)
    l = np.full(n, p["reference_slide"])
    l[free] += L * v[2 * n :]
    l[-1] = p["tip_offset"]
    # Frames and points, joint by joint (eqs. 1-4).
    R = np.eye(3)
    prev, rods, axes_x, joints = [], [], [], []
    u = np.array([0.0, 0.0, p["base_offset"]])
    for i in range(n):
        prev.append(R)
        Ry = R @ _ry(ty[i])
        axes_x.append(Ry[:, 0])
        R = Ry @ _rx(tx[i])
        rods.append(R)
        joints.append(u)
        u = u + L * R[:, 2]
    rods, prev, joints = np.array(rods), np.array(prev), np.array(joints)
    centres = np.vstack([np.zeros(3), joints + l[:, None] * rods[:, :, 2]])
    frames = np.concatenate([np.eye(3)[None], rods])
    local = p["eyelet_radius"] * np.stack([np.cos(ANGLES), np.sin(ANGLES), np.zeros(8)], -1)
    eye = centres[:, None] + np.einsum("dab,wb->dwa", frames, local)
    chord = eye[1:] - eye[:-1]
    length = np.linalg.norm(chord, axis=-1)
    j = np.arange(1, n + 1)[:, None]
    present = (np.arange(8)[None] < 4) | (j <= m)
    # Wire tensions (eqs. 13-14).
    straight = np.where(
        np.arange(8) < 4,
        p["base_offset"] + (n - 1) * L + p["tip_offset"],
        p["base_offset"] + (m - 1) * L + p["reference_slide"],
    )
    path = (length * present).sum(0)
    pull = p["lead"] * phi / (2 * np.pi)
    f = 0.5 * p["pretension_stiffness"] * (p["pretension_compression"] + 0.5 * (SIGN * pull[MOTOR] + path - straight))
    t = chord / length[..., None]
    tw = np.where(present[..., None], t, 0.0) * f[None, :, None]
    force_e = np.zeros((n + 1, 8, 3))
    force_e[:-1] += tw
    force_e[1:] -= tw
    # Springs (eq. 10) on the eyelets of the section's wires.
    for g in range(n):
        cols = range(4, 8) if g + 1 <= m else range(4)
        for c in cols:
            S = p["spring_stiffness"] * (p["spring_free_length"] - length[g, c])
            force_e[g + 1, c] += S * t[g, c]
            force_e[g, c] -= S * t[g, c]
    gvec = p["gravity"]
    weights = np.tile(p["disc_mass"] * gvec, (n + 1, 1))
    weights[-1] += p["payload"] * gvec
    F = force_e.sum(1) + weights
    N = np.cross(eye, force_e).sum(1) + np.cross(centres, weights)
    F, N = F[1:], N[1:]
    mids = joints + 0.5 * L * rods[:, :, 2]
    W = np.tile(p["rod_mass"] * gvec, (n, 1))
    res_x, res_y = np.empty(n), np.empty(n)
    for i in range(n):  # moment balance at every joint of everything distal (eqs. 8-9)
        Fd = (F[i:] + W[i:]).sum(0)
        Md = (N[i:] + np.cross(mids[i:], W[i:])).sum(0) - np.cross(joints[i], Fd)
        res_x[i] = Md @ axes_x[i]
        res_y[i] = Md @ prev[i][:, 1]
    slide = np.einsum("na,na->n", F, rods[:, :, 2])[free]  # eq. 11
    fs = p["spring_stiffness"] * L
    return np.concatenate([res_x / (fs * L), res_y / (fs * L), slide / fs])


def num_unknowns(p):
    return 2 * p["n"] + int(slide_mask(p).sum())


def newton_fd(phi, p, guess=None, tol=1e-9, max_iter=50, h=1e-7):
    """Newton's method with a forward-difference Jacobian (the seed's approach).
    Returns (v, converged, iterations)."""
    v = np.zeros(num_unknowns(p)) if guess is None else np.array(guess, dtype=float)
    for it in range(max_iter):
        w = residual(v, phi, p)
        if np.max(np.abs(w)) < tol:
            return v, True, it
        J = np.empty((w.size, v.size))
        for k in range(v.size):
            e = np.zeros_like(v)
            e[k] = h
            J[:, k] = (residual(v + e, phi, p) - w) / h
        v = v - np.linalg.solve(J, w)
    return v, bool(np.max(np.abs(residual(v, phi, p))) < tol), max_iter


def tip_position(v, p):
    n, L = p["n"], p["segment_length"]
    R = np.eye(3)
    u = np.array([0.0, 0.0, p["base_offset"]])
    for i in range(n):
        R = R @ _ry(v[n + i]) @ _rx(v[i])
        if i < n - 1:
            u = u + L * R[:, 2]
    return u + p["tip_offset"] * R[:, 2]
