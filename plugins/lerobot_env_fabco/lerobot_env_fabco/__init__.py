"""LeRobot finds this distribution by its name (``lerobot_env_*``) and imports it, which
registers ``--env.type=fabco``; the config lives in :mod:`fabco_envs.lerobot_env`, and
``--env.discover_packages_path=fabco_envs`` still works."""

from fabco_envs.lerobot_env import FabcoEnv

__all__ = ["FabcoEnv"]
