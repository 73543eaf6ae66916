"""Work of the tendon forces along a trajectory (seed 003, section 4, eqs. 55-57).

The four force sensors sit on the last disk: the equivalent force on the tip is the sum
of the tendon forces there (eq. 56), `F_eq,j = sum_c T_{v,c,j} u_{c,j}` (each tendon
pulls the tip disk back along its last chord `u`), and the work between points `j` and
`j+1` is `W_j = F_eq . Delta d_j` (eqs. 55, 57) with `Delta d_j = d_{j+1} - d_j` the tip
displacement. The seed evaluates the force at point `j`; `rule="trapezoid"` uses the mean
of the forces at `j` and `j+1`, exact for a force varying linearly along the step.
"""

import numpy as np


def work_of_forces(tip_positions, tip_tendon_forces, rule: str = "seed"):
    """Equivalent tip force, work per step and total energy of a trajectory.

    **Arguments:**

    - `tip_positions`: `(n, 3)` tip positions along the trajectory [m].
    - `tip_tendon_forces`: `(n, tendons, 3)` force of each tendon on the tip disk [N]
      (`VertebraOutputs.tip_tendon_forces`), or `(n, 3)` already summed.
    - `rule`: `"seed"` (force at the start of each step, eq. 57) or `"trapezoid"`.

    **Returns:** a dict with `equivalent_force` (n, 3) [N], `displacement` (n-1, 3) [m],
    `work` (n-1,) [J] (eq. 57), `total_work` [J] (the net work, `sum W_j`) and
    `energy` [J] (`sum |W_j|`: what a motor that cannot recover energy spends).
    """
    d = np.asarray(tip_positions, dtype=float)
    f = np.asarray(tip_tendon_forces, dtype=float)
    if f.ndim == 3:
        f = f.sum(axis=1)
    if d.ndim != 2 or d.shape[1] != 3 or f.shape != d.shape or d.shape[0] < 2:
        raise ValueError(
            f"work_of_forces: need (n, 3) positions with n >= 2 and matching forces; got "
            f"{d.shape} and {np.shape(tip_tendon_forces)}."
        )
    if rule == "seed":
        f_step = f[:-1]
    elif rule == "trapezoid":
        f_step = 0.5 * (f[:-1] + f[1:])
    else:
        raise ValueError(f"rule must be 'seed' or 'trapezoid', got {rule!r}.")
    dd = np.diff(d, axis=0)
    w = np.sum(f_step * dd, axis=1)
    return {
        "equivalent_force": f,
        "displacement": dd,
        "work": w,
        "total_work": float(w.sum()),
        "energy": float(np.abs(w).sum()),
    }
