"""``--policy.type=fabco_chunking``: the FABCO chunking policy's LeRobot config.

The policy is :class:`fabco_policies.policy.ChunkingPolicy` (a five-layer MLP, pose -> k twists)
trained with the FPL loss of :mod:`fabco_policies.fpl_loss` and run with FABCO's temporal
ensembling; the defaults are ``train.py policy``'s (k = 8, width 256, Adam at 1e-3 with a cosine
decay to 0, batch 256 via ``--batch_size=256``, the corrective augmentation on, the direction
of travel over ``history`` = 3 steps with its noise), on the dataset's labels as they are:
``train.py policy --labels idm``, or, on a dataset written by ``fabco-dataset
training-labels``, what ``train.py policy`` learns by default. ``--policy.history=0`` is the
paper's input, the pose alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamConfig, CosineDecayWithWarmupSchedulerConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from fabco_policies.training import CORRECTION_GAIN, CORRECTIVE_NOISE, DIRECTION_NOISE, HISTORY


@PreTrainedConfig.register_subclass("fabco_chunking")
@dataclass
class FabcoChunkingConfig(PreTrainedConfig):
    """Config of the FABCO chunking policy.

    Attributes:
        chunk_size: chunk length k (the paper's 8).
        hidden: width of the four hidden layers.
        newest_first: temporal-ensembling order (True: the paper's, newest prediction heaviest).
        use_fpl: weight the loss with the dataset's ``weight_key`` column (FPL); False: every
            weight 1 (BCO / FABCO without FPL), padding still masked.
        weight_key: the dataset column holding w_t.
        corrective_noise_position, corrective_noise_rotation: std of the corrective
            augmentation's pose offsets (m, rad); 0 for both turns it off.
        correction_gain: the augmentation's correction (1/s).
        history: control steps over which the direction of travel is measured (LeRobot hands
            the policy the ``history`` poses before each one); 0: the pose alone.
        direction_noise: std of the noise added to the direction of travel in training.
        optimizer_lr: Adam's peak learning rate, decayed to 0 by a cosine over the run.
        task, fps, robot_limits: filled in from the dataset (its FABCO sidecar and fps) when
            the policy is built for training; ``eval.py`` checks them against the env.
    """

    chunk_size: int = 8
    hidden: int = 256
    newest_first: bool = True
    use_fpl: bool = True
    weight_key: str = "weight"
    corrective_noise_position: float = CORRECTIVE_NOISE[0]
    corrective_noise_rotation: float = CORRECTIVE_NOISE[1]
    correction_gain: float = CORRECTION_GAIN
    history: int = HISTORY
    direction_noise: float = DIRECTION_NOISE
    optimizer_lr: float = 1e-3
    task: str | None = None
    fps: float | None = None
    robot_limits: dict | None = None
    # lerobot 0.6.1 loads the plugin for --policy.discover_packages_path and, when --policy.path
    # is given too (lerobot-eval), also passes the flag on to the config: this field accepts it.
    discover_packages_path: str | None = None

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "STATE": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MEAN_STD,
            "ENV": NormalizationMode.IDENTITY,
            "VISUAL": NormalizationMode.IDENTITY,
        }
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.chunk_size < 1 or self.hidden < 1:
            raise ValueError("chunk_size and hidden must be >= 1")
        if min(self.corrective_noise_position, self.corrective_noise_rotation) < 0:
            raise ValueError("the corrective noise std must be >= 0")
        if self.history < 0 or self.direction_noise < 0:
            raise ValueError("history and direction_noise must be >= 0")
        if self.n_obs_steps != 1:
            raise ValueError(f"fabco_chunking uses one observation step, got {self.n_obs_steps}")

    @property
    def corrective(self) -> bool:
        """Whether the corrective augmentation is on."""
        return self.corrective_noise_position > 0 or self.corrective_noise_rotation > 0

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.optimizer_lr, weight_decay=0.0, grad_clip_norm=1e9)

    def get_scheduler_preset(self) -> CosineDecayWithWarmupSchedulerConfig:
        # num_decay_steps is shrunk to the run's --steps by lerobot (auto-scaling).
        return CosineDecayWithWarmupSchedulerConfig(
            num_warmup_steps=0, num_decay_steps=10**9, peak_lr=self.optimizer_lr, decay_lr=0.0
        )

    def validate_features(self) -> None:
        state = (self.input_features or {}).get(OBS_STATE)
        action = (self.output_features or {}).get(ACTION)
        if state is None or state.type is not FeatureType.STATE or len(state.shape) != 1:
            raise ValueError(f"fabco_chunking needs a 1-D {OBS_STATE!r} input")
        if action is None or len(action.shape) != 1:
            raise ValueError(f"fabco_chunking needs a 1-D {ACTION!r} output")
        if self.history and state.shape[0] != 6:
            raise ValueError(
                "the direction of travel needs 6-D pose states (set --policy.history=0)"
            )
        if self.corrective and (state.shape[0] != 6 or action.shape[0] != 6):
            raise ValueError(
                "the corrective augmentation needs 6-D pose states and twist actions "
                "(set --policy.corrective_noise_position=0 --policy.corrective_noise_rotation=0)"
            )

    @property
    def observation_delta_indices(self) -> list[int] | None:
        """The ``history`` poses before each one, oldest first (LeRobot repeats an episode's
        first frame before its start: the robot at rest, as ``train.py policy`` pads)."""
        return list(range(-self.history, 1)) if self.history else None

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(self.chunk_size))

    @property
    def reward_delta_indices(self) -> None:
        return None
