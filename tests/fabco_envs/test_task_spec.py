"""A task is one spec: a third task defined in this module alone runs the whole pipeline.

The toy task reuses the circle scene's MJCF (table, no obstacles) with its own workspace,
start, target and success rule, and registers itself with :func:`fabco_envs.register_task`.
Nothing outside this module knows it exists: robot data, dynamics training, a scripted
recording session, policy training, evaluation and the figures find everything through
its spec.
"""

from __future__ import annotations

import json
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import fabco_envs
from fabco_demonstrators.simulated import SimulatedDemonstrator
from fabco_envs.scene import scene_boxes
from fabco_envs.task_env import FabcoTaskEnv
from fabco_envs.tasks import TaskSpec, register_task, task_spec
from fabco_envs.tracking import ReferenceTrajectory
from fabco_pipelines.recording import record_session
from fabco_pipelines.workflows import (
    evaluate_policy_dir,
    train_dynamics_models,
    train_policy_from_dataset,
)

TOY_ID = "fabco/ToyReach-v0"
TARGET = np.array([-0.05, 0.0, 0.05])
REACHED = 0.01
"""The tip counts as at the target within this distance (m)."""


class ToyReachEnv(FabcoTaskEnv):
    """Move the tip from (0.05, 0, 0.02) to within 10 mm of (-0.05, 0, 0.05), staying in a
    200 x 200 x 150 mm workspace."""

    scene_file = "circle_tracing.xml"
    workspace_low = np.array([-0.1, -0.1, 0.0])
    workspace_high = np.array([0.1, 0.1, 0.15])
    initial_pose = np.array([0.05, 0.0, 0.02, 0.0, 0.0, 0.0])
    target = TARGET

    def _reset_task(self, options: dict[str, Any]) -> None:
        self._reached = False

    def _update_task(self) -> tuple[bool, bool]:
        self._reached = bool(np.linalg.norm(self._pose[:3] - TARGET) <= REACHED)
        success = self._reached and not self._violated
        return success, success or (self.mode == "robot" and self._violated)

    def _task_info(self) -> dict[str, Any]:
        return {"reached": self._reached}


def feasible_reference(speed: float = 0.08) -> ReferenceTrajectory:
    """Up, across and onto the target, then a short hold there."""
    start = ToyReachEnv.initial_pose
    waypoints = np.array(
        [start, [0.05, 0.0, 0.06, 0, 0, 0], [*TARGET, 0, 0, 0], [*TARGET, 0, 0, 0]]
    )
    return ReferenceTrajectory.through(waypoints, speed=speed, min_segment=0.4)


def scripted_poses(rng: np.random.Generator, fps: float) -> np.ndarray:
    return feasible_reference(speed=rng.uniform(0.06, 0.1)).sample(fps)


SPEC = register_task(
    TaskSpec(
        name="toy",
        env_id=TOY_ID,
        entry_point=f"{__name__}:ToyReachEnv",
        max_episode_steps=120,
        text="move the peg tip onto the target",
        seed_code=99,
        feasible_reference=feasible_reference,
        scripted_poses=scripted_poses,
    )
)


def test_the_toy_task_is_a_registered_gymnasium_env() -> None:
    assert task_spec("toy") is SPEC and task_spec(TOY_ID) is SPEC
    assert TOY_ID in fabco_envs.task_ids()
    env = gym.make(TOY_ID)
    check_env(env.unwrapped, skip_render_check=True)
    policy = fabco_envs.TrackingPolicy(feasible_reference())
    obs, info = env.reset(seed=0)
    for _ in range(SPEC.max_episode_steps):
        obs, _, terminated, truncated, info = env.step(policy(obs.astype(float)))
        if terminated or truncated:
            break
    env.close()
    assert info["is_success"] and info["reached"]


def test_registering_a_clashing_task_is_refused() -> None:
    clash = TaskSpec(
        name="toy",
        env_id="fabco/Other-v0",
        entry_point=SPEC.entry_point,
        max_episode_steps=10,
        text="",
        seed_code=98,
        feasible_reference=feasible_reference,
        scripted_poses=scripted_poses,
    )
    with pytest.raises(ValueError, match="shares its name or seed code"):
        register_task(clash)
    with pytest.raises(ValueError, match="unknown task 'nope'.*peg"):
        task_spec("nope")


def test_simulated_subjects_name_what_to_use_for_a_task_without_them() -> None:
    with pytest.raises(ValueError, match="no simulated subjects for task 'toy'.*scripted"):
        SimulatedDemonstrator("toy", subject=0)


def test_scene_geometry_comes_from_the_compiled_mjcf() -> None:
    peg = task_spec("peg")
    boxes = {box.name: box for box in scene_boxes(peg)}
    wall = boxes["obstacle"]
    np.testing.assert_allclose(wall.centre, [0.0, 0.0, 0.075])
    np.testing.assert_allclose(wall.half, [0.01, 0.2, 0.075])
    vial_walls = [b for b in scene_boxes(peg) if b.name == "left_vial"]
    assert len(vial_walls) == 4
    assert all(abs(b.centre[0] + 0.15) < 0.01 for b in vial_walls)
    assert scene_boxes(SPEC) == ()


@pytest.mark.slow
def test_record_train_eval_on_a_task_defined_in_one_module(tmp_path) -> None:
    dynamics = train_dynamics_models(
        TOY_ID, tmp_path / "dynamics", episodes=12, epochs=5, seed=0, progress=False
    )
    assert dynamics.report["task"] == TOY_ID
    demos = tmp_path / "demos"
    summaries = record_session(
        TOY_ID,
        "visual",
        "scripted",
        subject=0,
        episodes=4,
        dynamics=tmp_path / "dynamics",
        root=demos,
        progress=False,
    )
    assert [s.success for s in summaries] == [True] * 4
    assert all(s.figure is not None and s.figure.is_file() for s in summaries)
    tasks = (demos / "meta" / "tasks.parquet").read_bytes()
    assert SPEC.text.encode() in tasks
    run = train_policy_from_dataset(demos, tmp_path / "policy", epochs=20, progress=False)
    assert run.report["task"] == TOY_ID
    info = evaluate_policy_dir(
        tmp_path / "policy",
        TOY_ID,
        tmp_path / "eval",
        episodes=2,
        reference_dataset=demos,
        progress=False,
    )
    assert len(info["per_episode"]) == 2
    assert all(e["hausdorff"] is not None for e in info["per_episode"])
    written = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert written["aggregated"]["pc_success"] == info["aggregated"]["pc_success"]
    assert (tmp_path / "eval" / "paths.png").is_file()
