"""FABCO's policies inside LeRobot: ``--policy.type=fabco_chunking`` and ``--policy.type=act_fpl``.

The command lines, as run here (``ROOT`` is a FABCO dataset the test records, ``OUT``,
``EVAL`` folders)::

    lerobot-train --dataset.repo_id=fabco/test-demos --dataset.root=ROOT \\
        --policy.type=fabco_chunking \\
        --policy.push_to_hub=false --policy.device=cpu \\
        --steps=4 --batch_size=8 --save_freq=4 --num_workers=0 --output_dir=OUT

    lerobot-eval --policy.path=OUT/checkpoints/last/pretrained_model \\
        --env.type=fabco --env.task=PegInsertion-v0 \\
        --env.episode_length=20 --eval.n_episodes=1 --eval.batch_size=1 \\
        --policy.device=cpu --output_dir=EVAL

lerobot finds the plugins because the README's set-up installs the ``lerobot_policy_fabco``
and ``lerobot_env_fabco`` distributions; ``act_fpl``'s run passes the discover flags
(``--policy.discover_packages_path=fabco_policies.lerobot_plugin``,
``--env.discover_packages_path=fabco_envs``), which keep working.

(``act_fpl`` takes ACT's flags as well; the ``--policy.dim_*``/``n_*`` ones only make the test
model small). The loss tests build the policies as ``lerobot-train`` does (``make_policy``
with the dataset's metadata, ``make_pre_post_processors``) and feed them real batches of a
``LeRobotDataset`` with its delta timestamps.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from huggingface_hub import HfApi

from support.dataset_factory import TASK, make_fabco_dataset
from support.hub_server import HubServer, hub_server_fixture  # noqa: F401

REPO = "fabco/test-demos"
PLUGIN = "fabco_policies.lerobot_plugin"
BIN = Path(sys.executable).parent
SMALL_ACT = [
    "--policy.chunk_size=8",
    "--policy.n_action_steps=8",
    "--policy.dim_model=64",
    "--policy.dim_feedforward=128",
    "--policy.n_heads=4",
    "--policy.n_encoder_layers=1",
    "--policy.n_vae_encoder_layers=1",
]
POLICY_FLAGS = {
    "fabco_chunking": ["--policy.type=fabco_chunking", "--policy.hidden=32"],
    "act_fpl": ["--policy.type=act_fpl", *SMALL_ACT],
}
needs_accelerate = pytest.mark.skipif(
    importlib.util.find_spec("accelerate") is None,
    reason="accelerate is not installed (lerobot's `training` extra): lerobot-train needs it",
)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("lerobot_policies")


@pytest.fixture(scope="module")
def demos(workdir: Path) -> Path:
    """Two demonstrations (30 and 25 frames); FPL rejects every frame of the second one."""
    return make_fabco_dataset(workdir / "demos", REPO, lengths=(30, 25), zero_weight_episodes=(1,))


def lerobot(command: str, args: list[str], workdir: Path) -> subprocess.CompletedProcess[str]:
    """Run a lerobot console script offline, with its Hugging Face homes under ``workdir``."""
    env = {
        **os.environ,
        "HF_HUB_OFFLINE": "1",
        "HF_HOME": str(workdir / "hf_home"),
        "HF_LEROBOT_HOME": str(workdir / "lerobot_home"),
        "HF_HUB_DISABLE_TELEMETRY": "1",
    }
    result = subprocess.run(
        [str(BIN / command), *args], capture_output=True, text=True, timeout=600, env=env
    )
    assert result.returncode == 0, f"{command} failed:\n{result.stderr[-4000:]}"
    return result


def train(policy_type: str, demos: Path, workdir: Path, *, discover: bool = True) -> Path:
    """``lerobot-train`` for 4 steps, with the plugin's discover flag or (``discover=False``)
    with none, as lerobot finds the installed ``lerobot_policy_fabco``; the last checkpoint's
    folder."""
    out = workdir / f"train_{policy_type}{'' if discover else '_found'}"
    flags = [f"--policy.discover_packages_path={PLUGIN}"] if discover else []
    if not out.exists():
        lerobot(
            "lerobot-train",
            [
                f"--dataset.repo_id={REPO}",
                f"--dataset.root={demos}",
                *POLICY_FLAGS[policy_type],
                *flags,
                "--policy.push_to_hub=false",
                "--policy.device=cpu",
                "--steps=4",
                "--batch_size=8",
                "--save_freq=4",
                "--num_workers=0",
                f"--output_dir={out}",
            ],
            workdir,
        )
    return out / "checkpoints" / "last" / "pretrained_model"


@pytest.fixture(scope="module")
def chunking_checkpoint(demos: Path, workdir: Path) -> Path:
    if importlib.util.find_spec("accelerate") is None:
        pytest.skip("accelerate is not installed (lerobot's `training` extra)")
    return train("fabco_chunking", demos, workdir, discover=False)


# --- the loss: what the weight column does ------------------------------------------------


def build(policy_type: str, demos: Path, **overrides):
    """A fresh policy and its preprocessor, as lerobot-train builds them, and the dataset."""
    from lerobot.datasets import LeRobotDataset
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.policies.factory import make_policy, make_policy_config, make_pre_post_processors

    import fabco_policies.lerobot_plugin.configuration_act_fpl  # noqa: F401  (registers)
    import fabco_policies.lerobot_plugin.configuration_fabco_chunking  # noqa: F401

    config = make_policy_config(policy_type, device="cpu", **overrides)
    meta = LeRobotDataset(REPO, root=demos).meta
    torch.manual_seed(0)
    policy = make_policy(config, ds_meta=meta)
    preprocessor, _ = make_pre_post_processors(config, dataset_stats=meta.stats)
    dataset = LeRobotDataset(
        REPO, root=demos, delta_timestamps=resolve_delta_timestamps(config, meta)
    )
    return policy.eval(), preprocessor, dataset


def batch_of(dataset, indices: list[int], preprocessor) -> dict:
    items = [dataset[i] for i in indices]
    batch = {
        key: torch.stack([item[key] for item in items])
        for key in items[0]
        if isinstance(items[0][key], torch.Tensor)
    }
    return preprocessor(batch)


def loss_and_grad(policy, batch: dict) -> tuple[float, torch.Tensor]:
    policy.zero_grad()
    loss, _ = policy.forward(batch)
    loss.backward()
    grad = torch.cat([p.grad.flatten() for p in policy.parameters() if p.grad is not None])
    return float(loss.detach()), grad


POLICY_OVERRIDES = {
    "fabco_chunking": {
        "hidden": 32,
        "corrective_noise_position": 0,
        "corrective_noise_rotation": 0,
    },
    "act_fpl": {
        "chunk_size": 8,
        "n_action_steps": 8,
        "dim_model": 32,
        "dim_feedforward": 64,
        "n_heads": 4,
        "n_encoder_layers": 1,
        "n_vae_encoder_layers": 1,
        "dropout": 0.0,
    },
}


@pytest.mark.parametrize("policy_type", ["fabco_chunking", "act_fpl"])
def test_an_episode_with_zero_weights_has_no_influence_on_the_loss(
    policy_type: str, demos: Path
) -> None:
    policy, preprocessor, dataset = build(policy_type, demos, **POLICY_OVERRIDES[policy_type])
    episodes = np.asarray(dataset.hf_dataset["episode_index"])
    first = [int(i) for i in np.flatnonzero(episodes == 0)]
    both = list(range(len(dataset)))

    loss_first, grad_first = loss_and_grad(policy, batch_of(dataset, first, preprocessor))
    loss_both, grad_both = loss_and_grad(policy, batch_of(dataset, both, preprocessor))

    assert loss_both == pytest.approx(loss_first, rel=1e-5)
    torch.testing.assert_close(grad_both, grad_first, rtol=1e-4, atol=1e-7)

    policy.config.use_fpl = False  # every weight 1: the rejected episode counts again
    loss_plain, grad_plain = loss_and_grad(policy, batch_of(dataset, both, preprocessor))
    assert loss_plain != pytest.approx(loss_first, rel=1e-3)
    assert not torch.allclose(grad_plain, grad_first, rtol=1e-2)


def test_act_fpl_with_unit_weights_is_lerobot_act(tmp_path: Path) -> None:
    from lerobot.policies.act.modeling_act import ACTPolicy

    demos = make_fabco_dataset(tmp_path / "demos", REPO, lengths=(12, 9))
    policy, preprocessor, dataset = build("act_fpl", demos, **POLICY_OVERRIDES["act_fpl"])
    batch = batch_of(dataset, list(range(len(dataset))), preprocessor)
    weights = policy.chunk_weights(batch)
    policy.weights_by_index.fill_(1.0)

    assert torch.equal(policy.chunk_weights(batch), (~batch["action_is_pad"]).float())
    assert weights.sum() < policy.chunk_weights(batch).sum()  # the dataset's weights do weigh
    torch.manual_seed(1)
    ours, _ = policy.forward(batch)
    torch.manual_seed(1)
    theirs, _ = ACTPolicy.forward(policy, batch)
    assert float(ours.detach()) == pytest.approx(float(theirs.detach()), rel=1e-6)


def test_the_plugin_and_train_py_share_the_loss_and_the_statistics(demos: Path) -> None:
    from fabco_pipelines.workflows import policy_episodes
    from fabco_policies.fpl_loss import weighted_chunk_l1
    from fabco_policies.policy import history_features
    from fabco_policies.training import HISTORY, make_chunks, weighted_stats

    policy, preprocessor, dataset = build(
        "fabco_chunking", demos, **POLICY_OVERRIDES["fabco_chunking"]
    )
    episodes = policy_episodes(demos)
    w = np.concatenate([e["weights"] for e in episodes])
    s_mean, s_std = weighted_stats(np.concatenate([e["states"] for e in episodes]), w)
    torch.testing.assert_close(policy.model.state_mean, torch.from_numpy(s_mean))
    torch.testing.assert_close(policy.model.state_std, torch.from_numpy(s_std))

    # The loss of the LeRobot batch equals train.py's loss on the same frames, with the
    # direction of travel over the same poses (LeRobot's window, train.py's padding).
    first = episodes[0]
    x, y, m = make_chunks(first["states"], first["actions"], first["weights"], 8)
    model = policy.model
    assert model.history == HISTORY
    x_n = model.normalize_features(torch.from_numpy(history_features(x, HISTORY, model.fps)))
    y_n = (torch.from_numpy(y) - model.action_mean) / model.action_std
    expected, _, _ = weighted_chunk_l1(model(x_n), y_n, torch.from_numpy(m))
    batch = batch_of(dataset, list(range(len(x))), preprocessor)
    loss, _ = policy.forward(batch)
    assert float(loss) == pytest.approx(float(expected), rel=1e-4)


def test_fpl_without_a_weight_column_is_refused(tmp_path: Path) -> None:
    from support.dataset_factory import make_plain_dataset

    plain = make_plain_dataset(tmp_path / "plain", REPO)
    with pytest.raises(ValueError, match="'weight' column"):
        build(
            "fabco_chunking",
            plain,
            hidden=8,
            corrective_noise_position=0,
            corrective_noise_rotation=0,
        )


# --- lerobot-train, lerobot-eval, eval.py and the Hub --------------------------------------


@pytest.mark.slow
@needs_accelerate
@pytest.mark.parametrize(
    ("policy_type", "discover"), [("fabco_chunking", False), ("act_fpl", True)]
)
def test_lerobot_train_then_lerobot_eval(
    policy_type: str, discover: bool, demos: Path, workdir: Path
) -> None:
    """Without a discover flag lerobot imports the installed ``lerobot_policy_fabco`` and
    ``lerobot_env_fabco`` distributions by itself; with the flags it imports the packages."""
    checkpoint = train(policy_type, demos, workdir, discover=discover)
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["type"] == policy_type and config["use_fpl"] is True
    assert (checkpoint / "model.safetensors").stat().st_size > 0

    out = workdir / f"eval_{policy_type}"
    lerobot(
        "lerobot-eval",
        [
            f"--policy.path={checkpoint}",
            *([f"--policy.discover_packages_path={PLUGIN}"] if discover else []),
            "--env.type=fabco",
            *(["--env.discover_packages_path=fabco_envs"] if discover else []),
            "--env.task=PegInsertion-v0",
            "--env.episode_length=20",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            "--policy.device=cpu",
            f"--output_dir={out}",
        ],
        workdir,
    )
    overall = json.loads((out / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 1 and 0.0 <= overall["pc_success"] <= 100.0


@pytest.mark.slow
@needs_accelerate
def test_eval_py_rolls_out_a_lerobot_train_checkpoint(
    chunking_checkpoint: Path, demos: Path, workdir: Path
) -> None:
    from fabco_pipelines.workflows import evaluate_policy_dir
    from fabco_policies.lerobot_plugin.rollout import LeRobotRunner

    config = json.loads((chunking_checkpoint / "config.json").read_text())
    assert config["task"] == TASK and config["fps"] == 20.0
    info = evaluate_policy_dir(
        chunking_checkpoint, TASK, workdir / "fabco_eval", episodes=1, progress=False
    )
    assert info["aggregated"]["mean_length"] >= 1

    # eval.py's ChunkingPolicy and LeRobot's processors + policy act the same.
    from fabco_policies.lerobot_plugin.conversion import load_lerobot_chunking_policy

    ours = load_lerobot_chunking_policy(chunking_checkpoint, expected_task=TASK)
    theirs = LeRobotRunner(chunking_checkpoint, TASK)
    ours.reset()
    theirs.reset()
    for pose in np.random.default_rng(0).normal(0, 0.05, (10, 6)):
        np.testing.assert_allclose(ours.select_action(pose), theirs.select_action(pose), atol=1e-5)
    with pytest.raises(ValueError, match="task"):
        load_lerobot_chunking_policy(chunking_checkpoint, expected_task="fabco/CircleTracing-v0")


@pytest.mark.slow
@needs_accelerate
def test_a_checkpoint_round_trips_through_the_hub(
    chunking_checkpoint: Path, hub_server: HubServer, tmp_path: Path
) -> None:
    repo = "someone/fabco-chunking-peg"
    api = HfApi(endpoint=hub_server.url)
    api.create_repo(repo)
    api.upload_folder(folder_path=chunking_checkpoint, repo_id=repo)

    code = f"""
import json, numpy as np, torch
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from fabco_policies.lerobot_plugin.conversion import load_lerobot_chunking_policy
from fabco_policies.lerobot_plugin.rollout import LeRobotRunner
import fabco_policies.lerobot_plugin.configuration_fabco_chunking
policy = get_policy_class("fabco_chunking").from_pretrained({repo!r})
pre, post = make_pre_post_processors(policy.config, pretrained_path={repo!r})
local = LeRobotRunner({str(chunking_checkpoint)!r}, {TASK!r})
state = {{k: v.numpy().tolist() for k, v in policy.state_dict().items()}}
ref = {{k: v.numpy().tolist() for k, v in local.policy.state_dict().items()}}
converted = load_lerobot_chunking_policy({repo!r}, expected_task={TASK!r})
pose = np.array([0.1, 0.0, 0.15, 0.0, 0.0, 0.0])
stats = {{k: v for d in pre.state_dict().values() for k, v in d.items()}}
print(json.dumps({{"same_state": state == ref,
    "state_std": stats["observation.state.std"].tolist(),
    "local_std": local.policy.model.state_std.tolist(),
    "chunk": converted.predict_chunk(pose).tolist(),
    "local_chunk": local.policy.model.predict_chunk(pose).tolist()}}))
"""
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert result.returncode == 0, result.stderr[-4000:]
    out = json.loads(result.stdout.strip().splitlines()[-1])
    assert out["same_state"]
    np.testing.assert_allclose(out["state_std"], out["local_std"])
    np.testing.assert_allclose(out["chunk"], out["local_chunk"], rtol=1e-6)
