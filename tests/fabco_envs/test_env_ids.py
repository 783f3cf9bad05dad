"""The Gymnasium ids: each task its own name, so no make warns; old ids still resolve.

What a user relies on: ``gym.make`` of every FABCO id, and Gymnasium's own checkers on it,
emit no warning in a test suite of their own (pytest resets the warning filters, and the
package sets none); an id of an earlier release (``fabco/PegInsertion-v1``, the arm) names the
same task through :func:`fabco_envs.task_spec` with one ``FutureWarning`` that says what to
use instead, and is no Gymnasium id (``docs/decisions/0010-arm-env-ids.md``).
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import fabco_envs
from fabco_envs import RENAMED_TASK_IDS, register_task, task_ids, task_spec
from fabco_study.config import TASKS as STUDY_TASKS
from fabco_study.config import paper_task

REPO = Path(__file__).resolve().parents[2]
NORMALISE_ADVICE = "we recommend using a symmetric and normalized space"
"""check_env's advice for a Box action outside [-1, 1]: the action is a twist in m/s and
rad/s (robot mode) or a pose (demonstration mode), in the units datasets and policies use."""


def _messages(caught: list[warnings.WarningMessage]) -> list[str]:
    return [f"{w.category.__name__}: {w.message}" for w in caught]


def test_every_task_has_its_own_gymnasium_name() -> None:
    """Two ids of one name would be versions of one env: Gymnasium warns on the older."""
    specs = [gym.spec(env_id) for env_id in task_ids()]
    names = [(spec.namespace, spec.name) for spec in specs]
    assert len(set(names)) == len(names), names
    assert fabco_envs.ARM_ENV_IDS == ("fabco/PegInsertionArm-v0", "fabco/CircleTracingArm-v0")


@pytest.mark.parametrize("env_id", task_ids())
def test_make_and_the_passive_checker_emit_no_warning(env_id: str) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id)  # wrapped in Gymnasium's PassiveEnvChecker
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        env.close()
    assert caught == [], _messages(caught)


@pytest.mark.parametrize("env_id", task_ids())
@pytest.mark.parametrize("mode", ["robot", "demonstration"])
def test_check_env_warns_of_nothing_but_the_action_units(env_id: str, mode: str) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id, mode=mode)
        check_env(env.unwrapped, skip_render_check=True)
        env.close()
    others = [w for w in caught if NORMALISE_ADVICE not in str(w.message)]
    assert others == [], _messages(others)


@pytest.mark.parametrize(("old", "new"), sorted(RENAMED_TASK_IDS.items()))
def test_an_old_id_resolves_to_the_new_spec_with_one_future_warning(old: str, new: str) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        spec = task_spec(old)
    assert spec is task_spec(new) and spec.env_id == new
    assert [w.category for w in caught] == [FutureWarning], _messages(caught)
    assert old in str(caught[0].message) and new in str(caught[0].message)
    assert caught[0].filename == __file__  # points at the caller, not at fabco_envs


@pytest.mark.parametrize("old", sorted(RENAMED_TASK_IDS))
def test_an_old_id_is_no_gymnasium_id_and_v0_stays_current(old: str) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(gym.error.VersionNotFound, match="v1"):
            gym.make(old)
    assert caught == [], _messages(caught)
    assert old not in gym.registry and old not in task_ids()


def test_short_names_are_unchanged_and_name_the_new_ids() -> None:
    assert {n: task_spec(n).env_id for n in ("peg_arm", "circle_arm")} == {
        "peg_arm": "fabco/PegInsertionArm-v0",
        "circle_arm": "fabco/CircleTracingArm-v0",
    }
    assert paper_task("peg_arm") == "peg" and paper_task("circle_arm") == "circle"
    committed = sorted((REPO / "results" / "study").glob("*/report/results.json"))
    assert committed
    for path in committed:
        study_tasks = json.loads(path.read_text())["tasks"]
        assert set(study_tasks) <= set(STUDY_TASKS), path


def test_the_lerobot_env_config_reads_an_old_task() -> None:
    from fabco_envs.lerobot_env import FabcoEnv

    with pytest.warns(FutureWarning, match="PegInsertion-v1.*PegInsertionArm-v0"):
        config = FabcoEnv(task="PegInsertion-v1")
    assert config.gym_id == "fabco/PegInsertionArm-v0"


def test_a_task_of_an_existing_gymnasium_name_is_refused() -> None:
    peg = task_spec("peg")
    clash = dataclasses.replace(peg, name="peg_v2", env_id="fabco/PegInsertion-v2", seed_code=991)
    with pytest.raises(ValueError, match="another version of 'fabco/PegInsertion-v0'"):
        register_task(clash)
    assert "fabco/PegInsertion-v2" not in gym.registry and clash.env_id not in task_ids()
