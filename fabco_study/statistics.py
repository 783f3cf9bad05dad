"""Statistics at the level of the subject: the unit of replication of the study.

A trained policy is deterministic and its rollouts differ only by the start-pose noise, so
its rollouts are not independent samples. Every test here takes **one outcome per
subject** (:func:`subject_outcomes`: the success fraction and mean Hausdorff distance of
that subject's policy over its rollouts) and compares groups of subjects:

- :func:`permutation_p`: a two-sided permutation test of the difference in group means.
  It is exact (every split of the pooled subjects) when the number of splits is at most
  :data:`EXACT_LIMIT`, else Monte Carlo with a fixed seed, ``p = (hits + 1) / (R + 1)``.
  Chosen over a mixed-effects logistic model because it needs no distributional
  assumption, stays valid with 5 subjects per arm and with outcomes that are all 0 or all 1
  (where a logistic model's estimates diverge), and its smallest attainable p is explicit:
  for 5 against 15 subjects it is 1 / C(20, 5) ≈ 6e-5 (one-sided split count).
- :func:`paired_permutation_p`: the same for paired outcomes (one subject, two
  conditions), by sign flips; with n subjects its smallest p is 2 / 2^n (0.0625 for 5).
- :func:`bootstrap_interval`: the 95 % percentile interval of the difference in means,
  resampling subjects within each group (a cluster bootstrap: rollouts stay with their
  subject).

Duplicating every rollout of every policy changes no outcome and so no p-value.

Across populations (one study per seed, :mod:`fabco_study.populations`) the replicate is the
seed: :func:`across_seeds` gives the mean of a seed-level figure with its Student-t interval.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import scipy.stats

EXACT_LIMIT = 200_000
"""Largest number of group splits (or sign patterns) enumerated exactly."""
RESAMPLES = 20_000
"""Monte Carlo permutations, and bootstrap resamples."""
LEVEL = 0.95
"""Confidence level of the intervals."""


def subject_outcomes(rollouts: Iterable[Mapping[str, Any]]) -> dict[int, dict[str, Any]]:
    """One outcome per subject from rollouts carrying ``subject``, ``success`` and
    ``hausdorff`` (m or None): ``success`` = the fraction of that subject's rollouts that
    succeeded, ``hausdorff`` = their mean Hausdorff distance (None if none has one),
    ``rollouts`` = how many, and ``hausdorff_spread`` = max - min of their Hausdorff
    distances (m; the within-policy spread)."""
    by_subject: dict[int, list[Mapping[str, Any]]] = {}
    for e in rollouts:
        by_subject.setdefault(int(e["subject"]), []).append(e)
    outcomes = {}
    for subject, runs in sorted(by_subject.items()):
        distances = [float(e["hausdorff"]) for e in runs if e.get("hausdorff") is not None]
        outcomes[subject] = {
            "success": float(np.mean([bool(e["success"]) for e in runs])),
            "hausdorff": float(np.mean(distances)) if distances else None,
            "hausdorff_spread": float(np.ptp(distances)) if distances else None,
            "rollouts": len(runs),
        }
    return outcomes


def _as_array(values: Sequence[float], name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a flat sequence of finite numbers, got {values!r}")
    return arr


def permutation_p(
    a: Sequence[float],
    b: Sequence[float],
    *,
    resamples: int = RESAMPLES,
    seed: int = 0,
    exact_limit: int = EXACT_LIMIT,
) -> float | None:
    """Two-sided permutation p of ``mean(a) - mean(b)`` (one value per subject in each),
    exact up to ``exact_limit`` splits; None when a group is empty."""
    x, y = _as_array(a, "a"), _as_array(b, "b")
    if not len(x) or not len(y):
        return None
    pooled = np.concatenate([x, y])
    n, k = len(pooled), len(x)
    observed = abs(x.mean() - y.mean())
    total = pooled.sum()
    tolerance = 1e-12 * max(1.0, abs(observed))
    if math.comb(n, k) <= exact_limit:
        sums = np.array([pooled[list(c)].sum() for c in itertools.combinations(range(n), k)])
        diffs = np.abs(sums / k - (total - sums) / (n - k))
        return float(np.mean(diffs >= observed - tolerance))
    rng = np.random.default_rng(seed)
    hits = 0
    for _ in range(resamples):
        s = pooled[rng.permutation(n)[:k]].sum()
        hits += abs(s / k - (total - s) / (n - k)) >= observed - tolerance
    return (hits + 1) / (resamples + 1)


def paired_permutation_p(
    a: Sequence[float], b: Sequence[float], *, resamples: int = RESAMPLES, seed: int = 0
) -> float | None:
    """Two-sided sign-flip permutation p of the mean paired difference ``a_i - b_i`` (the
    same subject under two conditions); None without pairs."""
    d = _as_array(a, "a") - _as_array(b, "b")
    if not len(d):
        return None
    observed = abs(d.mean())
    tolerance = 1e-12 * max(1.0, observed)
    if 2 ** len(d) <= EXACT_LIMIT:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=len(d))))
    else:
        signs = np.random.default_rng(seed).choice((1.0, -1.0), size=(resamples, len(d)))
    return float(np.mean(np.abs((signs * d).mean(axis=1)) >= observed - tolerance))


def bootstrap_interval(
    a: Sequence[float],
    b: Sequence[float],
    *,
    resamples: int = RESAMPLES,
    level: float = LEVEL,
    seed: int = 0,
) -> tuple[float, float] | None:
    """Percentile interval of ``mean(a) - mean(b)``, resampling subjects within each group;
    None when a group is empty."""
    x, y = _as_array(a, "a"), _as_array(b, "b")
    if not len(x) or not len(y):
        return None
    rng = np.random.default_rng(seed)
    diffs = x[rng.integers(0, len(x), (resamples, len(x)))].mean(axis=1) - y[
        rng.integers(0, len(y), (resamples, len(y)))
    ].mean(axis=1)
    tail = (1.0 - level) / 2.0
    lo, hi = np.quantile(diffs, [tail, 1.0 - tail])
    return float(lo), float(hi)


def compare(a: Sequence[float], b: Sequence[float], *, seed: int = 0) -> dict[str, Any]:
    """Group ``a`` against group ``b`` (one outcome per subject): sizes, means, the
    difference with its 95 % interval, and the permutation p."""
    x, y = _as_array(a, "a"), _as_array(b, "b")
    return {
        "n": [len(x), len(y)],
        "mean": [float(x.mean()) if len(x) else None, float(y.mean()) if len(y) else None],
        "difference": float(x.mean() - y.mean()) if len(x) and len(y) else None,
        "ci95": bootstrap_interval(x, y, seed=seed),
        "p": permutation_p(x, y, seed=seed),
    }


def mean_interval(
    values: Sequence[float], *, resamples: int = RESAMPLES, level: float = LEVEL, seed: int = 0
) -> dict[str, Any]:
    """Mean of one group (one value per subject) with its 95 % bootstrap interval."""
    x = _as_array(values, "values")
    if not len(x):
        return {"n": 0, "mean": None, "ci95": None}
    means = x[np.random.default_rng(seed).integers(0, len(x), (resamples, len(x)))].mean(axis=1)
    tail = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [tail, 1.0 - tail])
    return {"n": len(x), "mean": float(x.mean()), "ci95": (float(lo), float(hi))}


def paired(
    a: Mapping[int, float | None], b: Mapping[int, float | None], *, seed: int = 0
) -> dict[str, Any]:
    """Subject -> outcome under two conditions: the subjects that have both, the mean paired
    difference ``a - b`` with its 95 % bootstrap interval, and the sign-flip p."""
    common = [s for s in sorted(set(a) & set(b)) if a[s] is not None and b[s] is not None]
    x = np.array([a[s] for s in common], dtype=float)
    y = np.array([b[s] for s in common], dtype=float)
    interval = mean_interval(x - y, seed=seed) if common else {"mean": None, "ci95": None}
    return {
        "n": len(common),
        "difference": interval["mean"],
        "ci95": interval["ci95"],
        "p": paired_permutation_p(x, y, seed=seed),
    }


def smallest_p(n_a: int, n_b: int) -> float:
    """The smallest two-sided p :func:`permutation_p` can give for groups of ``n_a`` and
    ``n_b`` subjects (1 when either is empty): what a study of that size can decide."""
    if n_a < 1 or n_b < 1:
        return 1.0
    splits = math.comb(n_a + n_b, n_a)
    return (1.0 if n_a != n_b else 2.0) / splits


def across_seeds(
    values: Sequence[float | None],
    level: float = LEVEL,
    bounds: tuple[float, float] | None = None,
) -> dict[str, Any]:
    """Mean of one figure over independent populations (one value per study seed) with its
    Student-t interval, ``mean ± t_{n-1} · sd / sqrt(n)``: each seed is a whole study on a
    new population, so the seeds are the replicates; with 5 of them a bootstrap would only
    resample 5 numbers. Seeds without the figure (None) are left out; one seed gives no
    interval."""
    x = np.array([v for v in values if v is not None], dtype=float)
    if not len(x):
        return {"n": 0, "mean": None, "sd": None, "ci95": None}
    if len(x) == 1:
        return {"n": 1, "mean": float(x[0]), "sd": None, "ci95": None}
    sd = float(x.std(ddof=1))
    half = float(scipy.stats.t.ppf(0.5 + level / 2.0, len(x) - 1)) * sd / math.sqrt(len(x))
    mean = float(x.mean())
    lo, hi = mean - half, mean + half
    if bounds is not None:
        lo, hi = max(lo, bounds[0]), min(hi, bounds[1])
    return {"n": len(x), "mean": mean, "sd": sd, "ci95": (lo, hi)}
