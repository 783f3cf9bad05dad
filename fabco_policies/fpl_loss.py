"""The loss of feasibility-aware policy learning (FPL) and its corrective augmentation (torch).

One implementation for every trainer: :func:`fabco_policies.training.train_policy`
(``train.py policy``), the LeRobot plugin policy ``fabco_chunking`` and LeRobot's ACT with FPL
(``act_fpl``, :mod:`fabco_policies.lerobot_plugin`) all compute their action loss with
:func:`weighted_chunk_l1`.

Paper Eq. (policy1): J = Σ_t ‖w_t ⊙ (ã_t^ch − π(s_t))‖₁ with ã_t^ch = [ã_t … ã_{t+k-1}] the IDM
actions of the next k steps and w_t = [w_t … w_{t+k-1}] their training weights. Chunk steps past
an episode's end carry weight 0 (masked, as LeRobot's ACT masks ``action_is_pad``).
"""

from __future__ import annotations

import torch


def weighted_chunk_l1(
    pred: torch.Tensor, target: torch.Tensor, weights: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The FPL loss of a batch of action chunks.

    Args:
        pred: predicted chunks (B, k, A), normalised action units.
        target: target chunks (B, k, A), same units.
        weights: per-chunk-step weights (B, k), >= 0: w_{t+i} times the padding mask.

    Returns:
        ``(loss, weighted_sum, denominator)``: ``weighted_sum = Σ w ⊙ |target − pred|``,
        ``denominator = Σ w · A`` and ``loss = weighted_sum / denominator`` (the mean absolute
        error over the weighted entries; 0 when every weight is 0). With weights equal to the
        padding mask this is exactly LeRobot ACT's masked L1 loss.
    """
    if pred.shape != target.shape or pred.ndim != 3 or weights.shape != pred.shape[:2]:
        raise ValueError(
            f"expected pred and target (B, k, A) and weights (B, k); got {tuple(pred.shape)}, "
            f"{tuple(target.shape)}, {tuple(weights.shape)}"
        )
    weights = weights.to(pred.dtype)
    weighted_sum = ((target - pred).abs().sum(dim=-1) * weights).sum()
    denominator = weights.sum() * pred.shape[-1]
    loss = weighted_sum / denominator.clamp_min(torch.finfo(pred.dtype).tiny)
    return loss, weighted_sum, denominator


def corrective_perturbation(
    state: torch.Tensor,
    target: torch.Tensor,
    state_std: torch.Tensor,
    action_std: torch.Tensor,
    noise_std: torch.Tensor,
    gain: float,
    generator: torch.Generator | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """DART-like corrective augmentation of a batch, in normalised units.

    Half of the rows (each with probability 0.5) get a pose offset ``d ~ N(0, noise_std)``
    added to the state and ``-gain · d`` added to every action of the target chunk: a pose
    error corrected at ``gain`` per second.

    Args:
        state: normalised states (B, 6), poses normalised by ``state_std``.
        target: normalised target chunks (B, k, 6), twists normalised by ``action_std``.
        state_std, action_std: the normalisation std (6,) in m, rad and m/s, rad/s.
        noise_std: offset std (6,) in m, rad.
        gain: correction gain (1/s).
        generator: random source (``None``: torch's global RNG).

    Returns:
        the perturbed ``(state, target)``.
    """
    n = state.shape[0]
    perturbed = torch.rand(n, 1, generator=generator, device=state.device) < 0.5
    noise = torch.randn(n, state.shape[1], generator=generator, device=state.device)
    offset = noise * noise_std * perturbed
    return state + offset / state_std, target - (gain * offset / action_std).unsqueeze(1)
