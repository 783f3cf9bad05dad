"""Env physics throughput against raw MuJoCo on the same scene and the same motion.

The env runs a seeded random-twist episode through ``env.step`` (25 physics steps per control
step) while the actuator controls it sends are recorded; then raw ``mujoco.mj_step`` replays
those controls on the env's own model from the same initial state. Prints both physics
steps/s and their ratio. Target: ratio >= 0.7.

    uv run python benchmarks/env_step.py [--steps 4000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import mujoco
import numpy as np

import fabco_envs


def measure(env_id: str, steps: int) -> tuple[float, float]:
    """(env physics steps/s, raw mj_step steps/s) over the same ``steps`` control steps."""
    env = gym.make(env_id, reset_noise_scale=0.0)
    base = env.unwrapped
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.15, 0.15, (steps, 6)).astype(np.float32)
    actions[:, 2] = np.abs(actions[:, 2])  # drift upward, out of the vial and off the table
    env.reset(seed=0)
    initial = mujoco.MjData(base.model)
    mujoco.mj_copyData(initial, base.model, base.data)
    controls = np.empty((steps, base.model.nu))
    start = time.perf_counter()
    for i, action in enumerate(actions):
        _, _, terminated, truncated, _ = env.step(action)
        controls[i] = base.data.ctrl
        if terminated or truncated:
            env.reset(seed=0)
    env_time = time.perf_counter() - start

    model, data = base.model, mujoco.MjData(base.model)
    mujoco.mj_copyData(data, model, initial)
    start = time.perf_counter()
    for ctrl in controls:
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data, nstep=base.frame_skip)
    raw_time = time.perf_counter() - start
    physics_steps = steps * base.frame_skip
    return physics_steps / env_time, physics_steps / raw_time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000, help="control steps per run")
    parser.add_argument("--repeats", type=int, default=3, help="runs; the best is reported")
    args = parser.parse_args()
    print(f"{'env':26s} {'raw mj_step/s':>14s} {'env physics/s':>14s} {'ratio':>6s}")
    for env_id in fabco_envs.ENV_IDS:
        runs = [measure(env_id, args.steps) for _ in range(args.repeats)]
        wrapped, raw = max(r[0] for r in runs), max(r[1] for r in runs)
        print(f"{env_id:26s} {raw:14,.0f} {wrapped:14,.0f} {wrapped / raw:6.2f}")


if __name__ == "__main__":
    main()
