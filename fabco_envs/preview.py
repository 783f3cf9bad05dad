"""Roll the robot along a feasible scripted path in a task (what ``fabco-preview`` shows).

:func:`preview` tracks a task's feasible reference, returns what happened and writes a
rendered PNG of the final frame, so a new user can see the envs work (and headless
rendering, e.g. with ``MUJOCO_GL=egl``). The command line is
:mod:`fabco_pipelines.preview_cli`.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
from matplotlib.image import imsave

from fabco_envs import TASKS, TrackingPolicy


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
    imsave(image, env.render())
    env.close()
    return {"steps": steps, "seconds": steps * env.unwrapped.dt, "image": image, **info}
