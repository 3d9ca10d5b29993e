"""Stages ``query``, ``route`` and ``evaluate query``: natural-language goals against a labelled map.

:func:`load_semantic_map` reads a graph and its labels once; a :class:`QueryEngine` holds the text
encoder (the one the labels were embedded with) and the background embeddings, so that a warm query
costs one sentence embedding and a matrix product.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vtslam_cli.core.evaluation.semantic_eval import LabelledQuery, QueryEvaluation, evaluate_queries
from vtslam_cli.core.mapping.graph import Graph
from vtslam_cli.core.mapping.route import Route, nearest_node, shortest_route
from vtslam_cli.core.result import Result, Section, fmt
from vtslam_cli.core.semantics.config import LabelConfig, QueryConfig, QueryMethod, RoomType, TextEncoderName
from vtslam_cli.core.semantics.semantic import QueryScores, rank_nodes, score_queries
from vtslam_cli.errors import ArtefactError, InputError, NoMatchError
from vtslam_cli.io.graph_store import read_graph, read_graph_manifest
from vtslam_cli.io.labels_store import LabelEmbeddings, NodeLabel, read_label_embeddings, read_labels
from vtslam_cli.io.schemas import LABELS, NODES
from vtslam_cli.io.vocabulary_files import read_languages
from vtslam_cli.models.text import TextEncoder, load_text_encoder
from vtslam_cli.stages.fused_truth import visited_categories

__all__ = [
    "Answer",
    "Match",
    "QueryEngine",
    "RouteAnswer",
    "SemanticMap",
    "load_semantic_map",
    "parse_start",
]


@dataclasses.dataclass(frozen=True)
class SemanticMap:
    """A graph with its labels and label embeddings (rows of ``labels`` follow ``graph.node_id``)."""

    graph: Graph
    labels: tuple[NodeLabel, ...]
    embeddings: LabelEmbeddings
    text_encoder: TextEncoderName
    run_dir: Path
    languages: tuple[str, ...] = ()  # label.languages the labels were made with (their background places too)
    rooms: tuple[RoomType, ...] = ()  # label.rooms the labels were made with: the building's room types


def load_semantic_map(run_dir: Path) -> SemanticMap:
    """Read ``RUN``'s labels and the graph they were made from (refusing labels of another graph)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ArtefactError(f"{run_dir}: no such run folder")
    if not LABELS.path(run_dir).exists():
        raise ArtefactError(f"{run_dir}: no labels.parquet; run `vtslam label {run_dir}` first")
    labels, labels_manifest = read_labels(run_dir)
    graph_dir = run_dir if NODES.path(run_dir).exists() else Path(str(labels_manifest.config.get("graph_dir", "")))
    nodes_manifest = read_graph_manifest(graph_dir)
    if labels_manifest.inputs.get(NODES.name) != nodes_manifest.sha256:
        raise ArtefactError(f"{LABELS.path(run_dir)}: made from another graph than the one present; rerun "
                            "vtslam label")
    try:
        label_conf = LabelConfig(**labels_manifest.config["label"])
    except (KeyError, TypeError) as exc:
        raise ArtefactError(f"{LABELS.path(run_dir)}: manifest has no usable label config ({exc})") from None
    embeddings = read_label_embeddings(run_dir, labels_manifest, label_conf.rooms)
    graph = read_graph(graph_dir)
    by_node = {lab.node: lab for lab in labels}
    if set(by_node) != set(graph.node_id.tolist()) or not np.array_equal(embeddings.node, graph.node_id):
        raise ArtefactError(f"{LABELS.path(run_dir)}: labels do not cover the graph's nodes; rerun vtslam label")
    ordered = tuple(by_node[int(n)] for n in graph.node_id.tolist())
    encoder = TextEncoderName(labels_manifest.extra.get("text_encoder", label_conf.text_encoder.value))
    return SemanticMap(graph, ordered, embeddings, encoder, run_dir, label_conf.languages, label_conf.rooms)


@dataclasses.dataclass(frozen=True)
class Match:
    """One node that answers a query."""

    node: int
    score: float
    x: float
    y: float
    room_type: str | None
    objects: tuple[str, ...]
    sentence: str
    image: str | None
    category: str | None  # ground-truth category of the node, when the graph knows it


@dataclasses.dataclass(frozen=True)
class Answer:
    """The best nodes for a query, whether the query is accepted, and what it was understood to ask for."""

    query: str
    accepted: bool
    best_score: float
    min_score: float
    matches: tuple[Match, ...]
    understood: tuple[tuple[str, float], ...]  # the most probable concepts ("room:toilet") with p(concept | query)
    background: float  # probability mass on the background (places the map's vocabulary does not name)

    def as_dict(self) -> dict[str, object]:
        """The answer as JSON: scores rounded to 4 decimals, missing ones (NaN, inf) as null."""
        return {
            "query": self.query,
            "accepted": self.accepted,
            "best_score": _num(self.best_score),
            "min_score": self.min_score,
            "background": _num(self.background),
            "understood": [{"concept": c, "probability": _num(p)} for c, p in self.understood],
            "matches": [
                {"node": m.node, "score": _num(m.score), "x": _num(m.x), "y": _num(m.y), "room_type": m.room_type,
                 "objects": list(m.objects), "sentence": m.sentence, "image": m.image, "category": m.category}
                for m in self.matches
            ],
        }

    def understood_line(self) -> str:
        """What the query was understood to ask for, in one line ("" without concepts)."""
        parts = [f"{name} ({kind}) {p:.2f}" for (kind, _, name), p in
                 ((c.partition(":"), p) for c, p in self.understood)]
        return f"understood as: {', '.join(parts)} (background {self.background:.2f})" if parts else ""

    def as_result(self) -> Result:
        """``vtslam query``'s report: the matches' table, then what the query was understood as."""
        rows = tuple((str(m.node), f"{m.score:.3f}", f"{m.x:.2f}, {m.y:.2f}", m.room_type or "—",
                      ", ".join(m.objects) or "—", m.image or "—") for m in self.matches)
        title = f"{self.query!r} → node {self.matches[0].node}" if self.matches else repr(self.query)
        return Result(self.as_dict(), (Section(title, ("node", "score", "x, y (m)", "room type", "objects",
                                                       "keyframe image"), rows, right=("node", "score", "x, y (m)")),),
                      lines=(self.understood_line(),))


@dataclasses.dataclass(frozen=True)
class RouteAnswer:
    """The route to the best match of a query."""

    answer: Answer
    route: Route
    start: int
    goal: int
    positions: np.ndarray  # (len(route.nodes), 2) float64 node positions along the route (graph frame)
    path: np.ndarray  # (P, 2) float64 the way the route goes: along the paths the robot drove (graph frame)
    start_xy: tuple[float, float] | None = None  # the position given as the start (m), if one was
    start_offset_m: float | None = None  # its distance to the start node, the nearest one

    def as_result(self, smap: SemanticMap, plot: Path | None = None) -> Result:
        """``vtslam route``'s report over the map it was found in: the answer and the route as JSON, a table of
        its steps (position, leg length, room type); ``plot`` is the route figure written, if one was."""
        route = self.route
        origin = "" if self.start_xy is None else (f"({self.start_xy[0]:.2f}, {self.start_xy[1]:.2f}), "
                                                   f"{self.start_offset_m:.1f} m from ")
        rows = smap.graph.rows_of(list(route.nodes)).tolist()
        steps = tuple((str(i), str(node), f"{x:.2f}, {y:.2f}", "" if i == 0 else f"{route.leg_length_m[i - 1]:.2f}",
                       smap.labels[row].room_type or "—")
                      for i, (node, row, (x, y)) in enumerate(zip(route.nodes, rows, self.positions, strict=True)))
        columns = ("step", "node", "x, y (m)", "leg (m)", "room type")
        payload = {
            **self.answer.as_dict(), "start": self.start, "goal": self.goal,
            "start_xy": None if self.start_xy is None else [_num(v) for v in self.start_xy],
            "start_offset_m": None if self.start_offset_m is None else _num(self.start_offset_m),
            "route": list(route.nodes), "length_m": _num(route.length_m),
            "positions": [[_num(x), _num(y)] for x, y in self.positions.tolist()],
            "path": [[_num(x), _num(y)] for x, y in self.path.tolist()],
            "plot": str(plot) if plot else None,
        }
        title = f"{self.answer.query!r}: {origin}node {self.start} → node {self.goal}, {route.length_m:.1f} m"
        return Result(payload, (Section(title, columns, steps, right=columns[:4]),),
                      lines=() if plot is None else (f"route figure: {plot}",))


def _num(value: float | None) -> float | None:
    """A score or position for JSON: rounded to 4 decimals, None when missing (NaN, inf)."""
    return None if value is None or not math.isfinite(value) else round(float(value), 4)


def _evaluation_dict(r: QueryEvaluation) -> dict[str, object]:
    """One language's measures as JSON (rounded as :func:`_num` rounds)."""
    return {
        "queries": r.queries, "positives": r.positives, "negatives": r.negatives,
        "recall_at_1": _num(r.recall_at_1), "recall_at_3": _num(r.recall_at_3), "mrr": _num(r.mrr),
        "rejection_auroc": _num(r.rejection_auroc), "min_score": r.min_score,
        "true_accept_rate": _num(r.true_accept_rate), "false_accept_rate": _num(r.false_accept_rate),
        "coverage": _num(r.coverage), "accepted_precision": _num(r.accepted_precision),
        "fitted_min_score": _num(r.fitted_min_score),
        "curve": [{"threshold": _num(p.threshold), "coverage": _num(p.coverage),
                   "accepted_precision": _num(p.accepted_precision)} for p in r.curve],
    }


def parse_start(text: str) -> tuple[int | None, tuple[float, float] | None]:
    """``--from`` value: a node id (``12``) or a position ``X,Y`` in metres (graph pose frame)."""
    text = text.strip()
    if "," in text:
        parts = text.split(",")
        try:
            if len(parts) != 2:
                raise ValueError
            x, y = float(parts[0]), float(parts[1])
        except ValueError:
            raise InputError(f"--from expects a node id or X,Y in metres, got {text!r}") from None
        if not (np.isfinite(x) and np.isfinite(y)):
            raise InputError(f"--from X,Y must be finite numbers (metres), got {text!r}")
        return None, (x, y)
    try:
        return int(text), None
    except ValueError:
        raise InputError(f"--from expects a node id or X,Y in metres, got {text!r}") from None


class QueryEngine:
    """Answers queries against one semantic map with one text encoder (kept warm between queries)."""

    def __init__(self, smap: SemanticMap, conf: QueryConfig, encoder: TextEncoder | None = None) -> None:
        if encoder is None:
            encoder = load_text_encoder(smap.text_encoder)
        elif encoder.name != smap.text_encoder.value:
            raise InputError(f"the map was labelled with {smap.text_encoder.value!r}, not {encoder.name!r}")
        if encoder.dim != smap.embeddings.sentence.shape[1] and len(smap.labels):
            raise ArtefactError(f"label embeddings are {smap.embeddings.sentence.shape[1]}-d, the encoder "
                                f"{encoder.dim}-d; rerun vtslam label")
        self.map = smap
        self.conf = conf
        self.encoder = encoder
        languages, _ = read_languages(smap.languages)
        self._background = encoder.encode([*conf.background, *(b for lang in languages for b in lang.background)])

    def score(self, texts: Sequence[str]) -> QueryScores:
        """Scores (Q, K) of ``texts`` against every node."""
        emb = self.map.embeddings
        return score_queries(
            self.encoder.encode(list(texts)), emb.phrase, emb.vocabulary, self._background, emb.presence,
            emb.sentence, support=emb.support, method=self.conf.method, temperature=self.conf.temperature,
        )

    def answer(self, text: str, top_k: int | None = None) -> Answer:
        """The ``top_k`` best nodes for ``text`` (``conf.top_k`` by default)."""
        if not text.strip():
            raise InputError("the query is empty")
        scores = self.score([text])
        return self._answer(text, scores, 0, top_k or self.conf.top_k)

    def _answer(self, text: str, scores: QueryScores, i: int, top_k: int) -> Answer:
        graph = self.map.graph
        row_scores = scores.scores[i]
        order = rank_nodes(row_scores, scores.support[i], graph.node_id, top_k, second=scores.sentence_similarity[i])
        matches = tuple(self._match(int(r), float(row_scores[r])) for r in order)
        best = float(row_scores.max()) if len(row_scores) else float("-inf")
        keys = self.map.embeddings.vocabulary.keys
        understood: tuple[tuple[str, float], ...] = ()
        if self.conf.method is QueryMethod.CONCEPTS and len(keys):
            prob = scores.concept_probability[i]
            top = np.argsort(-prob, kind="stable")[:3]
            understood = tuple((keys[c], float(prob[c])) for c in top)
        return Answer(text, best >= self.conf.min_score, best, self.conf.min_score, matches, understood,
                      float(scores.background_probability[i]))

    def _match(self, row: int, score: float) -> Match:
        graph, label = self.map.graph, self.map.labels[row]
        return Match(int(graph.node_id[row]), score, float(graph.pose[row, 0]), float(graph.pose[row, 1]),
                     label.room_type, label.objects.objects, label.sentence, label.image, graph.category[row])

    def route(self, text: str, start: str) -> RouteAnswer:
        """Route from ``start`` (node id or ``X,Y``) to the best match of ``text``.

        Nodes scoring within ``route_margin`` of the best are all acceptable goals; the nearest by
        path length wins. Raises ``NoMatchError`` when the query is rejected or no goal is reachable.
        """
        graph = self.map.graph
        if graph.num_nodes == 0:
            raise NoMatchError("the map has no nodes")
        node, xy = parse_start(start)
        offset = None
        if xy is not None:
            node = nearest_node(graph.node_id, graph.pose[:, :2], xy)
            offset = float(np.linalg.norm(graph.pose[graph.index_of(node), :2] - np.asarray(xy)))
        if node is None or node not in set(graph.node_id.tolist()):
            raise InputError(f"--from: node {start!r} is not in this map ({graph.num_nodes} nodes)")
        scores = self.score([text])
        answer = self._answer(text, scores, 0, self.conf.top_k)
        if not answer.accepted:
            raise NoMatchError(f"no place in this map matches {text!r} (best score {answer.best_score:.2f} < "
                               f"{self.conf.min_score:.2f})")
        row_scores = scores.scores[0]
        order = rank_nodes(row_scores, scores.support[0], graph.node_id, second=scores.sentence_similarity[0])
        goals = [int(graph.node_id[r]) for r in order if row_scores[r] >= answer.best_score - self.conf.route_margin
                 and row_scores[r] >= self.conf.min_score]
        route = shortest_route(graph.node_id, graph.edge_u, graph.edge_v, self._edge_lengths(), int(node), goals)
        rows = graph.rows_of(np.asarray(route.nodes, dtype=np.int64))
        return RouteAnswer(answer, route, int(node), route.nodes[-1], graph.pose[rows, :2].copy(),
                           graph.route_path(route.nodes), xy, offset)

    def _edge_lengths(self) -> np.ndarray:
        graph = self.map.graph
        length = graph.edge_path_length_m  # along the driven paths (straight where an edge has none)
        bad = ~np.isfinite(length)
        if bad.any():
            pu, pv = graph.pose[graph.rows_of(graph.edge_u), :2], graph.pose[graph.rows_of(graph.edge_v), :2]
            length[bad] = np.linalg.norm(pu - pv, axis=1)[bad]
        return length

    def evaluate(self, queries: Sequence[LabelledQuery]) -> dict[str, QueryEvaluation]:
        """Recall@1/3, MRR, rejection AUROC, accepted precision/coverage per language and over all."""
        if not queries:
            raise InputError("no queries to evaluate")
        scores = self.score([q.text for q in queries])
        return evaluate_queries(queries, scores.scores, scores.support, self.map.graph.node_id,
                                self.map.graph.category, self.conf.min_score, scores.sentence_similarity,
                                visited_categories=visited_categories(self.map.run_dir))

    def evaluation_result(self, results: dict[str, QueryEvaluation], queries: Path, graph: Path) -> Result:
        """``vtslam evaluate query``'s report of :meth:`evaluate`'s ``results`` for the query file ``queries`` on
        the map ``graph``: one row of measures per language."""
        payload = {"method": self.conf.method.value, "text_encoder": self.encoder.name,
                   "languages": {lang: _evaluation_dict(r) for lang, r in results.items()}}
        columns = ("language", "queries (+/−)", "R@1", "R@3", "MRR", "AUROC", "accept +", "accept −", "coverage",
                   "acc. precision", "fitted min_score")
        rows = tuple((lang, f"{r.queries} ({r.positives}/{r.negatives})", fmt(r.recall_at_1), fmt(r.recall_at_3),
                      fmt(r.mrr), fmt(r.rejection_auroc), fmt(r.true_accept_rate), fmt(r.false_accept_rate),
                      fmt(r.coverage), fmt(r.accepted_precision), fmt(r.fitted_min_score))
                     for lang, r in results.items())
        title = (f"{queries} on {graph} ({self.conf.method.value}, {self.encoder.name}, "
                 f"min_score {self.conf.min_score:.3f})")
        return Result(payload, (Section(title, columns, rows, right=columns[1:]),))
