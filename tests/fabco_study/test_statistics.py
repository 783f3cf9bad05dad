"""Subject-level statistics of the study: permutation tests, intervals, one outcome per
subject."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fabco_study.statistics import (
    across_seeds,
    bootstrap_interval,
    compare,
    paired,
    paired_permutation_p,
    permutation_p,
    smallest_p,
    subject_outcomes,
)


def test_one_outcome_per_subject_whatever_the_number_of_rollouts():
    runs = [
        {"subject": 0, "success": True, "hausdorff": 0.01},
        {"subject": 0, "success": False, "hausdorff": 0.03},
        {"subject": 1, "success": True, "hausdorff": None},
    ]
    outcomes = subject_outcomes(runs)
    assert outcomes[0] == {
        "success": 0.5,
        "hausdorff": pytest.approx(0.02),
        "hausdorff_spread": pytest.approx(0.02),
        "rollouts": 2,
    }
    assert outcomes[1]["hausdorff"] is None and outcomes[1]["success"] == 1.0
    assert subject_outcomes(runs * 3)[0]["success"] == 0.5


def test_exact_permutation_p_by_hand():
    # 4 of 5 subjects succeed under A, none of 15 under B: only the splits putting the four
    # successes in A's group of 5 are as extreme: 16 of C(20, 5) = 15504.
    p = permutation_p([1, 1, 1, 1, 0], [0] * 15)
    assert p == pytest.approx(16 / 15504)
    assert permutation_p([1.0, 2.0], [1.0, 2.0]) == 1.0
    assert permutation_p([], [1.0]) is None


def test_monte_carlo_permutation_p_agrees_with_the_exact_one():
    rng = np.random.default_rng(0)
    a, b = rng.normal(0.5, 1, 12), rng.normal(0, 1, 12)  # C(24, 12) > the exact limit
    p = permutation_p(a, b, seed=1)
    assert p == permutation_p(a, b, seed=1) and 0 < p <= 1
    exact = permutation_p(a[:8], b[:8])  # C(16, 8) = 12870 splits: enumerated
    sampled = permutation_p(a[:8], b[:8], seed=2, exact_limit=0)
    assert sampled == pytest.approx(exact, abs=0.01)


def test_paired_sign_flip_p_and_its_floor():
    assert paired_permutation_p([1, 1, 1, 1, 1], [0] * 5) == pytest.approx(2 / 32)
    result = paired({0: 1.0, 1: 0.5, 2: None}, {0: 0.0, 1: 0.5, 3: 1.0})
    assert result["n"] == 2 and result["difference"] == pytest.approx(0.5)


def test_bootstrap_interval_contains_the_difference():
    lo, hi = bootstrap_interval([0.8, 0.9, 1.0, 0.7], [0.1, 0.2, 0.0, 0.3])
    assert lo <= 0.7 <= hi and lo > 0
    summary = compare([0.8, 0.9, 1.0, 0.7], [0.1, 0.2, 0.0, 0.3])
    assert summary["difference"] == pytest.approx(0.7) and summary["p"] < 0.05


def test_smallest_attainable_p():
    assert smallest_p(1, 3) == 0.25
    assert smallest_p(5, 15) == pytest.approx(1 / 15504)
    assert smallest_p(2, 2) == pytest.approx(2 / 6)
    assert smallest_p(0, 3) == 1.0


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(0, 1), min_size=1, max_size=5),
    st.lists(st.floats(0, 1), min_size=1, max_size=5),
)
def test_permutation_p_is_a_probability_and_symmetric(a, b):
    p = permutation_p(a, b)
    assert 0 < p <= 1
    assert permutation_p(b, a) == pytest.approx(p)
    assert p >= smallest_p(len(a), len(b)) - 1e-12


def test_bad_outcomes_are_refused():
    with pytest.raises(ValueError, match="finite"):
        permutation_p([np.nan], [1.0])


def test_figures_across_seeds_get_a_student_t_interval():
    summary = across_seeds([0.2, None, 0.4, 0.6])  # a seed without the figure is left out
    assert summary["n"] == 3 and summary["mean"] == pytest.approx(0.4)
    half = 4.302653 * 0.2 / np.sqrt(3)  # t(0.975, 2 degrees of freedom)
    assert summary["ci95"] == pytest.approx((0.4 - half, 0.4 + half), rel=1e-5)
    assert across_seeds([0.0, 0.0, 1.0], bounds=(0.0, 1.0))["ci95"][0] == 0.0  # a fraction
    assert across_seeds([0.7])["ci95"] is None
    assert across_seeds([None])["mean"] is None
