"""``--policy.type=act_fpl``: LeRobot's ACT with feasibility-aware policy learning (FPL).

Every ACT option is ACT's (:class:`lerobot.policies.act.configuration_act.ACTConfig`, the same
defaults); FPL adds two.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import PreTrainedConfig
from lerobot.policies.act.configuration_act import ACTConfig


@PreTrainedConfig.register_subclass("act_fpl")
@dataclass
class ACTFPLConfig(ACTConfig):
    """ACT's config plus FPL's.

    Attributes:
        use_fpl: weight ACT's L1 loss per chunk step by the dataset's ``weight_key`` column;
            False gives ACT exactly.
        weight_key: the dataset column holding w_t.
    """

    use_fpl: bool = True
    weight_key: str = "weight"
    # lerobot 0.6.1 loads the plugin for --policy.discover_packages_path and, when --policy.path
    # is given too (lerobot-eval), also passes the flag on to the config: this field accepts it.
    discover_packages_path: str | None = None
