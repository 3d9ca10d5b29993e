import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vtslam_cli.core.evaluation.vpr import VprConfig, fit_whitening, sequence_similarity, vpr_metrics
from vtslam_cli.errors import ConfigError, ShapeError


def diagonal_truth(n: int, tolerance: int = 0) -> list[list[int]]:
    return [[j for j in range(i - tolerance, i + tolerance + 1) if 0 <= j < n] for i in range(n)]


class TestVprMetrics:
    def test_perfect(self) -> None:
        metrics = vpr_metrics(np.eye(5), diagonal_truth(5))
        assert metrics.recall_at_k == {1: 1.0, 5: 1.0, 10: 1.0}
        assert metrics.pr_auc == pytest.approx(1.0)
        assert metrics.recall_at_100_precision == 1.0
        assert metrics.top1.tolist() == [0, 1, 2, 3, 4]

    def test_hand_computed(self) -> None:
        # Top-1 matches: q0 → r0 (0.9, right), q1 → r2 (0.8, wrong), q2 → r2 (0.7, right).
        similarity = np.array([[0.9, 0.1, 0.0], [0.0, 0.5, 0.8], [0.1, 0.2, 0.7]])
        metrics = vpr_metrics(similarity, [[0], [1], [2]], recall_k=(1, 2))
        assert metrics.recall_at_k == {1: pytest.approx(2 / 3), 2: 1.0}
        # PR points (recall over the 2 right matches): (0, 1), (0.5, 1), (0.5, 0.5), (1, 2/3).
        assert metrics.pr_auc == pytest.approx(0.5 + 0.5 * (0.5 + 2 / 3) / 2)
        # Only the 0.9 match beats the best wrong one (0.8): 1 of 3 queries.
        assert metrics.recall_at_100_precision == pytest.approx(1 / 3)
        assert metrics.top1_correct.tolist() == [True, False, True]

    def test_tied_scores_form_one_threshold(self) -> None:
        similarity = np.array([[0.5, 0.0], [0.0, 0.5], [0.5, 0.0]])
        metrics = vpr_metrics(similarity, [[0], [1], [1]])
        # One threshold accepts all three (2 right): the curve is (0, 1) → (1, 2/3).
        assert metrics.pr_auc == pytest.approx((1 + 2 / 3) / 2)
        assert metrics.recall_at_100_precision == 0.0

    def test_queries_without_truth_are_left_out(self) -> None:
        similarity = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
        metrics = vpr_metrics(similarity, [[0], [1], []])
        assert metrics.queries == 2 and metrics.recall_at_k[1] == 1.0

    def test_all_wrong(self) -> None:
        metrics = vpr_metrics(np.eye(3), [[1], [2], [0]], recall_k=(1,))
        assert metrics.recall_at_k[1] == 0.0 and metrics.pr_auc == 0.0 and metrics.recall_at_100_precision == 0.0

    @pytest.mark.parametrize(
        ("similarity", "truth", "match"),
        [
            (np.ones(3), [[0]], "similarity"),
            (np.ones((2, 2)), [[0]], "ground-truth"),
            (np.ones((1, 2)), [[5]], "outside"),
            (np.ones((1, 2)), [[]], "no query"),
        ],
    )
    def test_bad_input(self, similarity: np.ndarray, truth: list[list[int]], match: str) -> None:
        with pytest.raises(ShapeError, match=match):
            vpr_metrics(similarity, truth)

    @settings(max_examples=30, deadline=None)
    @given(st.integers(0, 10_000), st.integers(2, 12))
    def test_recall_grows_with_k_and_bounds_hold(self, seed: int, n: int) -> None:
        similarity = np.random.default_rng(seed).random((n, n))
        metrics = vpr_metrics(similarity, diagonal_truth(n, 1), recall_k=(1, 2, 3, n))
        recalls = [metrics.recall_at_k[k] for k in (1, 2, 3, n)]
        assert recalls == sorted(recalls) and recalls[-1] == 1.0
        assert 0.0 <= metrics.recall_at_100_precision <= metrics.recall_at_k[1]
        assert 0.0 <= metrics.pr_auc <= 1.0

    def test_input_untouched(self) -> None:
        similarity = np.random.default_rng(3).random((4, 4))
        before = similarity.copy()
        vpr_metrics(similarity, diagonal_truth(4))
        assert np.array_equal(similarity, before)


class TestSequenceSimilarity:
    def test_length_one_is_a_copy(self) -> None:
        similarity = np.random.default_rng(0).random((4, 5))
        out = sequence_similarity(similarity, 1)
        assert np.array_equal(out, similarity) and out is not similarity

    def test_hand_computed(self) -> None:
        similarity = np.arange(9, dtype=float).reshape(3, 3)
        out = sequence_similarity(similarity, 2)
        assert out[2, 2] == pytest.approx((8 + 4) / 2)
        assert out[0, 2] == pytest.approx(2)  # no earlier query: the single-image value
        assert out[2, 0] == pytest.approx(6)  # no earlier reference either

    def test_causal(self) -> None:
        rng = np.random.default_rng(1)
        similarity = rng.random((6, 6))
        changed = similarity.copy()
        changed[4:] = rng.random((2, 6))
        assert np.array_equal(sequence_similarity(similarity, 3)[:4], sequence_similarity(changed, 3)[:4])

    def test_recovers_a_noisy_diagonal(self) -> None:
        rng = np.random.default_rng(2)
        similarity = rng.random((40, 40)) + 0.6 * np.eye(40)
        single = vpr_metrics(similarity, diagonal_truth(40)).recall_at_k[1]
        sequence = vpr_metrics(sequence_similarity(similarity, 5), diagonal_truth(40)).recall_at_k[1]
        assert sequence > single and sequence > 0.85

    def test_bad(self) -> None:
        with pytest.raises(ShapeError):
            sequence_similarity(np.ones(3), 2)
        with pytest.raises(ShapeError):
            sequence_similarity(np.ones((2, 2)), 0)


class TestWhitening:
    def test_reference_becomes_white(self) -> None:
        rng = np.random.default_rng(4)
        reference = rng.normal(size=(50, 8)) @ rng.normal(size=(8, 8)) + 3.0
        whitening = fit_whitening(reference, 5)
        projected = (reference - whitening.mean) @ whitening.projection
        assert whitening.projection.shape == (8, 5)
        assert np.allclose(projected.T @ projected, np.eye(5), atol=1e-9)
        out = whitening.apply(reference)
        assert out.shape == (50, 5) and np.allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-5)

    def test_components_capped_by_samples(self) -> None:
        reference = np.random.default_rng(5).normal(size=(4, 10))
        assert fit_whitening(reference, 100).projection.shape == (10, 3)

    def test_bad(self) -> None:
        with pytest.raises(ShapeError):
            fit_whitening(np.ones((1, 3)), 2)
        with pytest.raises(ShapeError, match=r"\(N, 3\)"):
            fit_whitening(np.random.default_rng(0).random((5, 3)), 2).apply(np.ones((2, 4)))


class TestVprConfig:
    @pytest.mark.parametrize(("key", "value"), [("sequence_length", 0), ("whitening_dims", -1), ("recall_k", ())])
    def test_rejects(self, key: str, value: object) -> None:
        with pytest.raises(ConfigError, match=key):
            VprConfig(**{key: value})  # type: ignore[arg-type]
