"""Visual place recognition, the pure half: matching query descriptors against references, and its metrics.

Metrics follow VPR-Bench (Zaffar et al., IJCV 2021) so that its published numbers compare:

* Recall@K — the share of queries with a correct reference among their K most similar ones.
* PR-AUC — every query's top-1 match is ranked by its similarity; the precision–recall curve of
  "is the top-1 match correct" over all thresholds, recall counted over the correct top-1 matches
  (VPR-Bench's ``precision_recall_curve(matches, scores)``), area by the trapezoid rule from (0, 1).
* Recall at 100 % precision — the share of all queries accepted at the strictest threshold that
  lets no wrong top-1 match through (the demanding, robotics reading of the figure).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from vtslam_cli.core.appearance.embed import l2_normalise
from vtslam_cli.errors import ConfigError, ShapeError

__all__ = [
    "VprConfig",
    "VprMetrics",
    "Whitening",
    "fit_whitening",
    "sequence_similarity",
    "vpr_metrics",
]


@dataclasses.dataclass(frozen=True)
class VprConfig:
    """Section ``vpr:`` (``vtslam evaluate vpr``).

    Attributes:
        sequence_length: frames matched together, SeqSLAM-style: the similarity of (query q, reference r)
            becomes the mean over the last ``sequence_length`` frames of both sequences, q−k against r−k
            (past frames only, as a robot has them). 1 matches single images.
        whitening_dims: PCA-whitening fitted on the reference descriptors only, keeping this many
            components; 0 switches it off.
        recall_k: the K of the reported Recall@K.
    """

    sequence_length: int = 1
    whitening_dims: int = 0
    recall_k: tuple[int, ...] = (1, 5, 10)

    def __post_init__(self) -> None:
        if self.sequence_length < 1:
            raise ConfigError(f"vpr.sequence_length must be at least 1, got {self.sequence_length}")
        if self.whitening_dims < 0:
            raise ConfigError(f"vpr.whitening_dims must be 0 (off) or positive, got {self.whitening_dims}")
        if not self.recall_k or min(self.recall_k) < 1:
            raise ConfigError(f"vpr.recall_k must list positive K, got {list(self.recall_k)}")


@dataclasses.dataclass(frozen=True)
class VprMetrics:
    """Place-recognition figures of one descriptor on one query/reference set."""

    queries: int  # queries that have at least one true reference
    recall_at_k: dict[int, float]
    pr_auc: float
    recall_at_100_precision: float
    top1: np.ndarray  # (Q,) int64 index of each query's best reference
    top1_similarity: np.ndarray  # (Q,) float64
    top1_correct: np.ndarray  # (Q,) bool


@dataclasses.dataclass(frozen=True)
class Whitening:
    """PCA-whitening: ``l2((x − mean) @ projection)``."""

    mean: np.ndarray  # (D,) float64
    projection: np.ndarray  # (D, k) float64

    def apply(self, descriptors: np.ndarray) -> np.ndarray:
        """(N, D) → (N, k) float32, unit rows."""
        if descriptors.ndim != 2 or descriptors.shape[1] != len(self.mean):
            raise ShapeError(f"expected (N, {len(self.mean)}) descriptors, got shape {descriptors.shape}")
        return l2_normalise((descriptors - self.mean) @ self.projection)


def fit_whitening(reference: np.ndarray, dims: int) -> Whitening:
    """PCA-whitening of ``reference`` (N, D) keeping ``min(dims, N − 1, D)`` components."""
    if reference.ndim != 2 or len(reference) < 2:
        raise ShapeError(f"whitening needs at least two (N, D) reference descriptors, got shape {reference.shape}")
    if dims < 1:
        raise ShapeError(f"whitening needs at least one component, got {dims}")
    data = np.asarray(reference, dtype=np.float64)
    mean = data.mean(axis=0)
    _, singular, vt = np.linalg.svd(data - mean, full_matrices=False)
    keep = int(min(dims, len(data) - 1, data.shape[1], np.count_nonzero(singular > 1e-9 * singular[0])))
    projection = vt[:keep].T / singular[:keep]
    return Whitening(mean, projection)


def sequence_similarity(similarity: np.ndarray, length: int) -> np.ndarray:
    """Causal sequence matching: the mean of ``similarity[q − k, r − k]`` over k = 0 … length − 1.

    Terms that fall before the first query or reference are left out of the mean, so early queries
    use the shorter sequence they have. Assumes query and reference traverse at the same pace.

    Args:
        similarity: (Q, R) single-image similarities.
        length: frames per sequence (1 returns a copy).
    """
    if similarity.ndim != 2:
        raise ShapeError(f"expected a (Q, R) similarity matrix, got shape {similarity.shape}")
    if length < 1:
        raise ShapeError(f"sequence length must be at least 1, got {length}")
    sim = np.asarray(similarity, dtype=np.float64)
    total = sim.copy()
    count = np.ones_like(sim)
    for k in range(1, min(length, *sim.shape)):
        total[k:, k:] += sim[:-k, :-k]
        count[k:, k:] += 1.0
    return total / count


def _pr_auc(scores: np.ndarray, correct: np.ndarray) -> float:
    """Area under the precision–recall curve of ``correct`` ranked by ``scores`` (VPR-Bench's convention)."""
    positives = int(correct.sum())
    if positives == 0:
        return 0.0
    order = np.argsort(-scores, kind="stable")
    sorted_scores, sorted_correct = scores[order], correct[order]
    # One point per distinct threshold: the last index of each run of equal scores.
    last = np.r_[np.flatnonzero(np.diff(sorted_scores) != 0), len(sorted_scores) - 1]
    tp = np.cumsum(sorted_correct)[last]
    accepted = last + 1
    precision = np.r_[1.0, tp / accepted]
    recall = np.r_[0.0, tp / positives]
    return float(np.sum(np.diff(recall) * (precision[1:] + precision[:-1]) / 2.0))


def _recall_at_full_precision(scores: np.ndarray, correct: np.ndarray, queries: int) -> float:
    order = np.argsort(-scores, kind="stable")
    sorted_scores, sorted_correct = scores[order], correct[order]
    wrong = np.flatnonzero(~sorted_correct)
    if len(wrong) == 0:
        return float(sorted_correct.sum() / queries)
    # Accept only scores strictly above the best-scoring wrong match.
    accepted = sorted_scores > sorted_scores[wrong[0]]
    return float(np.count_nonzero(accepted & sorted_correct) / queries)


def vpr_metrics(
    similarity: np.ndarray, true_references: Sequence[Sequence[int]], recall_k: Sequence[int] = (1, 5, 10)
) -> VprMetrics:
    """Recall@K, PR-AUC and recall at 100 % precision of a query × reference similarity matrix.

    Args:
        similarity: (Q, R) similarities, higher is more alike.
        true_references: for each query, the reference indices that show the same place. Queries with
            none are left out of every figure.
        recall_k: the K of Recall@K.
    """
    if similarity.ndim != 2 or 0 in similarity.shape:
        raise ShapeError(f"expected a non-empty (Q, R) similarity matrix, got shape {similarity.shape}")
    n_query, n_ref = similarity.shape
    if len(true_references) != n_query:
        raise ShapeError(f"{len(true_references)} ground-truth lists for {n_query} queries")
    truth = np.zeros((n_query, n_ref), dtype=bool)
    for q, refs in enumerate(true_references):
        refs = np.asarray(list(refs), dtype=np.int64)
        if len(refs) and (refs.min() < 0 or refs.max() >= n_ref):
            raise ShapeError(f"query {q}: reference indices {refs.tolist()} outside 0 … {n_ref - 1}")
        truth[q, refs] = True
    has_truth = truth.any(axis=1)
    queries = int(has_truth.sum())
    if queries == 0:
        raise ShapeError("no query has a true reference")
    sim = np.asarray(similarity, dtype=np.float64)
    ranked = np.argsort(-sim, axis=1, kind="stable")  # (Q, R)
    hits = np.take_along_axis(truth, ranked, axis=1)  # (Q, R) bool, in rank order
    first_hit = np.where(hits.any(axis=1), hits.argmax(axis=1), n_ref)
    recall = {int(k): float(np.count_nonzero(first_hit[has_truth] < k) / queries) for k in recall_k}
    top1 = ranked[:, 0]
    top1_similarity = sim[np.arange(n_query), top1]
    top1_correct = truth[np.arange(n_query), top1]
    scores, correct = top1_similarity[has_truth], top1_correct[has_truth]
    return VprMetrics(
        queries=queries,
        recall_at_k=recall,
        pr_auc=_pr_auc(scores, correct),
        recall_at_100_precision=_recall_at_full_precision(scores, correct, queries),
        top1=top1.astype(np.int64),
        top1_similarity=top1_similarity,
        top1_correct=top1_correct,
    )
