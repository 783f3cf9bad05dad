"""Env throughput against raw MuJoCo on the same scene, the same state and the same controls.

Each env runs three phases through ``env.step`` (25 physics steps per control step):

- ``free``: seeded random twists drifting upward, away from everything;
- ``contact``: the tip pressed down and sideways against the table and, on the peg task, the
  start vial's wall (contacts in almost every substep);
- ``task``: the task's scripted feasible reference tracked by ``TrackingPolicy``.

While the env runs, the controls it sends MuJoCo are recorded (``data.ctrl`` and, on the arm,
the servo setpoints it writes into ``data.act`` each control step), with a copy of the state
at every reset; then raw ``mujoco.mj_step`` replays those controls on the env's own model from
the same states. Printed per phase: both physics steps/s and their ratio (the env's overhead:
rate limiting, IK, checks, observation; the v0 target is >= 0.7, the v1 target >= 0.5), and
the ratio of the median times per control step (robust to a shared machine's scheduling
pauses). For v1 also the controller's time per control step (tracking feedback + mink IK +
scaling; p50/p99)
and the v1/v0 cost per control step on the same phase. Printed, never asserted, and with
``--output`` written as JSON (per env and phase; ``targets`` holds the ratio each version
aims at).

    uv run python benchmarks/env_step.py [--steps 600] [--repeats 3] [--envs v0 v1] \
        [--output results/env_step.json]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

import fabco_envs
from fabco_envs import TrackingPolicy
from fabco_envs.circle_tracing import feasible_reference as circle_reference
from fabco_envs.peg_insertion import feasible_reference as peg_reference
from fabco_pipelines.provenance import write_results

PHASES = ("free", "contact", "task")
TARGETS = {"v0": 0.7, "v1": 0.5}
"""The env's physics steps/s over raw ``mj_step``'s that each version aims at."""


def _phase_policy(env_id: str, phase: str, rng: np.random.Generator) -> Callable:
    """A function ``obs -> action`` for the phase (a fresh one per episode)."""
    if phase == "free":

        def free(_obs: np.ndarray) -> np.ndarray:
            action = rng.uniform(-0.15, 0.15, 6)
            action[2] = abs(action[2])  # drift upward, out of the vial and off the table
            return action

        return free
    if phase == "contact":
        # Down into the table and sideways into the vial wall (peg) or along the table.
        push = np.array([0.1, 0.03, -0.1, 0.0, 0.0, 0.0])
        return lambda _obs: push
    reference = peg_reference() if "Peg" in env_id else circle_reference()
    policy = TrackingPolicy(reference)
    policy.reset()
    return lambda obs: policy(np.asarray(obs, dtype=float))


class _ControlRecorder:
    """Records what the env writes into MuJoCo each control step, and the controller time."""

    def __init__(self, base: gym.Env) -> None:
        self.base = base
        self.arm = hasattr(base, "controller")
        self.controller_times: list[float] = []
        if self.arm:
            controller = base.controller
            for name in ("update", "tracking_feedback", "scaled_velocities"):
                setattr(controller, name, self._timed(getattr(controller, name)))
            self._step_time = 0.0

    def _timed(self, method: Callable) -> Callable:
        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            result = method(*args, **kwargs)
            self._step_time += time.perf_counter() - start
            return result

        return wrapper

    def before_step(self) -> None:
        self._step_time = 0.0

    def after_step(self) -> None:
        if self.arm:
            self.controller_times.append(self._step_time)


def measure_phase(env_id: str, phase: str, steps: int) -> dict[str, float]:
    """Env and raw physics steps/s (and controller times, s) for ``steps`` control steps."""
    env = gym.make(env_id, reset_noise_scale=0.0, max_episode_steps=200)
    base = env.unwrapped
    recorder = _ControlRecorder(base)
    rng = np.random.default_rng(0)
    options = {"initial_pose": [0.15, 0.0, 0.01, 0, 0, 0]} if phase == "contact" else None
    if phase == "contact" and "Circle" in env_id:
        options = {"initial_pose": [0.0, 0.0, 0.01, 0, 0, 0]}
    segments: list[tuple[mujoco.MjData, list]] = []

    def reset() -> np.ndarray:
        obs, _ = env.reset(seed=0, options=options)
        state = mujoco.MjData(base.model)
        mujoco.mj_copyData(state, base.model, base.data)
        segments.append((state, []))
        return obs

    obs = reset()
    policy = _phase_policy(env_id, phase, rng)
    env_times: list[float] = []
    contacts = 0
    act_adr = getattr(base, "_act_adr", None)
    qpos_adr = getattr(base, "_qpos_adr", None)
    for _ in range(steps):
        action = np.asarray(policy(obs), dtype=np.float32)
        setpoint = base.data.qpos[qpos_adr].copy() if act_adr is not None else None
        recorder.before_step()
        start = time.perf_counter()
        obs, _, terminated, truncated, _ = env.step(action)
        env_times.append(time.perf_counter() - start)
        recorder.after_step()
        contacts += base.data.ncon > 0
        segments[-1][1].append((base.data.ctrl.copy(), setpoint))
        if terminated or truncated:
            obs = reset()
            policy = _phase_policy(env_id, phase, rng)

    model = base.model
    data = mujoco.MjData(model)
    raw_times: list[float] = []
    for state, controls in segments:
        mujoco.mj_copyData(data, model, state)
        for ctrl, setpoint in controls:
            start = time.perf_counter()
            if setpoint is not None:
                data.act[act_adr] = setpoint
            data.ctrl[:] = ctrl
            mujoco.mj_step(model, data, nstep=base.frame_skip)
            raw_times.append(time.perf_counter() - start)
    env_time, raw_time = sum(env_times), sum(raw_times)
    env.close()
    physics_steps = steps * base.frame_skip
    times = np.array(recorder.controller_times) if recorder.controller_times else np.zeros(1)
    return {
        "env": physics_steps / env_time,
        "raw": physics_steps / raw_time,
        "step_ms": 1000 * env_time / steps,
        # Medians per control step: robust to the scheduler's pauses on a shared machine.
        "median_ratio": float(np.median(raw_times) / np.median(env_times)),
        "contact_share": contacts / steps,
        "controller_p50_ms": 1000 * float(np.percentile(times, 50)),
        "controller_p99_ms": 1000 * float(np.percentile(times, 99)),
    }


def best_of(env_id: str, phase: str, steps: int, repeats: int) -> dict[str, float]:
    """The best run of ``repeats`` (highest env rate; raw and env rates each at their best)."""
    runs = [measure_phase(env_id, phase, steps) for _ in range(repeats)]
    best = dict(min(runs, key=lambda r: r["step_ms"]))
    best["raw"] = max(r["raw"] for r in runs)
    best["env"] = max(r["env"] for r in runs)
    best["controller_p99_ms"] = min(r["controller_p99_ms"] for r in runs)
    best["controller_p50_ms"] = min(r["controller_p50_ms"] for r in runs)
    best["median_ratio"] = max(r["median_ratio"] for r in runs)
    return best


def measure(env_id: str, steps: int) -> tuple[float, float]:
    """(env physics steps/s, raw mj_step steps/s) over the three phases together."""
    results = [measure_phase(env_id, phase, steps // len(PHASES)) for phase in PHASES]
    env_time = sum(1.0 / r["env"] for r in results)
    raw_time = sum(1.0 / r["raw"] for r in results)
    return len(results) / env_time, len(results) / raw_time


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="control steps per phase and run")
    parser.add_argument("--repeats", type=int, default=3, help="runs; the best is reported")
    parser.add_argument("--envs", nargs="+", default=["v0", "v1"], choices=["v0", "v1"])
    parser.add_argument("--output", type=Path, help="JSON file to write")
    args = parser.parse_args(argv)
    if args.output is not None and args.output.is_dir():
        parser.error(f"--output {args.output} is a folder, not a file")
    ids = {"v0": fabco_envs.ENV_IDS, "v1": fabco_envs.ARM_ENV_IDS}
    print(
        f"{'env':24s} {'phase':8s} {'contact':>7s} {'raw mj_step/s':>14s} {'env physics/s':>14s}"
        f" {'ratio':>6s} {'ratio p50':>9s} {'ms/step':>8s} {'ctrl p50 ms':>11s}"
        f" {'ctrl p99 ms':>11s}"
    )
    step_ms: dict[tuple[str, str], float] = {}
    envs: dict[str, dict] = {}
    for version in args.envs:
        for env_id in ids[version]:
            envs[env_id] = {"version": version, "phases": {}}
            for phase in PHASES:
                r = best_of(env_id, phase, args.steps, args.repeats)
                envs[env_id]["phases"][phase] = r | {"ratio": r["env"] / r["raw"]}
                step_ms[(env_id, phase)] = r["step_ms"]
                ctrl = (
                    f"{r['controller_p50_ms']:11.3f} {r['controller_p99_ms']:11.3f}"
                    if version == "v1"
                    else f"{'-':>11s} {'-':>11s}"
                )
                print(
                    f"{env_id:24s} {phase:8s} {r['contact_share']:7.0%} {r['raw']:14,.0f}"
                    f" {r['env']:14,.0f} {r['env'] / r['raw']:6.2f} {r['median_ratio']:9.2f}"
                    f" {r['step_ms']:8.3f} {ctrl}"
                )
    if set(args.envs) == {"v0", "v1"}:
        print("\nv1 / v0 time per control step, same phase:")
        for v0_id, v1_id in zip(fabco_envs.ENV_IDS, fabco_envs.ARM_ENV_IDS, strict=True):
            ratios = ", ".join(
                f"{phase} {step_ms[(v1_id, phase)] / step_ms[(v0_id, phase)]:.1f}x"
                for phase in PHASES
            )
            print(f"  {v1_id:24s} {ratios}")
    if args.output is not None:
        result = {
            "steps": args.steps,
            "repeats": args.repeats,
            "targets": {v: TARGETS[v] for v in args.envs},
            "envs": envs,
        }
        write_results(args.output, result, "benchmarks/env_step.py", argv)


if __name__ == "__main__":
    main()
