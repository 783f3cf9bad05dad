"""Where the v1 arm reaches, and how fast its tool can move there: the figures of docs/arm.md.

For each task, over horizontal slices of the observation volume (the workspace plus 0.5 m on
every side, above the table), the script solves the arm's inverse kinematics (mink, with the
joint limits, warm-started along each row) for the peg-down pose and for four tilted or turned
tool orientations, and draws how many of the five the arm reaches (tool within 1 mm and 0.01
rad). Where the peg-down pose is reached it also computes the fastest tool speed the joint
velocity limits allow in the worst of the six axis directions (least-norm joint velocities,
``min_i qdot_max_i / |qdot_i|`` per unit tool speed) and draws it against the 0.25 m/s
Cartesian limit. Also renders both v1 scenes at their start pose. Writes docs/figures/*.png.

    MUJOCO_GL=egl uv run python benchmarks/arm_reach.py [--cells 25] [--out docs/figures]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import matplotlib
import mujoco
import numpy as np

import fabco_envs
from fabco_envs.arm import matrix_from_euler
from fabco_envs.task_env import OBSERVATION_MARGIN

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ORIENTATIONS = {
    "peg down": (0.0, 0.0, 0.0),
    "roll +0.5": (0.5, 0.0, 0.0),
    "pitch +0.5": (0.0, 0.5, 0.0),
    "yaw +1.5": (0.0, 0.0, 1.5),
    "yaw -1.5": (0.0, 0.0, -1.5),
}
POSITION_TOLERANCE = 1e-3
ROTATION_TOLERANCE = 1e-2


def _reached(env, q: np.ndarray, pose: np.ndarray) -> bool:
    data = mujoco.MjData(env.model)
    data.qpos[env._qpos_adr] = q
    mujoco.mj_kinematics(env.model, data)
    site = env.model.site("panda/tool").id
    position_error = np.linalg.norm(data.site_xpos[site] - pose[:3])
    target = matrix_from_euler(pose[3:])
    actual = data.site_xmat[site].reshape(3, 3)
    angle = np.arccos(np.clip((np.trace(target.T @ actual) - 1) / 2, -1, 1))
    return bool(position_error < POSITION_TOLERANCE and angle < ROTATION_TOLERANCE)


def worst_direction_speed(env, q: np.ndarray) -> float:
    """Fastest tool speed (m/s) reachable in each of +-x, +-y, +-z at joints ``q``."""
    data = mujoco.MjData(env.model)
    data.qpos[env._qpos_adr] = q
    mujoco.mj_kinematics(env.model, data)
    mujoco.mj_comPos(env.model, data)
    jac = np.zeros((6, env.model.nv))
    mujoco.mj_jacSite(env.model, data, jac[:3], jac[3:], env.model.site("panda/tool").id)
    pinv = np.linalg.pinv(jac[:, env._dof_adr])
    vmax = np.array(env.arm_limits.max_joint_velocity)
    speeds = []
    for axis in range(3):
        twist = np.zeros(6)
        twist[axis] = 1.0
        qdot = pinv @ twist
        speeds.append(float(np.min(vmax / np.maximum(np.abs(qdot), 1e-12))))
    return min(speeds)


def scan(env_id: str, heights: tuple[float, ...], cells: int) -> dict:
    """Reach counts (H, cells, cells) and worst-direction speeds, over x-y slices."""
    env = gym.make(env_id).unwrapped
    low = env.workspace_low[:2] - OBSERVATION_MARGIN
    high = env.workspace_high[:2] + OBSERVATION_MARGIN
    xs, ys = np.linspace(low[0], high[0], cells), np.linspace(low[1], high[1], cells)
    counts = np.zeros((len(heights), cells, cells))
    speed = np.full((len(heights), cells, cells), np.nan)
    controller = env.controller
    for h, z in enumerate(heights):
        for name, euler in ORIENTATIONS.items():
            start = env._home
            for j, y in enumerate(ys):
                q_row = start
                for i, x in enumerate(xs):
                    pose = np.array([x, y, z, *euler])
                    q, _ = controller.solve_pose(env.data, pose, q_row, iterations=60)
                    if _reached(env, q, pose):
                        counts[h, j, i] += 1
                        q_row = q
                        if name == "peg down":
                            speed[h, j, i] = worst_direction_speed(env, q)
                    else:
                        q_row = env._home
    env.close()
    return {"xs": xs, "ys": ys, "counts": counts, "speed": speed, "env": env}


def plot(env_id: str, result: dict, heights: tuple[float, ...], out: Path) -> list[Path]:
    env = result["env"]
    extent = [result["xs"][0], result["xs"][-1], result["ys"][0], result["ys"][-1]]
    wl, wh = env.workspace_low, env.workspace_high
    base = env.arm_base_pos
    name = env_id.split("/")[1].split("-")[0].lower()
    paths = []
    for kind in ("reach", "speed"):
        fig, axes = plt.subplots(1, len(heights), figsize=(4.2 * len(heights), 3.8))
        for h, (ax, z) in enumerate(zip(np.atleast_1d(axes), heights, strict=True)):
            if kind == "reach":
                image = ax.imshow(
                    result["counts"][h],
                    origin="lower",
                    extent=extent,
                    vmin=0,
                    vmax=len(ORIENTATIONS),
                    cmap="viridis",
                )
                label = f"orientations reached (of {len(ORIENTATIONS)})"
            else:
                image = ax.imshow(
                    result["speed"][h], origin="lower", extent=extent, vmin=0, cmap="magma"
                )
                ax.contour(
                    result["xs"],
                    result["ys"],
                    result["speed"][h],
                    levels=[0.25],
                    colors="cyan",
                    linewidths=1,
                )
                label = "worst-direction tool speed (m/s); cyan: 0.25"
            ax.add_patch(
                plt.Rectangle(
                    (wl[0], wl[1]),
                    wh[0] - wl[0],
                    wh[1] - wl[1],
                    fill=False,
                    edgecolor="white",
                    linewidth=1.5,
                )
            )
            ax.plot(base[0], base[1], "r^", markersize=8)
            ax.set_title(f"{env_id}, tip z = {z:.2f} m", fontsize=9)
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
            fig.colorbar(image, ax=ax, fraction=0.046, label=label)
        fig.tight_layout()
        path = out / f"arm_{kind}_{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def render_scene(env_id: str, out: Path) -> Path:
    env = gym.make(env_id, render_mode="rgb_array", width=640, height=480)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    name = env_id.split("/")[1].split("-")[0].lower()
    path = out / f"arm_scene_{name}.png"
    plt.imsave(path, frame)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=25, help="grid cells per axis")
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    heights = (0.02, 0.2)
    for env_id in fabco_envs.ARM_ENV_IDS:
        print(render_scene(env_id, args.out))
        result = scan(env_id, heights, args.cells)
        for path in plot(env_id, result, heights, args.out):
            print(path)
        env = result["env"]
        inside = (
            (result["xs"][None, :] >= env.workspace_low[0])
            & (result["xs"][None, :] <= env.workspace_high[0])
            & (result["ys"][:, None] >= env.workspace_low[1])
            & (result["ys"][:, None] <= env.workspace_high[1])
        )
        for h, z in enumerate(heights):
            counts, speed = result["counts"][h], result["speed"][h]
            print(
                f"{env_id} z={z:.2f}: all {len(ORIENTATIONS)} orientations reached at"
                f" {np.mean(counts[inside] == len(ORIENTATIONS)):.0%} of workspace cells,"
                f" {np.mean(counts == len(ORIENTATIONS)):.0%} of the observation slice;"
                f" peg-down reached at {np.mean(~np.isnan(speed[inside])):.0%} of workspace cells;"
                f" worst-direction speed in the workspace {np.nanmin(speed[inside]):.2f}"
                f"-{np.nanmax(speed[inside]):.2f} m/s"
            )


if __name__ == "__main__":
    main()
