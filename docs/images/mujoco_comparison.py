"""Draws docs/images/mujoco_comparison.png (docs/export.md): rao2021's static shape in
MuJoCo (the model of `jaxcontinuum.export.to_mjcf`) against `jaxcontinuum.solve`, and the
error against the number of links. Run from the repository root:
`python docs/images/mujoco_comparison.py` (needs mujoco and scipy)."""

import jax

jax.config.update("jax_enable_x64", True)

from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from scipy.optimize import root  # noqa: E402

import jaxcontinuum as jc  # noqa: E402
from jaxcontinuum.export import to_mjcf  # noqa: E402

CASES = {"tendon 1 at 2 N": [2.0, 0, 0, 0, 0, 0], "tendons 2 (1 N) and 6 (0.5 N)": [0, 1.0, 0, 0, 0, 0.5]}
LINKS = (1, 2, 4, 8)


def statics(model, tensions):
    """Joint forces (springs, tendon actuators, gravity) in balance, solved with SciPy."""
    data = mujoco.MjData(model)
    data.ctrl[:] = tensions

    def forces(dq):
        data.qpos[:] = model.qpos0
        mujoco.mj_integratePos(model, data.qpos, dq, 1.0)
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        return data.qfrc_passive + data.qfrc_actuator - data.qfrc_bias

    forces(root(forces, np.zeros(model.nv), method="hybr", tol=1e-13).x)
    return data


def main():
    robot = jc.presets.rao2021()
    length = float(robot.length)
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    shape_ax, error_ax = fig.subplots(1, 2)
    for (label, tensions), color in zip(CASES.items(), ("C0", "C1")):
        sol = jc.solve(robot, jc.RodLoads(np.asarray(tensions)))
        nodes = np.asarray(sol.outputs.node_positions) * 1e3
        disks = np.asarray(sol.outputs.disk_frames)[:, :3, 3]
        # The plane of the base axis and the tip: lateral = towards the tip's x-y position.
        towards = nodes[-1, :2] / np.linalg.norm(nodes[-1, :2])
        shape_ax.plot(nodes[:, :2] @ towards, nodes[:, 2], color=color, lw=2, label=f"jaxcontinuum: {label}")
        errors = []
        for links in LINKS:
            model = mujoco.MjModel.from_xml_string(to_mjcf(robot, links_per_gap=links))
            data = statics(model, tensions)
            ids = [model.body(f"disk_{k}").id for k in range(robot.num_disks)]
            errors.append(np.linalg.norm(data.xpos[ids] - disks, axis=-1).max() / length * 100)
            if links == 1:
                p = data.xpos[ids] * 1e3
                shape_ax.plot(
                    p[:, :2] @ towards, p[:, 2], "o", mfc="none", color=color, ms=5, label="MuJoCo, 1 link per disk"
                )
            print(f"{label}: {links} link(s) per disk spacing: largest disk error {errors[-1]:.4f} % of L")
        error_ax.loglog(LINKS, errors, "o-", color=color, label=label)
    ref = np.asarray(LINKS, float)
    error_ax.loglog(ref, errors[0] * ref[0] ** 2 / ref**2, "k--", lw=0.8, label="1 / links$^2$")
    shape_ax.set_xlabel("lateral, towards the tip [mm]")
    shape_ax.set_ylabel("z [mm]")
    shape_ax.set_aspect("equal")
    shape_ax.set_xlim(-10, 260)
    shape_ax.legend(fontsize="x-small", loc="lower right")
    shape_ax.set_title("rao2021: rod model and MuJoCo chain")
    error_ax.set_xticks(LINKS, [str(n) for n in LINKS])
    error_ax.minorticks_off()
    error_ax.set_xlabel("links per disk spacing")
    error_ax.set_ylabel("largest disk position error [% of length]")
    error_ax.legend(fontsize="small")
    error_ax.set_title("MuJoCo statics against jc.solve")
    fig.savefig(Path(__file__).with_suffix(".png"), dpi=110)


if __name__ == "__main__":
    main()
