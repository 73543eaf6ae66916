"""Calibration of any equilibrium model's parameters from measured points.

The data are `N` actuations `phi_i` (a batched actuation pytree) and measured points
`y_i` (N, 3) [m] of a marker on the robot. The prediction of sample `i` is

    p_i(theta) = R(b) (tip_i(theta) + R_tip,i(theta) m) + t                         (1)

with `tip_i, R_tip,i` the tip frame of the equilibrium `w(v_i, phi_i; theta) = 0`, `m` the
marker offset in the tip frame, `R(b)` the base rotation (rotation vector `b`) and `t` the
base translation of the motion-capture frame: `MountedModel` holds `(model, b, t, m)` and
calibration treats its geometry like any parameter of the model.

The parameters to fit are chosen by name: `params = {"E": where_fn, ...}` where
`where_fn(system)` returns the array to fit, or a list of arrays tied to one value (e.g.
the modulus of every segment). Each is fitted through a reparametrisation `x = T(z)`:
`"positive"` `x = x0 exp(z)`; `(lo, hi)` `x = lo + (hi - lo) sigmoid(z)`; `None`
`x = x0 + s z` (`s` = `scales[name]`, default `max(|x0|, 1e-3)`), so that bounds hold
without constraints. The least-squares problem `min_z sum_i rho(|p_i(z) - y_i|^2)` is
solved by

- `method="lm"` (default): Levenberg-Marquardt with Marquardt scaling on the host (the
  shared step and damping rule of `_solver.levenberg_marquardt`; its evaluations solve
  batches of equilibria, so they run outside the loop's trace): each
  iteration solves every sample (vmapped, warm-started from the previous iteration's
  equilibria, which makes the per-sample Newton solves two or three iterations) and
  takes the Jacobian `dp/dz` by the implicit function theorem at the solved equilibria,
  `dp/dz|_v - dp/dv (dw/dv)^-1 dw/dz` (`equilibrium_jacobian`; no unrolled solver, and
  the Newton loop is compiled once, shared by the Jacobian, the trial steps and
  validation); progress printed per
  iteration; solves that fail from a cold start are retried warm-started from their
  neighbour's equilibrium in the inputs' order (recorded order for a recording);
- `method="optimistix"`: `optx.least_squares` with `optx.LevenbergMarquardt` (warm
  starts fixed at the initial equilibria);
- `method="optax"`: any optax optimizer on the mean loss, its gradient `J^T r / n` with `J`
  by the IFT (the LM's Jacobian), so a sample whose solve fails drops out of that step.

A robust loss (`loss="huber"` or `"cauchy"` with `loss_scale` [m]) reweights samples by
iteratively reweighted least squares.

Standard errors: at the optimum, `cov_z = s^2 (J^T J)^-1` with `s^2 = SSR / (3N - p)`,
mapped to `x` by the delta method, `se_x = |dx/dz| sqrt(diag cov_z)`.

Identifiability: before fitting, parameters whose Jacobian column is (relatively) zero
have no effect on the data, and among the rest a near-singular `J` (singular value ratio
below `rcond`) marks the parameter loading most on the null direction; both are reported
in `CalibrationResult.unidentifiable` with the reason, kept at their prior, and not fitted,
instead of returning noise for them.
"""

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import numpy as np
from jaxtyping import Array

from ._jacobian import equilibrium_jacobian
from ._mounted import MountedModel as MountedModel, rotation_vector_to_matrix as rotation_vector_to_matrix
from ._solve import batch_solver, solve
from ._solver.levenberg_marquardt import (
    lm_accept,
    lm_damping,
    lm_step,
    marquardt_relative,
)


def aligned_rmse(predicted, measured) -> float:
    """Euclidean RMSE after removing the mean offset between prediction and measurement
    (the metric of opencr-mujoco), in the units of the inputs."""
    d = np.asarray(predicted) - np.asarray(measured)
    d = d - d.mean(axis=0)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=-1))))


def rmse(predicted, measured) -> float:
    d = np.asarray(predicted) - np.asarray(measured)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=-1))))


@dataclasses.dataclass
class CalibrationResult:
    """What `calibrate` returns. Lengths in m unless the name says mm.

    - `system`: the fitted `MountedModel` (its `.model` is the fitted robot).
    - `values`, `initial`, `std_errors`: fitted values, priors and standard errors per
      parameter name (NumPy arrays in the parameter's SI units).
    - `unidentifiable`: `{name: reason}` of parameters left at their prior.
    - `train_rmse_mm`, `val_rmse_mm`: mean-offset-aligned tip RMSE [mm] over the samples
      whose equilibrium solve converged (`converged_*`; failed solves are excluded, count
      them) (`None` without validation data); `train_rmse_raw_mm`: without alignment.
    - `per_pattern_mm`: `{"train": {pattern: rmse}, "val": {...}}` (RMSE within each
      pattern after removing the mean offset of the whole set).
    - `predicted_train`, `predicted_val`: (N, 3) predictions [m].
    - `converged_train`, `converged_val`: per-sample equilibrium convergence.
    - `history`: per iteration `(iteration, cost, lambda, seconds)`.
    - `seconds`: wall time of the fit; `num_iterations`.
    """

    system: Any
    values: dict
    initial: dict
    std_errors: dict
    unidentifiable: dict
    train_rmse_mm: float
    train_rmse_raw_mm: float
    val_rmse_mm: float | None
    per_pattern_mm: dict
    predicted_train: np.ndarray
    predicted_val: np.ndarray | None
    converged_train: np.ndarray
    converged_val: np.ndarray | None
    history: list
    seconds: float
    num_iterations: int

    def summary(self) -> str:
        lines = [
            f"train RMSE (mean-offset aligned): {self.train_rmse_mm:.3f} mm over "
            f"{int(np.sum(self.converged_train))}/{len(self.converged_train)} converged solves"
            + (
                f"; val: {self.val_rmse_mm:.3f} mm over {int(np.sum(self.converged_val))}/"
                f"{len(self.converged_val)} converged solves (failed solves excluded)"
                if self.val_rmse_mm is not None
                else ""
            ),
            f"{self.num_iterations} iterations, {self.seconds:.1f} s",
        ]
        for name, value in self.values.items():
            se = self.std_errors[name]
            lines.append(
                f"  {name} = {np.array2string(np.asarray(value), precision=5)} "
                f"+- {np.array2string(np.asarray(se), precision=3)}"
            )
        for name, why in self.unidentifiable.items():
            lines.append(f"  {name}: unidentifiable ({why}); kept at its prior")
        return "\n".join(lines)


# ---- parameter handling ----------------------------------------------------------------


def _leaves(where, system):
    got = where(system)
    return list(got) if isinstance(got, (list, tuple)) else [got]


class _Param(eqx.Module):
    name: str = eqx.field(static=True)
    where: Callable = eqx.field(static=True)
    count: int = eqx.field(static=True)  # number of tied leaves
    shape: tuple = eqx.field(static=True)
    kind: str = eqx.field(static=True)  # "positive", "bounded", "free"
    x0: Array
    lo: Array
    hi: Array
    scale: Array

    def value(self, z):
        z = z.reshape(self.shape)
        if self.kind == "positive":
            return self.x0 * jnp.exp(z)
        if self.kind == "bounded":
            return self.lo + (self.hi - self.lo) * jax.nn.sigmoid(z)
        return self.x0 + self.scale * z

    def z0(self):
        """The unconstrained coordinates of the prior (works traced and eager)."""
        if self.kind == "bounded":
            u = (jnp.asarray(self.x0) - self.lo) / (self.hi - self.lo)
            return jnp.log(u / (1 - u)).ravel()
        return jnp.zeros(int(np.prod(self.shape)), jnp.result_type(float))


def _make_params(system, params, bounds, scales):
    out = []
    for name, where in params.items():
        leaves = _leaves(where, system)
        x0 = np.asarray(leaves[0], dtype=float)
        b = bounds.get(name)
        lo = hi = np.zeros_like(x0)
        if b == "positive":
            kind = "positive"
            if np.any(x0 <= 0):
                raise ValueError(f"parameter {name!r} is 'positive' but its prior is {x0}.")
        elif b is None:
            kind = "free"
        else:
            kind = "bounded"
            lo = np.broadcast_to(np.asarray(b[0], float), x0.shape).copy()
            hi = np.broadcast_to(np.asarray(b[1], float), x0.shape).copy()
            if np.any(~((lo < x0) & (x0 < hi))):
                raise ValueError(f"parameter {name!r}: prior {x0} is not inside bounds {b}.")
        s = scales.get(name)
        s = np.maximum(np.abs(x0), 1e-3) if s is None else np.broadcast_to(np.asarray(s, float), x0.shape)
        out.append(_Param(name, where, len(leaves), x0.shape, kind, x0, lo, hi, np.asarray(s)))
    return out


def _apply(system, plist, z, keep):
    """`system` with the kept parameter entries set from the flat vector `z` (over kept
    entries; `keep[j]` is a static tuple of booleans per entry of parameter `j`; entries
    not kept stay at their prior)."""
    i = 0
    for p, k in zip(plist, keep):
        kidx = np.nonzero(np.asarray(k, bool))[0]
        if kidx.size == 0:
            continue
        zp = p.z0().at[kidx].set(z[i : i + kidx.size])
        x = p.value(zp)
        i += kidx.size
        system = eqx.tree_at(lambda s, p=p: tuple(_leaves(p.where, s)), system, tuple(x for _ in range(p.count)))
    return system


# ---- the batched prediction ------------------------------------------------------------


def _predict_all(system, phi, guess, max_steps, max_continuation_steps):
    def one(phi_i, g):
        sol = solve(
            system.model,
            phi_i,
            guess=g,
            solver=batch_solver("auto", system.model),
            max_steps=max_steps,
            max_continuation_steps=max_continuation_steps,
        )
        return system.predict(sol.outputs), jax.lax.stop_gradient(sol.value), sol.converged

    return jax.vmap(one)(phi, guess)


@eqx.filter_jit
def _residuals(system, plist, keep, z, phi, guess, measured, weights, steps):
    s = _apply(system, plist, z, keep)
    pred, values, ok = _predict_all(s, phi, guess, *steps)
    r = (pred - measured) * weights[:, None]
    return r.ravel(), pred, values, ok


@eqx.filter_jit
def _ift_jacobian(system, plist, keep, z, phi, values, ok, weights):
    """`d residual / dz` (3N, p) at solved equilibria `values`, by the implicit function
    theorem (`equilibrium_jacobian` with `x = z`: the parameters move the model, the
    actuation check and the mounting of eq. 1). Rows of samples that did not converge
    (or have zero weight) are zero."""

    def one(phi_i, v_i, ok_i, w_i):
        def build(zz):
            s = _apply(system, plist, zz, keep)
            return s.model, s.model.check_actuation(phi_i)

        def point(out, zz):
            return _apply(system, plist, zz, keep).predict(out)

        good = ok_i & (w_i != 0)
        return equilibrium_jacobian(build, v_i, z, point, valid=good) * w_i

    jac = jax.vmap(one)(phi, values, ok, weights)
    return jac.reshape(-1, jac.shape[-1])


def _jacobian(system, plist, keep, z, phi, guess, measured, weights, steps):
    """Solve every sample (`_residuals`, warm-started from `guess`) and return the
    residual Jacobian `(3N, p)` by the implicit function theorem (`_ift_jacobian`), with
    `(residuals, predictions, equilibria, converged)`. Two compiled functions: the solve
    is the one LM trial steps and validation use too, so it compiles once."""
    r, pred, values, ok = _residuals(system, plist, keep, z, phi, guess, measured, weights, steps)
    jac = _ift_jacobian(system, plist, keep, jnp.asarray(z), phi, values, ok, jnp.asarray(weights, float))
    return jac, (r, pred, values, ok)


def _batch_size(phi):
    return int(jtu.tree_leaves(phi)[0].shape[0])


def _initial_guess(model, phi):
    return jax.vmap(model.initial_guess)(phi)


def _neighbour_guesses(values, ok, guess):
    """For every failed sample, the converged equilibrium of its nearest neighbour in
    recorded order (the previous one if any, else the next); converged samples and
    samples without a converged neighbour keep `guess`."""
    ok = np.asarray(ok, bool)
    good = np.nonzero(ok)[0]
    if good.size == 0 or ok.all():
        return guess, np.zeros_like(ok)
    out = np.array(guess, copy=True)
    vals = np.asarray(values)
    changed = np.zeros_like(ok)
    for i in np.nonzero(~ok)[0]:
        j = np.searchsorted(good, i)  # good[j - 1] < i < good[j]
        k = good[j - 1] if j > 0 else good[j]
        out[i] = vals[k]
        changed[i] = True
    return out, changed


@eqx.filter_jit
def _walk_solve(system, plist, keep, z, phi_a, phi_b, v_a, max_steps, max_attempts):
    """The equilibrium at `phi_b`, by the shared layer's continuation of the actuation
    from the equilibrium `v_a` at `phi_a` (`solve(..., continuation_start=phi_a)`):
    a direct solve from `v_a`, then adaptive steps of the interpolated actuation,
    `max_steps` iterations each, at most `max_attempts` of them."""
    s = _apply(system, plist, z, keep)
    sol = solve(
        s.model,
        phi_b,
        guess=v_a,
        continuation_start=phi_a,
        solver=batch_solver("auto", s.model),
        max_steps=max_steps,
        max_continuation_steps=max_attempts,
    )
    return s.predict(sol.outputs), jax.lax.stop_gradient(sol.value), sol.converged


def _walk(system, plist, keep, z, phi, pred, ok, vals, steps, max_attempts):
    """Actuation continuation along the order of `phi` for the samples still failing:
    in recorded order, each failed sample is reached from the nearest converged sample
    before it (the one just walked to, if it converged) by `_walk_solve`; then the
    samples still failing (those before the first converged sample, and those the
    forward walk missed) are walked backwards, in reverse order, from the nearest
    converged sample after them. Updates `pred`, `ok`, `vals` in place; returns the
    number of samples it converged."""
    row = lambda i: jtu.tree_map(lambda x: jnp.asarray(x)[i], phi)
    zj = jnp.asarray(z)
    gained = 0

    def reach(i, k):
        p_i, v_i, c = _walk_solve(system, plist, keep, zj, row(k), row(i), jnp.asarray(vals[k]), steps[0], max_attempts)
        if bool(c):
            pred[i], vals[i], ok[i] = np.asarray(p_i), np.asarray(v_i), True
            return 1
        return 0

    for i in np.nonzero(~ok)[0]:
        before = np.nonzero(ok[:i])[0]
        if before.size:
            gained += reach(i, before[-1])
    for i in np.nonzero(~ok)[0][::-1]:
        after = np.nonzero(ok[i + 1 :])[0]
        if after.size:
            gained += reach(i, i + 1 + after[0])
    return gained


def predict_chunked(
    system,
    plist,
    keep,
    z,
    phi,
    chunk,
    steps,
    retries: int = 2,
    return_values=False,
    walk: bool = True,
    max_attempts: int = 64,
):
    """Predictions and convergence flags of every sample of `phi` with the parameters `z`,
    in chunks of `chunk` samples (the last one padded by repetition) so that the compiled
    function of the fit (same shapes and static arguments) is reused.

    Samples are cold-started from the model's initial guess; a sample whose solve fails
    is then retried (up to `retries` passes) warm-started from the converged equilibrium
    of its nearest neighbour in the order of `phi` (for a recording in time order, the
    previous sample: a quasi-static trajectory moves little between rows), again through
    the same compiled chunks. With `walk`, samples still failing after that are reached
    by actuation continuation along the order of `phi` (`_walk`: from the nearest
    converged sample, by the shared layer's `solve(..., continuation_start=...)`, with at
    most `max_attempts` adaptive steps of the interpolated actuation): a direct solve
    from a neighbour's equilibrium can miss, through a strongly nonlinear stretch (runs
    of consecutive rows), what small steps along the recording follow. Samples that
    converge before the walk are not touched by it; one compiled single-sample solve
    serves every walked sample. With `return_values`, the equilibria (N, unknowns) are
    returned too."""
    if walk and not (isinstance(max_attempts, (int, np.integer)) and max_attempts >= 1):
        raise ValueError(f"predict_chunked: max_attempts must be an integer >= 1, got {max_attempts!r}.")
    m = _batch_size(phi)
    # The cold start of the model *with these parameters*: the prior's start is poor once
    # the fitted tendon stiffness and offsets have moved.
    guess = np.asarray(_initial_guess(_apply(system, plist, jnp.asarray(z), keep).model, phi))

    def run(index, guess_all):
        preds, oks, vals = [], [], []
        for a in range(0, index.size, chunk):
            idx = index[np.arange(a, a + chunk) % index.size]
            part = jtu.tree_map(lambda x, idx=idx: jnp.asarray(x)[idx], phi)
            _, pred, val, ok = _residuals(
                system,
                plist,
                keep,
                jnp.asarray(z),
                part,
                jnp.asarray(guess_all[idx]),
                np.zeros((chunk, 3)),
                np.ones(chunk),
                steps,
            )
            take = min(chunk, index.size - a)
            preds.append(np.asarray(pred)[:take])
            oks.append(np.asarray(ok)[:take])
            vals.append(np.asarray(val)[:take])
        return np.concatenate(preds), np.concatenate(oks), np.concatenate(vals)

    pred, ok, vals = run(np.arange(m), guess)
    for _ in range(retries):
        new_guess, changed = _neighbour_guesses(vals, ok, guess)
        redo = np.nonzero(changed)[0]
        if redo.size == 0:
            break
        p2, ok2, v2 = run(redo, new_guess)
        pred[redo[ok2]] = p2[ok2]
        vals[redo[ok2]] = v2[ok2]
        ok[redo[ok2]] = True
        if not ok2.any():
            break
    if walk and ok.any() and not ok.all():
        _walk(system, plist, keep, z, phi, pred, ok, vals, steps, max_attempts)
    if return_values:
        return pred, ok, vals
    return pred, ok


def _per_pattern(pred, meas, patterns, ok):
    """RMSE [mm] per pattern over the converged samples (NaN if none), after removing the
    mean offset of the *whole* set (the source's alignment; aligning each pattern on its
    own would make a one-sample pattern's error zero)."""
    if patterns is None:
        return {}
    patterns = np.asarray(patterns)
    ok = np.asarray(ok, bool)
    if not ok.any():
        return {str(name): float("nan") for name in sorted(set(patterns.tolist()))}
    d = np.asarray(pred) - np.asarray(meas)
    d = d - d[ok].mean(axis=0)
    out = {}
    for name in sorted(set(patterns.tolist())):
        m = (patterns == name) & ok
        out[str(name)] = 1e3 * float(np.sqrt(np.mean(np.sum(d[m] ** 2, axis=-1)))) if m.any() else float("nan")
    return out


def _robust_weights(r, loss, c):
    e = np.linalg.norm(r.reshape(-1, 3), axis=-1)
    if loss == "linear":
        return np.ones_like(e)
    if loss == "huber":
        return np.where(e <= c, 1.0, np.sqrt(c / np.maximum(e, 1e-300)))
    if loss == "cauchy":
        return 1.0 / np.sqrt(1.0 + (e / c) ** 2)
    raise ValueError(f"loss must be 'linear', 'huber' or 'cauchy', got {loss!r}.")


# The damping rule of the host-side LM (`lm_damping`): start 1e-3, / 3 on an accepted
# step, x 4 on a rejected trial (at most 10 trials per iteration).
_DAMPING = {"down": 3.0, "up": 4.0, "lam_min": 1e-9}


def calibrate(
    system,
    inputs,
    measured,
    params: dict,
    *,
    bounds: dict | None = None,
    scales: dict | None = None,
    val: tuple | None = None,
    patterns=None,
    val_patterns=None,
    method: str = "lm",
    loss: str = "linear",
    loss_scale: float = 1e-3,
    max_iterations: int = 30,
    ftol: float = 1e-6,
    rcond: float = 1e-7,
    effect_tol: float = 1e-9,
    optimizer=None,
    max_steps: int = 16,
    max_continuation_steps: int = 8,
    time_limit: float | None = None,
    verbose: bool = True,
) -> CalibrationResult:
    """Fit parameters of `system` to measured marker positions (module docstring).

    **Arguments:**

    - `system`: a `MountedModel`, or a bare model (then mounted at the origin, marker at
      the tip).
    - `inputs`: the actuation pytree of the model with a leading batch axis `N`.
    - `measured`: (N, 3) measured marker positions [m], measurement frame.
    - `params`: `{name: where}`; `where(system)` returns the array (or list of tied
      arrays) to fit, e.g. `lambda s: s.model.stiffness`.
    - `bounds`: `{name: "positive" | (lo, hi) | None}` (default None: unbounded).
    - `scales`: `{name: typical step}` for unbounded parameters.
    - `val`: optional `(inputs, measured)` of validation data, never fitted.
    - `patterns`, `val_patterns`: optional (N,) labels for per-pattern errors.
    - `method`: `"lm"`, `"optimistix"` or `"optax"` (with `optimizer`, default
      `optax.adam(0.05)`, `max_iterations` steps).
    - `loss`, `loss_scale` [m]: `"linear"`, `"huber"`, `"cauchy"`.
    - `max_iterations`, `ftol`: LM stops after that many iterations or when the cost
      falls by less than `ftol` relative.
    - `rcond`, `effect_tol`: identifiability thresholds (relative singular value; column
      norm relative to the largest).
    - `max_steps`, `max_continuation_steps`: per-sample solve budgets.
    - `time_limit`: stop iterating after this many seconds.
    - `verbose`: print progress.

    **Returns:** a `CalibrationResult`.
    """
    t_start = time.perf_counter()
    if not isinstance(system, MountedModel):
        system = MountedModel(system)
    bounds = dict(bounds or {})
    scales = dict(scales or {})
    unknown = set(bounds) - set(params) | set(scales) - set(params)
    if unknown:
        raise ValueError(f"bounds/scales name parameters not in params: {sorted(unknown)}.")
    measured = np.asarray(measured, dtype=float)
    n = _batch_size(inputs)
    if measured.shape != (n, 3):
        raise ValueError(f"measured must have shape ({n}, 3) for {n} inputs, got {measured.shape}.")
    if not np.all(np.isfinite(measured)):
        raise ValueError(
            "measured holds NaN or inf; drop those rows first (jaxcontinuum.load_motion_csv skips and reports them)."
        )
    plist = _make_params(system, params, bounds, scales)
    sizes = [int(np.prod(p.shape)) for p in plist]
    total = sum(sizes)
    if 3 * n <= total:
        raise ValueError(
            f"{n} samples give {3 * n} measured coordinates for {total} parameters: fewer "
            "measurements than parameters (plus one), so the fit is underdetermined; "
            "add samples or fit fewer parameters."
        )
    steps = (max_steps, max_continuation_steps)
    log = print if verbose else (lambda *a, **k: None)

    keep = tuple((True,) * n_ for n_ in sizes)
    z = jnp.asarray(np.concatenate([np.asarray(p.z0()) for p in plist]))
    weights = np.ones(n)
    guess = _initial_guess(system.model, inputs)

    # Identifiability at the prior: columns without effect, then near-null directions.
    jac, (r, pred, guess, ok) = _jacobian(system, plist, keep, z, inputs, guess, measured, weights, steps)
    jac = np.asarray(jac)
    ok = np.asarray(ok)
    if not ok.all() and ok.any():
        # Retry failed solves warm-started from their neighbour's equilibrium (inputs in
        # recorded order); the same compiled functions, so nothing recompiles.
        g2, changed = _neighbour_guesses(guess, ok, np.asarray(guess))
        _, _, g3, ok2 = _residuals(system, plist, keep, z, inputs, jnp.asarray(g2), measured, weights, steps)
        if int(np.sum(ok2)) > int(ok.sum()):
            log(
                f"calibrate: {int(ok.sum())}/{n} solves converged from a cold start; retrying "
                f"the others from their neighbours' equilibria: {int(np.sum(ok2))}/{n}"
            )
            g3 = jnp.where(jnp.asarray(ok2)[:, None], g3, jnp.asarray(g2))
            jac, (r, pred, guess, ok) = _jacobian(system, plist, keep, z, inputs, g3, measured, weights, steps)
            jac = np.asarray(jac)
            ok = np.asarray(ok)
    log(
        f"calibrate: {n} samples, {total} parameter entries; prior cost "
        f"{0.5 * float(np.sum(np.asarray(r) ** 2)):.4e} m^2, {int(ok.sum())}/{n} solves converged"
    )
    if not ok.all():
        # Samples whose solve failed at the prior are left out of the fit (zero weight,
        # zero residual and Jacobian rows) and counted in the result.
        weights = weights * ok
        r = np.asarray(r) * np.repeat(ok, 3)
        jac = jac * np.repeat(ok, 3)[:, None]
    unidentifiable = {}
    owner = np.repeat(np.arange(len(plist)), sizes)
    entry = np.concatenate([np.arange(n_) for n_ in sizes])

    def label(c):
        p = plist[owner[c]]
        return p.name if sizes[owner[c]] == 1 else f"{p.name}[{entry[c]}]"

    cols = np.linalg.norm(jac * weights.repeat(3)[:, None], axis=0)
    ref = cols.max() if cols.size else 0.0
    sel = np.ones(total, bool)
    for c in range(total):
        if ref == 0 or cols[c] <= effect_tol * ref:
            sel[c] = False
            unidentifiable[label(c)] = "no effect on the measured points"
    while sel.any():
        cidx = np.nonzero(sel)[0]
        jk = jac[:, cidx] / np.maximum(cols[cidx], 1e-300)
        _, sv, vt = np.linalg.svd(jk, full_matrices=False)
        if sv[-1] >= rcond * sv[0]:
            break
        worst = cidx[np.argmax(np.abs(vt[-1]))]
        sel[worst] = False
        unidentifiable[label(worst)] = (
            f"not separable from the other parameters (singular value ratio {sv[-1] / sv[0]:.1e})"
        )
    for name in unidentifiable:
        log(f"  {name}: unidentifiable ({unidentifiable[name]}); kept at its prior")
    # Entries left out are held at their prior by the host-side step (the compiled
    # functions keep every entry, so nothing recompiles).
    if not sel.any():
        raise ValueError("no parameter has an identifiable effect on the data.")
    sidx = np.nonzero(sel)[0]
    z = np.asarray(z, float)
    r = np.asarray(r)

    history = []
    iterations = 0
    if method == "lm":
        lam = 1e-3
        cost = 0.5 * float(np.sum(r**2))
        for it in range(max_iterations):
            if loss != "linear":
                safe = np.repeat(np.where(weights > 0, weights, 1.0), 3)
                w_new = _robust_weights(r / safe, loss, loss_scale) * (weights > 0)
                r = r / safe * np.repeat(w_new, 3)
                jac = jac / safe[:, None] * np.repeat(w_new, 3)[:, None]
                weights = w_new
                cost = 0.5 * float(np.sum(r**2))
            js, rj, z_sel = jnp.asarray(jac[:, sidx]), jnp.asarray(r), jnp.asarray(z[sidx])
            improved = False
            for _ in range(10):
                z_try = z.copy()
                z_try[sidx] = np.asarray(lm_step(js, rj, lam, z_sel, scaling=marquardt_relative))
                r_try, _, g_try, ok_try = _residuals(
                    system, plist, keep, jnp.asarray(z_try), inputs, guess, measured, weights, steps
                )
                ok_try = np.asarray(ok_try)
                r_try = np.asarray(r_try)
                cost_try = 0.5 * float(np.sum(r_try**2)) if np.all(ok_try | (weights == 0)) else np.inf
                if bool(lm_accept(cost_try, cost)):
                    improved = True
                    break
                lam = float(lm_damping(False, lam, **_DAMPING))
            iterations = it + 1
            if not improved:
                log(f"  iter {it + 1}: no decrease (lambda {lam:.1e}); stopping")
                break
            rel = (cost - cost_try) / max(cost, 1e-300)
            z = z_try
            jac, (r, pred, guess, ok) = _jacobian(
                system, plist, keep, jnp.asarray(z), inputs, g_try, measured, weights, steps
            )
            jac, r = np.asarray(jac), np.asarray(r)
            cost = 0.5 * float(np.sum(r**2))
            lam = float(lm_damping(True, lam, **_DAMPING))
            elapsed = time.perf_counter() - t_start
            history.append((it + 1, cost, lam, elapsed))
            rms = np.sqrt(2 * cost / max(weights.astype(bool).sum(), 1)) * 1e3
            log(f"  iter {it + 1}: cost {cost:.4e} m^2 (rms {rms:.3f} mm), lambda {lam:.1e}, {elapsed:.1f} s")
            if rel < ftol or (time_limit is not None and elapsed > time_limit):
                break
    elif method == "optimistix":
        import optimistix as optx

        z_all = jnp.asarray(z)

        def fn(zk, args):
            zf = z_all.at[sidx].set(zk)
            return _residuals(system, plist, keep, zf, inputs, args, measured, weights, steps)[0]

        sol = optx.least_squares(
            fn,
            optx.LevenbergMarquardt(rtol=ftol, atol=1e-12),
            z_all[sidx],
            args=guess,
            max_steps=max_iterations,
            throw=False,
        )
        z = np.asarray(z_all.at[sidx].set(sol.value))
        iterations = int(sol.stats["num_steps"])
        jac, (r, pred, guess, ok) = _jacobian(
            system, plist, keep, jnp.asarray(z), inputs, guess, measured, weights, steps
        )
        jac, r = np.asarray(jac), np.asarray(r)
        log(f"  optimistix LM: {iterations} steps, cost {0.5 * float(np.sum(r**2)):.4e}")
    elif method == "optax":
        import optax

        opt = optimizer if optimizer is not None else optax.adam(0.05)
        zj = jnp.asarray(z)
        state = opt.init(zj)
        mask = jnp.asarray(sel, zj.dtype)

        for it in range(max_iterations):
            # The gradient of the cost 0.5 |r|^2 / n is J^T r / n with J by the implicit
            # function theorem (`_ift_jacobian`): a sample whose solve fails at this
            # step has zero rows there and leaves the step, where reverse mode through
            # its solve would give NaN (`solve`) to every parameter it shares.
            jac_k, (r_k, _, new_guess, ok_k) = _jacobian(
                system, plist, keep, zj, inputs, guess, measured, weights, steps
            )
            rows = jnp.repeat(jnp.asarray(ok_k, zj.dtype), 3)
            r_k = r_k * rows
            val_ = 0.5 * jnp.sum(r_k**2) / n
            gz = (jac_k.T @ r_k) / n
            guess = jnp.where(jnp.asarray(ok_k)[:, None], new_guess, guess)
            upd, state = opt.update(gz * mask, state, zj)
            zj = zj + upd * mask
            iterations = it + 1
            elapsed = time.perf_counter() - t_start
            history.append((it + 1, float(val_) * n, 0.0, elapsed))
            if it % 5 == 0:
                log(f"  step {it + 1}: cost {float(val_) * n:.4e} m^2, {elapsed:.1f} s")
            if time_limit is not None and elapsed > time_limit:
                break
        z = np.asarray(zj)
        jac, (r, pred, guess, ok) = _jacobian(system, plist, keep, zj, inputs, guess, measured, weights, steps)
        jac, r = np.asarray(jac), np.asarray(r)
    else:
        raise ValueError(f"method must be 'lm', 'optimistix' or 'optax', got {method!r}.")

    # Standard errors by the delta method, over the fitted entries.
    js = jac[:, sidx]
    m_eff = 3 * int((weights > 0).sum())
    dof = max(m_eff - sidx.size, 1)
    s2 = float(np.sum(r**2)) / dof
    cov_s = s2 * np.linalg.pinv(js.T @ js)
    cov = np.zeros((total, total))
    cov[np.ix_(sidx, sidx)] = cov_s
    fitted = _apply(system, plist, jnp.asarray(z), keep)
    values, initial, std = {}, {}, {}
    i = 0
    for j, p in enumerate(plist):
        nn = sizes[j]
        initial[p.name] = np.asarray(p.x0)
        zz = jnp.asarray(z[i : i + nn])
        dxdz = np.asarray(jax.jacfwd(lambda q, p=p: p.value(q).ravel())(zz))
        values[p.name] = np.asarray(p.value(zz))
        var = np.einsum("ij,jk,ik->i", dxdz, cov[i : i + nn, i : i + nn], dxdz)
        se = np.sqrt(np.maximum(var, 0.0))
        se[~sel[i : i + nn]] = np.nan
        std[p.name] = se.reshape(p.shape)
        i += nn
    pred = np.asarray(pred)
    ok = np.asarray(ok)
    result_val = None
    pred_val = ok_val = None
    per = {"train": _per_pattern(pred, measured, patterns, ok)}
    if val is not None:
        vin, vmeas = val
        vmeas = np.asarray(vmeas, float)
        pred_val, ok_val = predict_chunked(system, plist, keep, z, vin, n, steps)
        pred_val, ok_val = np.asarray(pred_val), np.asarray(ok_val)
        result_val = 1e3 * aligned_rmse(pred_val[ok_val], vmeas[ok_val])
        per["val"] = _per_pattern(pred_val, vmeas, val_patterns, ok_val)
    good = ok & (weights > 0) if loss == "linear" else ok
    res = CalibrationResult(
        system=fitted,
        values=values,
        initial=initial,
        std_errors=std,
        unidentifiable=unidentifiable,
        train_rmse_mm=1e3 * aligned_rmse(pred[good], measured[good]),
        train_rmse_raw_mm=1e3 * rmse(pred[good], measured[good]),
        val_rmse_mm=result_val,
        per_pattern_mm=per,
        predicted_train=pred,
        predicted_val=pred_val,
        converged_train=ok,
        converged_val=ok_val,
        history=history,
        seconds=time.perf_counter() - t_start,
        num_iterations=iterations,
    )
    log(res.summary())
    return res
