"""Where to demonstrate next: start poses from which the policy is predicted to fail.

In the spirit of DAgger, the learned models stand in for the robot
(:mod:`fabco_policies.model_rollouts`): ``candidates`` start poses are drawn uniformly in the
task's start region (where a person can start, :attr:`fabco_envs.TaskSpec.start_box`), the
policy is rolled out through the models from each, and ``count`` of them are chosen, most
likely failures first (:attr:`ModelRollouts.risk`: the number of failure flags, then the
share of low-feasibility steps), spread out: a candidate is taken only if it lies at least
``min_spacing`` from every one taken so far; when too few qualify, the spacing is halved
until ``count`` are found.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fabco_dynamics.models import DynamicsModels
from fabco_envs.start_poses import check_start_poses, sample_start_poses
from fabco_policies.model_rollouts import ModelRolloutConfig, ModelRollouts, model_rollouts
from fabco_policies.policy import ChunkingPolicy


@dataclass(frozen=True)
class SuggestionConfig:
    """How start poses are suggested: the one home of these defaults."""

    count: int = field(default=8, metadata={"help": "start poses to suggest"})
    candidates: int = field(
        default=256, metadata={"help": "candidate start poses rolled out through the models"}
    )
    min_spacing: float = field(
        default=0.03, metadata={"help": "smallest distance (m) between suggested starts"}
    )
    seed: int = field(default=0, metadata={"help": "seeds the candidate start poses"})


@dataclass(frozen=True)
class Suggestions:
    """The suggested start poses (count, 6) (m, rad), their risk (count,), their failure
    flags, the indices into the candidates, and the model rollouts of all candidates."""

    poses: np.ndarray
    risk: np.ndarray
    reasons: list[list[str]]
    chosen: np.ndarray
    rollouts: ModelRollouts


def spread_by_risk(
    positions: np.ndarray, risk: np.ndarray, count: int, min_spacing: float
) -> np.ndarray:
    """Indices of ``count`` of the positions (M, 3): highest ``risk`` (M,) first, each at
    least ``min_spacing`` (m) from those taken before it (halved until enough qualify)."""
    if not 1 <= count <= len(positions):
        raise ValueError(f"count must be in 1..{len(positions)}, got {count}")
    order = np.argsort(-np.asarray(risk, dtype=float), kind="stable")
    chosen: list[int] = []
    spacing = float(min_spacing)
    while len(chosen) < count:
        for i in order:
            if len(chosen) == count:
                break
            if i in chosen:
                continue
            if all(np.linalg.norm(positions[i] - positions[j]) >= spacing for j in chosen):
                chosen.append(int(i))
        spacing /= 2.0
    return np.array(chosen)


def suggest_starts(
    policy: ChunkingPolicy,
    models: DynamicsModels,
    reference_paths: list[np.ndarray] | None,
    *,
    count: int = SuggestionConfig.count,
    candidates: int = SuggestionConfig.candidates,
    min_spacing: float = SuggestionConfig.min_spacing,
    seed: int = SuggestionConfig.seed,
    rollout_config: ModelRolloutConfig | None = None,
) -> Suggestions:
    """Suggest ``count`` start poses for the next demonstrations (module docstring).

    ``reference_paths``: the demonstrations so far, one (T, 3) array of tip positions each (m).
    Raises ``ValueError`` when the policy and the models are of different tasks or rates, or
    when ``count`` exceeds ``candidates``.
    """
    if count > candidates:
        raise ValueError(f"count ({count}) must not exceed candidates ({candidates})")
    poses = check_start_poses(models.spec, sample_start_poses(models.spec, candidates, seed))
    rollouts = model_rollouts(
        policy, models, poses, reference_paths=reference_paths, config=rollout_config
    )
    risk = rollouts.risk
    chosen = spread_by_risk(poses[:, :3], risk, count, min_spacing)
    return Suggestions(
        poses[chosen], risk[chosen], [rollouts.reasons(int(i)) for i in chosen], chosen, rollouts
    )
