"""LeRobot environment config ``fabco``: run ``lerobot-eval`` on the FABCO envs.

Importing this module registers :class:`FabcoEnv` as ``--env.type=fabco`` with lerobot's
``EnvConfig`` registry. lerobot's scripts import it through the installed
``lerobot_env_fabco`` distribution (``plugins/``), which they import by its name, or through
the plugin flag ``--env.discover_packages_path=fabco_envs``: lerobot's ``load_plugin`` imports
the package and then every direct submodule of it, this one included. It lives in a
submodule (not in ``fabco_envs/__init__.py``) so that ``import fabco_envs`` stays light and
does not import lerobot; ``import fabco_envs.lerobot_env`` registers it in a program of one's
own.

Example (a checkpoint of ``lerobot-train`` on a FABCO dataset)::

    lerobot-eval --policy.path=OUT/checkpoints/last/pretrained_model \\
        --env.type=fabco --env.task=PegInsertion-v0 --env.episode_length=100 \\
        --eval.n_episodes=10 --eval.batch_size=1 --policy.device=cpu --output_dir=EVAL

Observations map as lerobot expects: ``agent_pos`` (the pose, m/rad) -> ``observation.state``,
``environment_state`` (the task target, m) -> ``observation.environment_state`` and, with
``obs_type="pixels_agent_pos"``, ``pixels/front`` -> ``observation.images.front``; the action
is the target twist (m/s, rad/s). Success is the env's ``info["is_success"]``.

lerobot's rollout passes its own reset option (``NEW_ROLLOUT_OPTION``, meant for its
``FreezeAfterEpisodeEnd`` wrapper) down to the env, and the FABCO envs refuse options they do
not know; :class:`DropLeRobotResetOptions` takes it out on the way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
from gymnasium.vector import AutoresetMode
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.envs.utils import NEW_ROLLOUT_OPTION
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from fabco_envs.tasks import current_task_id, task_ids

NAMESPACE = "fabco"
CAMERA = "front"
OBS_TYPES = ("environment_state_agent_pos", "pixels_agent_pos")
"""Observation types lerobot can map (the env's flat ``"pose"`` is not one of them)."""


class DropLeRobotResetOptions(gym.Wrapper):
    """Removes lerobot's ``NEW_ROLLOUT_OPTION`` from ``reset(options=...)``; passes the rest on."""

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        options = {k: v for k, v in (options or {}).items() if k != NEW_ROLLOUT_OPTION}
        return self.env.reset(seed=seed, options=options or None)


@EnvConfig.register_subclass(NAMESPACE)
@dataclass
class FabcoEnv(EnvConfig):
    """The FABCO task envs for lerobot (``--env.type=fabco``).

    Attributes:
        task: env name, ``"PegInsertion-v0"`` or ``"CircleTracing-v0"`` (the ``fabco/``
            prefix of the Gymnasium id is optional).
        fps: control rate (Hz); the envs run at 20.
        episode_length: time limit (steps); None keeps the registered one (300 peg, 600 circle).
        obs_type: ``"environment_state_agent_pos"`` or ``"pixels_agent_pos"``.
        render_mode: ``"rgb_array"`` (lerobot-eval renders the episode videos with it).
        observation_width, observation_height: camera image size (pixels).
    """

    task: str | None = "PegInsertion-v0"
    fps: int = 20
    episode_length: int | None = None
    obs_type: str = "environment_state_agent_pos"
    render_mode: str = "rgb_array"
    observation_width: int = 320
    observation_height: int = 240
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(6,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(6,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(3,)),
        }
    )
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            "environment_state": OBS_ENV_STATE,
            f"pixels/{CAMERA}": f"{OBS_IMAGES}.{CAMERA}",
        }
    )

    def __post_init__(self) -> None:
        # A saved lerobot config may name an old id; the Gymnasium registry has only the new.
        if (renamed := current_task_id(self.gym_id, stacklevel=4)) != self.gym_id:
            self.task = renamed.removeprefix(f"{NAMESPACE}/")
        if self.gym_id not in task_ids():
            names = [env_id.removeprefix(f"{NAMESPACE}/") for env_id in task_ids()]
            raise ValueError(f"unknown FABCO task {self.task!r}; known: {names}")
        if self.obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type must be one of {OBS_TYPES}, got {self.obs_type!r}")
        if self.episode_length is not None and self.episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {self.episode_length}")
        if self.obs_type == "pixels_agent_pos":
            self.features[f"pixels/{CAMERA}"] = PolicyFeature(
                type=FeatureType.VISUAL,
                shape=(self.observation_height, self.observation_width, 3),
            )

    @property
    def package_name(self) -> str:
        """The package whose import registers the Gymnasium ids."""
        return "fabco_envs"

    @property
    def gym_id(self) -> str:
        """The Gymnasium id, e.g. ``"fabco/PegInsertion-v0"``."""
        return f"{NAMESPACE}/{str(self.task).removeprefix(f'{NAMESPACE}/')}"

    @property
    def gym_kwargs(self) -> dict:
        """Keyword arguments of ``gymnasium.make(self.gym_id, ...)``."""
        kwargs = {
            "obs_type": self.obs_type,
            "render_mode": self.render_mode,
            "width": self.observation_width,
            "height": self.observation_height,
            "camera_name": CAMERA,
        }
        if self.episode_length is not None:
            kwargs["max_episode_steps"] = self.episode_length
        return kwargs

    def make_one(self) -> gym.Env:
        """``gymnasium.make(self.gym_id, **self.gym_kwargs)``, without lerobot's reset option."""
        env = gym.make(self.gym_id, disable_env_checker=self.disable_env_checker, **self.gym_kwargs)
        return DropLeRobotResetOptions(env)

    def create_envs(
        self, n_envs: int, use_async_envs: bool = False
    ) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """``{"fabco": {0: vector env of n_envs envs}}``, as lerobot's ``make_env`` returns.

        Same-step autoreset as lerobot's default; ``use_async_envs`` with ``n_envs > 1`` runs
        the envs in subprocesses (``forkserver``).
        """
        factories = [self.make_one] * n_envs
        if use_async_envs and n_envs > 1:
            vec: gym.vector.VectorEnv = gym.vector.AsyncVectorEnv(
                factories, autoreset_mode=AutoresetMode.SAME_STEP, context="forkserver"
            )
        else:
            vec = gym.vector.SyncVectorEnv(factories, autoreset_mode=AutoresetMode.SAME_STEP)
        return {self.type: {0: vec}}
