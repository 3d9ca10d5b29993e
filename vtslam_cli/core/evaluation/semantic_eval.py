"""Measures of natural-language goals: Recall@k, MRR, rejection AUROC, accepted-precision/coverage, threshold fit.

A labelled query either expects one of a set of room categories (a *positive*: some node of the map
has one of them) or a place the map does not hold (a *negative*, ``none``). Ranking measures use the
positives; rejection measures use the best node score of every query as the statistic that should be
high for positives and low for negatives.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from vtslam_cli.core.places import CATEGORY_NAMES, normalise_category
from vtslam_cli.core.result import Result, Section, fmt
from vtslam_cli.core.semantics.semantic import rank_nodes
from vtslam_cli.errors import ShapeError

__all__ = [
    "CurvePoint",
    "LabelledQuery",
    "QueryEvaluation",
    "RankingResult",
    "RoomTypeEvaluation",
    "auroc",
    "evaluate_queries",
    "evaluate_room_types",
    "fit_threshold",
    "precision_coverage",
    "ranking_measures",
    "room_type_of_category",
]


@dataclasses.dataclass(frozen=True)
class LabelledQuery:
    """A query with its language and the room categories that answer it (empty: no such place)."""

    text: str
    lang: str
    expect: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class RankingResult:
    """Recall@1, Recall@3 and mean reciprocal rank over the positive queries (NaN when there are none)."""

    recall_at_1: float
    recall_at_3: float
    mrr: float
    queries: int
    first_relevant_rank: tuple[int, ...]  # 1-based rank of the first relevant node per query (0: none in map)


def ranking_measures(ranked_relevance: Sequence[Sequence[bool]]) -> RankingResult:
    """Measures from each positive query's full ranking, given as relevance flags in rank order."""
    ranks = []
    for flags in ranked_relevance:
        hits = np.flatnonzero(np.asarray(flags, dtype=bool))
        ranks.append(int(hits[0]) + 1 if len(hits) else 0)
    r = np.asarray(ranks, dtype=np.int64)
    if len(r) == 0:
        return RankingResult(float("nan"), float("nan"), float("nan"), 0, ())
    found = r > 0
    return RankingResult(
        recall_at_1=float(np.mean(found & (r <= 1))),
        recall_at_3=float(np.mean(found & (r <= 3))),
        mrr=float(np.mean(np.where(found, 1.0 / np.maximum(r, 1), 0.0))),
        queries=len(r),
        first_relevant_rank=tuple(ranks),
    )


def auroc(positive: np.ndarray, negative: np.ndarray) -> float:
    """Area under the ROC curve of a score meant to be higher for positives (ties count half).

    NaN when either side is empty.
    """
    pos = np.asarray(positive, dtype=np.float64).reshape(-1)
    neg = np.asarray(negative, dtype=np.float64).reshape(-1)
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    greater = (pos[:, None] > neg[None, :]).mean()
    ties = (pos[:, None] == neg[None, :]).mean()
    return float(greater + 0.5 * ties)


@dataclasses.dataclass(frozen=True)
class CurvePoint:
    """At ``threshold``: share of all queries answered, and share of the answered that were right."""

    threshold: float
    coverage: float
    accepted_precision: float


def precision_coverage(best_score: np.ndarray, correct: np.ndarray) -> list[CurvePoint]:
    """Accepted-precision/coverage curve, one point per distinct score, highest threshold first.

    ``best_score`` (Q,) is each query's best node score; ``correct`` (Q,) is True when answering that
    query (not rejecting it) gives a right top-1 node — always False for a ``none`` query.
    """
    score = np.asarray(best_score, dtype=np.float64).reshape(-1)
    ok = np.asarray(correct, dtype=bool).reshape(-1)
    if score.shape != ok.shape:
        raise ShapeError(f"best_score {score.shape} and correct {ok.shape} must have one entry per query")
    points = []
    for threshold in np.unique(score)[::-1]:
        accepted = score >= threshold
        points.append(CurvePoint(float(threshold), float(accepted.mean()), float(ok[accepted].mean())))
    return points


def fit_threshold(positive: np.ndarray, negative: np.ndarray) -> float:
    """Threshold maximising Youden's J (true-accept rate − false-accept rate); midpoint between scores.

    Of the first run of thresholds reaching the best J the middle is taken, so that the fit does not
    sit on a training score.
    """
    pos = np.asarray(positive, dtype=np.float64).reshape(-1)
    neg = np.asarray(negative, dtype=np.float64).reshape(-1)
    if len(pos) == 0 or len(neg) == 0:
        raise ShapeError(f"fit_threshold needs positives and negatives, got {len(pos)} and {len(neg)}")
    values = np.unique(np.concatenate([pos, neg]))
    mid = (values[:-1] + values[1:]) / 2
    mid = np.where(mid > values[:-1], mid, values[1:])  # scores too close to have a float between them
    below = min(values[0] - 1e-6, np.nextafter(values[0], -np.inf))
    above = max(values[-1] + 1e-6, np.nextafter(values[-1], np.inf))
    candidates = np.concatenate([[below], mid, [above]])
    j = np.array([(pos >= t).mean() - (neg >= t).mean() for t in candidates])
    best = np.isclose(j, j.max())
    first = int(np.argmax(best))
    last = first
    while last + 1 < len(best) and best[last + 1]:
        last += 1
    return float((candidates[first] + candidates[last]) / 2)


@dataclasses.dataclass(frozen=True)
class QueryEvaluation:
    """Every measure of one language (or ``all``) at the configured threshold ``min_score``.

    ``positives`` are queries whose expected category is in the map; the others (``none`` queries and
    queries for categories the map lacks) are ``negatives``. ``coverage`` is the share of all queries
    answered and ``accepted_precision`` the share of answered ones whose top-1 node is right.
    """

    language: str
    queries: int
    positives: int
    negatives: int
    recall_at_1: float
    recall_at_3: float
    mrr: float
    rejection_auroc: float
    min_score: float
    true_accept_rate: float
    false_accept_rate: float
    coverage: float
    accepted_precision: float
    fitted_min_score: float  # Youden's J optimum on these queries (NaN without both kinds)
    curve: tuple[CurvePoint, ...]


def evaluate_queries(
    queries: Sequence[LabelledQuery],
    scores: np.ndarray,
    tiebreak: np.ndarray,
    node_id: np.ndarray,
    node_category: Sequence[str | None],
    min_score: float,
    second: np.ndarray | None = None,
    visited_categories: Sequence[str] = (),  # a fused map: categories its recordings visited count as present
) -> dict[str, QueryEvaluation]:
    """Measures per language and over ``all`` from query scores (Q, K) against a map's K nodes.

    Nodes are ranked by score, then ``tiebreak`` (Q, K), then ``second`` (Q, K), then id, exactly as
    ``vtslam query`` ranks them (:func:`vtslam_cli.core.semantics.semantic.rank_nodes`).
    """
    scores = np.asarray(scores, dtype=np.float64)
    tiebreak = np.asarray(tiebreak, dtype=np.float64)
    if scores.shape != (len(queries), len(node_category)) or tiebreak.shape != scores.shape:
        raise ShapeError(f"scores and tiebreak must be ({len(queries)}, {len(node_category)}), got {scores.shape} "
                         f"and {tiebreak.shape}")
    categories = np.array([normalise_category(c) if c else "" for c in node_category], dtype=object)
    present = (set(categories.tolist()) - {""}) | {normalise_category(c) for c in visited_categories}
    best = scores.max(axis=1) if scores.shape[1] else np.full(len(queries), -np.inf)
    positive = np.zeros(len(queries), dtype=bool)
    top1_right = np.zeros(len(queries), dtype=bool)
    relevance: list[np.ndarray] = []
    for i, query in enumerate(queries):
        wanted = {normalise_category(c) for c in query.expect}
        positive[i] = bool(wanted & present)
        order = rank_nodes(scores[i], tiebreak[i], node_id, second=None if second is None else second[i])
        flags = np.array([categories[r] in wanted for r in order], dtype=bool)
        relevance.append(flags)
        top1_right[i] = positive[i] and len(flags) > 0 and bool(flags[0])
    langs = sorted({q.lang for q in queries})
    out: dict[str, QueryEvaluation] = {}
    for lang in [*langs, "all"]:
        sel = np.array([lang in ("all", q.lang) for q in queries], dtype=bool)
        pos, neg = sel & positive, sel & ~positive
        ranking = ranking_measures([relevance[i] for i in np.flatnonzero(pos)])
        accepted = sel & (best >= min_score)
        try:
            fitted = fit_threshold(best[pos], best[neg])
        except ShapeError:
            fitted = float("nan")
        out[lang] = QueryEvaluation(
            language=lang,
            queries=int(sel.sum()),
            positives=int(pos.sum()),
            negatives=int(neg.sum()),
            recall_at_1=ranking.recall_at_1,
            recall_at_3=ranking.recall_at_3,
            mrr=ranking.mrr,
            rejection_auroc=auroc(best[pos], best[neg]),
            min_score=float(min_score),
            true_accept_rate=float(accepted[pos].mean()) if pos.any() else float("nan"),
            false_accept_rate=float(accepted[neg].mean()) if neg.any() else float("nan"),
            coverage=float(accepted[sel].mean()) if sel.any() else float("nan"),
            accepted_precision=float(top1_right[accepted].mean()) if accepted.any() else float("nan"),
            fitted_min_score=fitted,
            curve=tuple(precision_coverage(best[sel], top1_right[sel])),
        )
    return out


def room_type_of_category(category: str, room_types: Sequence[tuple[str, ...]]) -> int | None:
    """Index of the room type (each given by its names: name first, then ``also``) that a COLD category is,
    or None where the building's list has none.

    A room type is a category whose COLD name (``CATEGORY_NAMES``) is one of its names; failing that, the
    one named by the last word(s) of that name, as the generic kind it is: a one-person or large office is
    an ``office`` where the building lists only offices.
    """
    name = CATEGORY_NAMES.get(normalise_category(category))
    if name is None:
        return None
    for i, names in enumerate(room_types):
        if name in names:
            return i
    words = name.split()
    for start in range(1, len(words)):
        tail = " ".join(words[start:])
        for i, names in enumerate(room_types):
            if tail in names:
                return i
    return None


@dataclasses.dataclass(frozen=True)
class RoomTypeEvaluation:
    """How many nodes got their true room type (``vtslam evaluate labels``).

    ``scored`` nodes have a true category that is not a doorway; ``uncovered`` of them have one the
    building's room types do not name (always wrong: the list misses a room of the building), and
    ``unknown`` of them were given no room type. ``confusion`` counts (true, given) pairs, given ``""``
    where unknown, most frequent first.
    """

    nodes: int
    scored: int
    correct: int
    unknown: int
    uncovered: int
    accuracy: float
    confusion: tuple[tuple[str, str, int], ...]

    def as_dict(self) -> dict[str, object]:
        """snake_case keys, plain numbers and the confusions as [true, given, nodes] (for ``--json``)."""
        return {"nodes": self.nodes, "scored": self.scored, "correct": self.correct, "unknown": self.unknown,
                "uncovered": self.uncovered, "room_type_accuracy": self.accuracy,
                "confusion": [list(c) for c in self.confusion]}

    def as_result(self, run: str) -> Result:
        """``vtslam evaluate labels``' report on the map ``run``: accuracy with its target, then the confusions."""
        rows = (
            ("room-type accuracy", fmt(self.accuracy), "≥ 0.85"),
            ("nodes right / scored / in the map", f"{self.correct} / {self.scored} / {self.nodes}", ""),
            ("scored nodes of unknown room type", str(self.unknown), ""),
            ("scored nodes of a room the building's list lacks", str(self.uncovered), ""),
        )
        wrong = tuple((truth, given or "unknown", str(n)) for truth, given, n in self.confusion)
        return Result(self.as_dict(), (
            Section(f"room types of {run} against the nodes' ground-truth categories", ("measure", "value", "target"),
                    rows, right=("value", "target")),
            *((Section("wrong room types", ("true", "given", "nodes"), wrong, right=("nodes",)),) if wrong else ()),
        ))


def evaluate_room_types(given: Sequence[str | None], node_category: Sequence[str | None],
                        room_types: Sequence[tuple[str, ...]]) -> RoomTypeEvaluation:
    """Room-type accuracy of ``given`` (a room type name or None per node) against each node's ground-truth
    COLD category, the truth being the room type of ``room_types`` that category is
    (:func:`room_type_of_category`). Nodes without a category, and doorway nodes, are not scored."""
    if len(given) != len(node_category):
        raise ShapeError(f"{len(given)} room types for {len(node_category)} nodes")
    pairs: dict[tuple[str, str], int] = {}
    scored = correct = unknown = uncovered = 0
    for room, category in zip(given, node_category, strict=True):
        code = normalise_category(category) if category else ""
        if not code or code == "DW":
            continue
        scored += 1
        index = room_type_of_category(code, room_types)
        truth = room_types[index][0] if index is not None else CATEGORY_NAMES.get(code, code)
        uncovered += index is None
        unknown += room is None
        if index is not None and room == truth:
            correct += 1
        else:
            key = (truth, room or "")
            pairs[key] = pairs.get(key, 0) + 1
    confusion = tuple((t, g, n) for (t, g), n in sorted(pairs.items(), key=lambda kv: (-kv[1], kv[0])))
    return RoomTypeEvaluation(len(given), scored, correct, unknown, uncovered,
                              correct / scored if scored else float("nan"), confusion)
