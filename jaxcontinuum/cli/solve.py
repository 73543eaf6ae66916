"""`jaxcontinuum solve ROBOT --input CASES.json --output RESULTS.json [--jacobian]`."""

import json
import sys
import textwrap
import time

import equinox as eqx
import jax
import jax.flatten_util
import jax.tree_util as jtu
import numpy as np

from .._batch import compiled_chunk_size, host_arrays, solve_batch
from .._jacobian import actuation_jacobian
from .._scheduling import check_workers
from ._adapters import ADAPTERS, CaseActuation
from ._args import add_batching, add_robot, fill, UNITS
from ._errors import MAX_ERRORS, PROG, UsageError
from ._io import actuation, AtomicFile, format_seconds, json_array, json_float, read_cases, robot as robot_of


def _jacobians(robot, preset, cases, sol, chunk_size):
    """d tip position / d (the adapter's jacobian key), `(count, 3, size)`, by the
    implicit function theorem at the solved equilibria `sol`: the actuation Jacobian
    `jc.actuation_jacobian` times d phi / d key, the derivative of the case's actuation
    (chain rule, with phi flattened as `actuation_jacobian` flattens it)."""
    key = preset.jacobian_key
    count = np.shape(sol.value)[0]
    size = compiled_chunk_size(count, chunk_size)
    out = []
    model = host_arrays(robot)
    for lo in range(0, count, size):
        hi = min(lo + size, count)
        idx = np.minimum(np.arange(lo, lo + size), hi - 1)  # pad with the last case
        chunk = {k: v[idx] for k, v in cases.items()}
        part = jtu.tree_map(lambda x, idx=idx: np.asarray(x)[idx], sol)
        jac = np.asarray(_jacobian_chunk(model, preset.name, key, chunk, part))
        out.append(jac[: hi - lo])
    return np.concatenate(out)


@eqx.filter_jit
def _jacobian_chunk(robot, name, key, chunk, sol):
    tip = ADAPTERS[name].tip_position

    def one(case, sol):
        others = {k: v[None] for k, v in case.items() if k != key}
        phi_of = CaseActuation(name, key, robot, others)
        phi = phi_of(case[key])
        dphi = jax.jacfwd(lambda x: jax.flatten_util.ravel_pytree(phi_of(x))[0])(case[key])
        return actuation_jacobian(robot, sol, phi, tip) @ dphi

    return jax.vmap(one)(chunk, sol)


def run(args) -> int:
    robot, preset, label = robot_of(args.robot)
    if args.jacobian and (preset.tip_position is None or preset.jacobian_key is None):
        raise UsageError(f"{label} has no tip position to differentiate; --jacobian is not available.")
    num, cases = read_cases(args.input, robot, preset, label)
    phi = actuation(robot, preset, cases, label) if num else None
    start = time.perf_counter()
    with AtomicFile(args.output) as out:
        results = []
        if num:
            size = compiled_chunk_size(num, args.chunk_size, check_workers(args.workers))
            print(
                f"Solving {num} case(s) of {label} (batches of {size}; the first compiles, which takes a while)...",
                flush=True,
            )
            sol = solve_batch(robot, phi, chunk_size=args.chunk_size, workers=args.workers)
            report = {k: np.asarray(v) for k, v in preset.report(robot, sol.outputs).items()}
            converged = np.asarray(sol.converged)
            jac = None
            if args.jacobian:
                print("Differentiating the tip positions (implicit function theorem)...", flush=True)
                jac = _jacobians(robot, preset, cases, sol, args.chunk_size)
            for i in range(num):
                entry = {k: json_array(v[i]) for k, v in report.items()}
                entry["converged"] = bool(converged[i])
                entry["residual"] = json_float(sol.residual[i])
                entry["iterations"] = int(sol.num_steps[i])
                if jac is not None:
                    # A Jacobian at a point that is not an equilibrium means nothing.
                    entry["jacobian"] = json_array(jac[i] if converged[i] else np.full_like(jac[i], np.nan))
                results.append(entry)
        json.dump({"robot": label, "results": results}, out, indent=2, allow_nan=False)
        out.write("\n")
    elapsed = time.perf_counter() - start
    if not num:
        print(f"{label}: no cases; wrote {args.output}")
        return 0
    failed = [i for i, r in enumerate(results) if not r["converged"]]
    print(f"{label}: {num - len(failed)}/{num} case(s) converged in {format_seconds(elapsed)}; wrote {args.output}")
    if failed:
        listed = ", ".join(map(str, failed[:MAX_ERRORS])) + (", ..." if len(failed) > MAX_ERRORS else "")
        print(
            f"{PROG} solve: warning: {len(failed)} case(s) did not converge (cases {listed}); "
            'they are in the results with "converged": false.',
            file=sys.stderr,
        )
    return 0


def _case_lines(preset) -> str:
    lines = []
    width = max(len(k.name) for k in preset.case_keys)
    for k in preset.case_keys:
        size = "" if callable(k.size) else (" 1 number" if k.scalar else f" {k.size} values")
        extra = "required" if k.default is None else f"optional, default {k.default:g}"
        if k.minimum is not None:
            extra += f", >= {k.minimum:g}"
        lines.append(f"    {k.name:<{width}} [{k.unit}]{size}: {k.help} ({extra})")
    return "\n".join(lines)


def _epilog() -> str:
    blocks = []
    for name in sorted(ADAPTERS):
        p = ADAPTERS[name]
        report = textwrap.indent(p.report_help, "    ")
        blocks.append(f"  {name}: case keys\n{_case_lines(p)}\n  {name}: result keys\n{report}")
    return (
        'CASES.json:  {"cases": [{KEY: VALUE, ...}, ...]} with the keys of the robot:\n\n'
        + "\n\n".join(blocks)
        + """

  A robot file uses the keys of its `kind`. Every case is checked before solving; any
  error exits with status 2 and writes nothing.

RESULTS.json (cases in input order):
  {"robot": ROBOT,
   "results": [{<the robot's result keys above>,
                "converged":  true/false (false: numbers are the last iterate)
                "residual":   inf-norm of the dimensionless residual (null if not finite)
                "iterations": solver iterations, all attempts
                "jacobian":   with --jacobian: d tip_position / d <the robot's actuation
                              key>, 3 rows [m per unit of the key]; null if not converged},
               ...]}
  Written to a temporary file and renamed, so RESULTS.json is never half-written.

"""
        + UNITS
    )


def add_parser(sub, fmt) -> None:
    p = sub.add_parser(
        "solve",
        help="solve the equilibria of load cases from a JSON file",
        description=fill(
            "Solve the equilibrium of every load case in CASES.json (actuations and "
            "loads, keys per robot below) in batched, compiled solves, and write tip poses "
            "and disk positions [m] to RESULTS.json."
        ),
        epilog=_epilog(),
        formatter_class=fmt,
    )
    add_robot(p)
    p.add_argument("--input", "-i", required=True, metavar="CASES.json", help="the load cases")
    p.add_argument("--output", "-o", required=True, metavar="RESULTS.json", help="where to write the results")
    add_batching(p, 256, "cases per compiled batch")
    p.add_argument(
        "--jacobian",
        action="store_true",
        help="add each case's actuation Jacobian d tip_position / d actuation [m per unit] (implicit function theorem)",
    )
    p.set_defaults(run=run)
