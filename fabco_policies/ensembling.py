"""Temporal ensembling of action chunks, paper Eq. (temporal_ensemble) (pure numpy).

At every step the policy predicts a chunk ``[a_{t|t}, ..., a_{t+k-1|t}]``. The executed action
is the weighted mean of the k predictions that cover step t,

    a_t = sum_j w_j a_{t|t-j} / sum_j w_j,    j = 0 .. k-1,

where j is the *age* of the prediction: j = 0 is the chunk predicted at this very step, j = k-1
the oldest one still covering it. The paper writes the same sum with i = j + 1 (its w_1 goes
with the most recent prediction) and weights [8, 7, ..., 1] for k = 8.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fabco_feasibility.scores import check_positive_int

__all__ = [
    "DEFAULT_CHUNK_LENGTH",
    "BatchTemporalEnsembler",
    "TemporalEnsembler",
    "ensemble_weights",
]

DEFAULT_CHUNK_LENGTH = 8
"""Chunk length k (paper, Learning)."""


def ensemble_weights(
    k: int = DEFAULT_CHUNK_LENGTH, newest_first: bool = True
) -> NDArray[np.float64]:
    """Linear ensembling weights indexed by prediction age, shape (k,).

    ``w[j]`` weighs the prediction made j steps ago (j = 0: the newest).
    ``newest_first=True`` (the paper): ``w = [k, k-1, ..., 1]``, the newest weighs most.
    ``newest_first=False`` (LeRobot/ACT's order): ``w = [1, 2, ..., k]``, the oldest weighs
    most.
    """
    k = check_positive_int(k, "k")
    ages = np.arange(k, dtype=np.float64)
    return k - ages if newest_first else ages + 1.0


class BatchTemporalEnsembler:
    """:class:`TemporalEnsembler` for ``batch`` episodes run in lockstep (model rollouts).

    Every episode starts at the same step, so one ring of running sums of shape
    (k, batch, action_dim) serves them all; :meth:`update` takes the chunks (batch, k,
    action_dim) predicted now and returns the actions (batch, action_dim) to execute, row b
    equal to what a :class:`TemporalEnsembler` fed row b's chunks alone returns.
    """

    def __init__(
        self,
        batch: int,
        k: int = DEFAULT_CHUNK_LENGTH,
        action_dim: int = 6,
        newest_first: bool = True,
    ) -> None:
        self.batch = check_positive_int(batch, "batch")
        self.k = check_positive_int(k, "k")
        self.action_dim = check_positive_int(action_dim, "action_dim")
        self.newest_first = newest_first
        self.weights = ensemble_weights(self.k, newest_first)
        self._slots = (np.arange(self.k)[:, None] + np.arange(self.k)[None, :]) % self.k
        self._sums = np.zeros((self.k, self.batch, self.action_dim))
        self._weight_sums = np.zeros(self.k)
        self._head = 0

    def reset(self) -> None:
        """Forget all pending predictions (call at the start of every episode)."""
        self._sums.fill(0.0)
        self._weight_sums.fill(0.0)
        self._head = 0

    def update(self, chunks: ArrayLike) -> NDArray[np.float64]:
        """Add the chunks (batch, k, action_dim) predicted now; return the actions to execute,
        (batch, action_dim), float64."""
        chunks = np.asarray(chunks, dtype=np.float64)
        if chunks.shape != (self.batch, self.k, self.action_dim):
            raise ValueError(
                f"chunks: expected shape ({self.batch}, {self.k}, {self.action_dim}), "
                f"got {chunks.shape}"
            )
        head = self._head
        slots = self._slots[head]
        self._sums[slots] += self.weights[:, None, None] * chunks.transpose(1, 0, 2)
        self._weight_sums[slots] += self.weights
        actions = self._sums[head] / self._weight_sums[head]
        self._sums[head] = 0.0
        self._weight_sums[head] = 0.0
        self._head = (head + 1) % self.k
        return actions


class TemporalEnsembler(BatchTemporalEnsembler):
    """Online temporal ensembling for a chunk length ``k`` and ``action_dim``.

    Call :meth:`update` once per control step with the chunk (k, action_dim) just predicted;
    it returns the action to execute now. Element j of a chunk predicted at step s is the
    prediction for step s + j, and it is executed at age j, so it always gets weight
    ``ensemble_weights(k, newest_first)[j]``.

    During the first k-1 steps after :meth:`reset`, only t + 1 < k predictions cover step t
    (ages 0..t); the mean is taken over those, renormalised by their weight sum. (LeRobot's
    ACT ensembler instead hands out weights by arrival order, so its first k-1 steps differ.)

    Cost per call is O(k * action_dim): each chunk is added, pre-weighted, into a ring of
    per-step running sums that is read and cleared one slot per step (the ring of a
    :class:`BatchTemporalEnsembler` of one episode).
    """

    def __init__(
        self, k: int = DEFAULT_CHUNK_LENGTH, action_dim: int = 6, newest_first: bool = True
    ) -> None:
        super().__init__(1, k, action_dim, newest_first)

    def update(self, chunk: ArrayLike) -> NDArray[np.float64]:
        """Add the chunk predicted now, shape (k, action_dim); return the action to execute,
        shape (action_dim,), float64."""
        chunk = np.asarray(chunk, dtype=np.float64)
        if chunk.shape != (self.k, self.action_dim):
            raise ValueError(
                f"chunk: expected shape ({self.k}, {self.action_dim}), got {chunk.shape}"
            )
        return super().update(chunk[None])[0]
