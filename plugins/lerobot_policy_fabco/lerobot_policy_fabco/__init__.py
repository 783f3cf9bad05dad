"""LeRobot finds this distribution by its name (``lerobot_policy_*``) and imports it, which
registers ``--policy.type=fabco_chunking`` and ``--policy.type=act_fpl``; the policies live
in :mod:`fabco_policies.lerobot_plugin`, where ``--policy.discover_packages_path`` still
points."""

from fabco_policies.lerobot_plugin import configuration_act_fpl, configuration_fabco_chunking

__all__ = ["configuration_act_fpl", "configuration_fabco_chunking"]
