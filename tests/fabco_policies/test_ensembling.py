"""Temporal ensembling of action chunks (paper Eq. temporal_ensemble)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fabco_policies.ensembling import TemporalEnsembler, ensemble_weights

SETTINGS = settings(max_examples=40, deadline=None)


def _reference(chunks: np.ndarray, newest_first: bool) -> np.ndarray:
    """Direct evaluation: a_t = sum_j w[j] a_{t|t-j} / sum_j w[j] over existing j (age)."""
    n_steps, k, _ = chunks.shape
    w = ensemble_weights(k, newest_first)
    out = []
    for t in range(n_steps):
        ages = range(min(k, t + 1))
        num = sum(w[j] * chunks[t - j, j] for j in ages)
        out.append(num / sum(w[j] for j in ages))
    return np.array(out)


def test_ensemble_weights() -> None:
    np.testing.assert_array_equal(ensemble_weights(), [8, 7, 6, 5, 4, 3, 2, 1])
    np.testing.assert_array_equal(ensemble_weights(8, newest_first=False), np.arange(1, 9))
    np.testing.assert_array_equal(ensemble_weights(1), [1.0])


@pytest.mark.parametrize("k", [0, -1, 2.5, True])
def test_bad_k(k: object) -> None:
    with pytest.raises(ValueError, match="k"):
        ensemble_weights(k)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="k"):
        TemporalEnsembler(k, 6)  # type: ignore[arg-type]


def test_bad_action_dim_and_chunk_shape() -> None:
    with pytest.raises(ValueError, match="action_dim"):
        TemporalEnsembler(8, 0)
    te = TemporalEnsembler(8, 6)
    with pytest.raises(ValueError, match="chunk"):
        te.update(np.zeros((7, 6)))


@SETTINGS
@given(
    st.integers(1, 10),
    st.integers(1, 7),
    st.floats(-5.0, 5.0),
    st.booleans(),
)
def test_constant_chunks_give_constant(k: int, dim: int, value: float, newest_first: bool) -> None:
    te = TemporalEnsembler(k, dim, newest_first)
    chunk = np.full((k, dim), value)
    for _ in range(3 * k):
        np.testing.assert_allclose(te.update(chunk), value, rtol=1e-12, atol=1e-12)


def _labelled_chunks(k: int, n_steps: int) -> np.ndarray:
    """chunks[s, j, 0] = 10 s + j: the prediction made at step s for step s + j."""
    s = np.arange(n_steps)[:, None]
    j = np.arange(k)[None, :]
    return (10.0 * s + j)[:, :, None]


@pytest.mark.parametrize(
    ("newest_first", "expected"),
    [
        # w by age = [3, 2, 1]
        # t=0: 0 | t=1: (3*10 + 2*1)/5 | t=2: (3*20 + 2*11 + 1*2)/6 | t=3: (3*30 + 2*21 + 12)/6
        (True, [0.0, 6.4, 14.0, 24.0]),
        # w by age = [1, 2, 3]
        # t=0: 0 | t=1: (10 + 2*1)/3 | t=2: (20 + 2*11 + 3*2)/6 | t=3: (30 + 2*21 + 3*12)/6
        (False, [0.0, 4.0, 8.0, 18.0]),
    ],
)
def test_hand_computed_k3(newest_first: bool, expected: list[float]) -> None:
    te = TemporalEnsembler(3, 1, newest_first)
    chunks = _labelled_chunks(3, 4)
    got = [te.update(c)[0] for c in chunks]
    np.testing.assert_allclose(got, expected)


def test_first_steps_renormalise() -> None:
    te = TemporalEnsembler(8, 1)
    # Only a_{0|0} exists at t = 0, so it is returned as is, whatever its weight.
    assert te.update(np.full((8, 1), 5.0))[0] == 5.0
    # At t = 1: a_{1|1} = 1 (weight 8), a_{1|0} = 5 (weight 7).
    np.testing.assert_allclose(te.update(np.ones((8, 1)))[0], (8 * 1 + 7 * 5) / 15)


@pytest.mark.parametrize("newest_first", [True, False])
@pytest.mark.parametrize("k", [1, 2, 8])
def test_matches_reference_over_long_run(k: int, newest_first: bool) -> None:
    rng = np.random.default_rng(k)
    chunks = rng.normal(size=(5 * k + 3, k, 6))
    te = TemporalEnsembler(k, 6, newest_first)
    got = np.array([te.update(c) for c in chunks])
    np.testing.assert_allclose(got, _reference(chunks, newest_first), rtol=1e-12, atol=1e-12)


def test_k1_returns_first_action() -> None:
    te = TemporalEnsembler(1, 2)
    np.testing.assert_array_equal(te.update([[1.0, 2.0]]), [1.0, 2.0])
    np.testing.assert_array_equal(te.update([[3.0, 4.0]]), [3.0, 4.0])


def test_reset_forgets_pending_predictions() -> None:
    rng = np.random.default_rng(1)
    first = rng.normal(size=(5, 8, 6))
    second = rng.normal(size=(12, 8, 6))
    te = TemporalEnsembler(8, 6)
    for c in first:
        te.update(c)
    te.reset()
    got = np.array([te.update(c) for c in second])
    np.testing.assert_allclose(got, _reference(second, True), rtol=1e-12)


def test_returned_action_is_independent() -> None:
    te = TemporalEnsembler(2, 1)
    a0 = te.update(np.zeros((2, 1)))
    a0[0] = 99.0
    assert te.update(np.zeros((2, 1)))[0] == 0.0
