"""``fabco-preview``: roll the robot along a feasible scripted path in both tasks.

Prints what happened in each task and writes a rendered PNG of the final frame, so a new
user can see the envs work (and headless rendering with ``MUJOCO_GL=egl``).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402

from fabco_envs import TASKS, TrackingPolicy  # noqa: E402


def preview(env_id: str, output_dir: Path, seed: int = 0) -> dict:
    """Track the task's feasible reference; save the last frame; return the final info."""
    env = gym.make(env_id, render_mode="rgb_array", width=480, height=360)
    policy = TrackingPolicy(TASKS[env_id].feasible_reference())
    obs, info = env.reset(seed=seed)
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(policy(obs.astype(float)))
        steps += 1
    image = output_dir / f"{env_id.split('/')[-1]}.png"
    plt.imsave(image, env.render())
    env.close()
    return {"steps": steps, "seconds": steps * env.unwrapped.dt, "image": image, **info}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="fabco-preview", description=__doc__.splitlines()[0])
    parser.add_argument("--output-dir", type=Path, default=Path("outputs/preview"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    args.output_dir.mkdir(parents=True, exist_ok=True)
    for env_id in TASKS:
        result = preview(env_id, args.output_dir, args.seed)
        flags = {k: v for k, v in result.items() if k not in ("steps", "seconds", "image")}
        print(f"{env_id}: {result['steps']} steps ({result['seconds']:.2f} s) {flags}")
        print(f"  rendered: {result['image']}")


if __name__ == "__main__":
    main()
