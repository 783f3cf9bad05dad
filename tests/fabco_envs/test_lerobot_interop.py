"""LeRobot's own tools on FABCO data and envs: dataset viz, ACT training, evaluation.

The command lines, as run here (``OUT``, ``ROOT``, ``CKPT``, ``EVAL`` are folders;
``fabco/test-demos`` is the dataset's repo id, read from ``ROOT`` without a Hub)::

    lerobot-dataset-viz --repo-id fabco/test-demos --root ROOT --episode-index 0 \\
        --save 1 --output-dir OUT --num-workers 0

    lerobot-train --dataset.repo_id=fabco/test-demos --dataset.root=ROOT \\
        --policy.type=act --policy.push_to_hub=false --policy.device=cpu \\
        --policy.chunk_size=8 --policy.n_action_steps=8 \\
        --policy.dim_model=64 --policy.dim_feedforward=128 --policy.n_heads=4 \\
        --policy.n_encoder_layers=1 --policy.n_vae_encoder_layers=1 \\
        --steps=3 --batch_size=2 --save_freq=3 --num_workers=0 --output_dir=OUT

    lerobot-eval --policy.path=OUT/checkpoints/last/pretrained_model \\
        --env.type=fabco --env.discover_packages_path=fabco_envs \\
        --env.task=PegInsertion-v0 --env.episode_length=20 \\
        --eval.n_episodes=1 --eval.batch_size=1 --policy.device=cpu --output_dir=EVAL

(and the same ``lerobot-eval`` with ``--env.task=PegInsertionArm-v0``, the arm)

(the ``--policy.dim_*``/``n_*_layers`` flags only make the test model small; the real study
drops them). ``lerobot-dataset-viz`` needs ``rerun-sdk`` (lerobot's ``viz`` extra) and
``lerobot-train`` needs ``accelerate`` (lerobot's ``training`` extra); without them those
tests skip. ``--env.type=fabco`` is :class:`fabco_envs.lerobot_env.FabcoEnv`, registered when
lerobot imports ``fabco_envs``' submodules for ``--env.discover_packages_path``. All runs are
offline (``HF_HUB_OFFLINE=1``) with ``HF_HOME``/``HF_LEROBOT_HOME`` in a temporary folder.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from support.dataset_factory import make_fabco_dataset

REPO = "fabco/test-demos"
BIN = Path(sys.executable).parent
ACT_FLAGS = [
    "--policy.type=act",
    "--policy.push_to_hub=false",
    "--policy.device=cpu",
    "--policy.chunk_size=8",
    "--policy.n_action_steps=8",
    "--policy.dim_model=64",
    "--policy.dim_feedforward=128",
    "--policy.n_heads=4",
    "--policy.n_encoder_layers=1",
    "--policy.n_vae_encoder_layers=1",
]
needs_rerun = pytest.mark.skipif(
    importlib.util.find_spec("rerun") is None,
    reason="rerun-sdk is not installed (lerobot's `viz` extra): lerobot-dataset-viz needs it",
)
needs_accelerate = pytest.mark.skipif(
    importlib.util.find_spec("accelerate") is None,
    reason="accelerate is not installed (lerobot's `training` extra): lerobot-train needs it",
)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("lerobot")


@pytest.fixture(scope="module")
def demos(workdir: Path) -> Path:
    """A FABCO demonstration dataset of two episodes (30 and 25 frames)."""
    return make_fabco_dataset(workdir / "demos", REPO, lengths=(30, 25))


def lerobot(command: str, args: list[str], workdir: Path) -> subprocess.CompletedProcess[str]:
    """Run a lerobot console script offline, with its Hugging Face homes under ``workdir``."""
    env = {
        **os.environ,
        "HF_HUB_OFFLINE": "1",
        "HF_HOME": str(workdir / "hf_home"),
        "HF_LEROBOT_HOME": str(workdir / "lerobot_home"),
        "HF_HUB_DISABLE_TELEMETRY": "1",
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }
    result = subprocess.run(
        [str(BIN / command), *args],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=workdir,
    )
    assert result.returncode == 0, f"{command} failed:\n{result.stderr[-4000:]}"
    return result


@pytest.fixture(scope="module")
def act_checkpoint(demos: Path, workdir: Path) -> Path:
    """lerobot's ACT trained for 3 steps on the FABCO dataset: the last checkpoint's folder."""
    if importlib.util.find_spec("accelerate") is None:
        pytest.skip("accelerate is not installed (lerobot's `training` extra)")
    out = workdir / "train"
    lerobot(
        "lerobot-train",
        [
            f"--dataset.repo_id={REPO}",
            f"--dataset.root={demos}",
            *ACT_FLAGS,
            "--steps=3",
            "--batch_size=2",
            "--save_freq=3",
            "--num_workers=0",
            f"--output_dir={out}",
        ],
        workdir,
    )
    return out / "checkpoints" / "last" / "pretrained_model"


@needs_rerun
def test_lerobot_dataset_viz_saves_a_rerun_recording(demos: Path, workdir: Path) -> None:
    out = workdir / "viz"
    lerobot(
        "lerobot-dataset-viz",
        [
            *("--repo-id", REPO, "--root", str(demos), "--episode-index", "0"),
            *("--save", "1", "--output-dir", str(out), "--num-workers", "0"),
        ],
        workdir,
    )

    recordings = list(out.glob("*.rrd"))
    assert len(recordings) == 1 and recordings[0].stat().st_size > 0


@needs_accelerate
def test_lerobot_act_trains_on_a_fabco_dataset(act_checkpoint: Path) -> None:
    assert (act_checkpoint / "model.safetensors").stat().st_size > 0
    config = json.loads((act_checkpoint / "config.json").read_text())
    assert config["type"] == "act" and config["chunk_size"] == 8
    assert config["input_features"] == {
        "observation.state": {"type": "STATE", "shape": [6]},
        "observation.environment_state": {"type": "ENV", "shape": [3]},
    }
    assert config["output_features"] == {"action": {"type": "ACTION", "shape": [6]}}


@needs_accelerate
def test_lerobot_eval_runs_act_on_a_fabco_env(act_checkpoint: Path, workdir: Path) -> None:
    """On the arm, without the discover flag (lerobot imports ``lerobot_env_fabco``); the
    flag and the v0 env are run by ``test_lerobot_train_then_lerobot_eval``."""
    task = "PegInsertionArm-v0"
    out = workdir / f"eval_{task}"
    lerobot(
        "lerobot-eval",
        [
            f"--policy.path={act_checkpoint}",
            "--env.type=fabco",
            f"--env.task={task}",
            "--env.episode_length=20",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            "--policy.device=cpu",
            f"--output_dir={out}",
        ],
        workdir,
    )

    overall = json.loads((out / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 1
    assert 0.0 <= overall["pc_success"] <= 100.0


def test_import_fabco_envs_does_not_import_lerobot() -> None:
    code = "import sys, fabco_envs; print(sorted(m for m in sys.modules if 'lerobot' in m))"
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )

    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip() == "[]"


def test_lerobot_plugin_discovery_registers_the_fabco_env_config() -> None:
    from lerobot.configs.parser import load_plugin
    from lerobot.envs.configs import EnvConfig

    load_plugin("fabco_envs")

    from fabco_envs.lerobot_env import FabcoEnv

    assert EnvConfig.get_choice_class("fabco") is FabcoEnv
    assert FabcoEnv(task="fabco/CircleTracing-v0").gym_id == "fabco/CircleTracing-v0"
    with pytest.raises(ValueError, match="unknown FABCO task"):
        FabcoEnv(task="PushT-v0")
    with pytest.raises(ValueError, match="obs_type"):
        FabcoEnv(obs_type="pose")


@pytest.mark.parametrize("obs_type", ["environment_state_agent_pos", "pixels_agent_pos"])
def test_fabco_env_config_gives_what_lerobot_policies_read(obs_type: str) -> None:
    from lerobot.envs import env_to_policy_features, make_env
    from lerobot.envs.utils import NEW_ROLLOUT_OPTION, preprocess_observation

    from fabco_envs.lerobot_env import FabcoEnv

    cfg = FabcoEnv(
        task="CircleTracing-v0",
        episode_length=3,
        obs_type=obs_type,
        observation_width=64,
        observation_height=48,
    )
    envs = make_env(cfg, n_envs=2)
    vec = envs["fabco"][0]
    try:
        observation, _ = vec.reset(seed=[0, 1], options={NEW_ROLLOUT_OPTION: True})
        batch = preprocess_observation(observation)
        features = env_to_policy_features(cfg)
        expected = {"action", "observation.state", "observation.environment_state"}
        if obs_type == "pixels_agent_pos":
            expected.add("observation.images.front")
            assert features["observation.images.front"].shape == (3, 48, 64)
            assert batch["observation.images.front"].shape == (2, 3, 48, 64)
        assert set(features) == expected
        assert batch["observation.state"].shape == (2, 6)
        assert batch["observation.environment_state"].shape == (2, 3)
        assert vec.call("_max_episode_steps") == (3, 3)
        for _ in range(3):
            observation, _, terminated, truncated, info = vec.step(np.zeros((2, 6), np.float32))
        assert np.all(terminated | truncated)
        assert "is_success" in info["final_info"]
        assert vec.envs[0].render().shape == (48, 64, 3)
    finally:
        vec.close()
    assert isinstance(vec, gym.vector.SyncVectorEnv)
