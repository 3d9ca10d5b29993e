"""Regression: natural-language goals on rendered COLD part-A maps (groundtruth objects, held-out queries).

The nodes are those ``vtslam label --set label.detector=groundtruth`` made of five rendered part-A
recordings (tests/data/cold_a_nodes.yaml); the queries are tests/data/queries_cold_a.yaml, on which
nothing was fitted. The issue's targets: Recall@1 ≥ 0.9 in English and in Spanish, rejection AUROC ≥ 0.9.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from vtslam_cli.core.semantic import (
    LabelConfig,
    NodeObjects,
    QueryConfig,
    build_vocabulary,
    node_presence,
    score_queries,
)
from vtslam_cli.core.semantic_eval import QueryEvaluation, evaluate_queries
from vtslam_cli.io.config import load_config, section
from vtslam_cli.io.labels_store import read_queries
from vtslam_cli.models.text import load_text_encoder

DATA = Path(__file__).resolve().parents[1] / "data"


def _nodes(entries: list[dict]) -> tuple[list[NodeObjects], list[str]]:
    nodes = []
    for i, entry in enumerate(entries):
        seen = dict(entry["seen"])
        nodes.append(NodeObjects(node=i, objects=tuple(seen), counts=tuple(seen.values()),
                                 best_confidence=tuple(1.0 for _ in seen), keyframes_seen=tuple(seen.values()),
                                 num_keyframes=int(entry["frames"]), best_keyframe=0 if seen else -1))
    return nodes, [str(e["category"]) for e in entries]


@pytest.fixture(scope="module")
def results() -> dict[str, dict[str, QueryEvaluation]]:
    config = load_config()
    label, query = section(config, "label", LabelConfig), section(config, "query", QueryConfig)
    encoder = load_text_encoder(label.text_encoder)
    vocabulary = build_vocabulary(label.rooms, label.object_names)
    phrase_emb = encoder.encode(list(vocabulary.phrases))
    background_emb = encoder.encode([f"the {b}" for b in query.background])
    queries = read_queries(DATA / "queries_cold_a.yaml")
    query_emb = encoder.encode([q.text for q in queries])
    maps = yaml.safe_load((DATA / "cold_a_nodes.yaml").read_text(encoding="utf-8"))["maps"]
    out = {}
    for name, entries in maps.items():
        nodes, category = _nodes(entries)
        presence = node_presence(nodes, vocabulary, label.empty_room, label.room_sharpness)
        support = node_presence(nodes, vocabulary, label.empty_room, label.room_sharpness, by_frequency=True)
        sentence_emb = np.zeros((len(nodes), phrase_emb.shape[1]))  # unused by the concepts method
        scores = score_queries(query_emb, phrase_emb, vocabulary, background_emb, presence, sentence_emb,
                               support=support, method=query.method, temperature=query.temperature)
        node_id = np.arange(len(nodes))
        out[name] = evaluate_queries(queries, scores.scores, scores.support, node_id, category, query.min_score)
    return out


@pytest.mark.parametrize("lang", ["en", "es"])
def test_recall_and_rejection_meet_the_targets(results: dict[str, dict[str, QueryEvaluation]], lang: str) -> None:
    recall = [r[lang].recall_at_1 for r in results.values()]
    auroc = [r[lang].rejection_auroc for r in results.values()]
    assert np.mean(recall) >= 0.9, dict(zip(results, recall, strict=True))
    assert np.mean(auroc) >= 0.9, dict(zip(results, auroc, strict=True))
    assert min(recall) >= 0.75 and min(auroc) >= 0.9, (recall, auroc)


def test_every_map_has_positives_and_negatives(results: dict[str, dict[str, QueryEvaluation]]) -> None:
    for name, result in results.items():
        assert result["all"].positives >= 8 and result["all"].negatives >= 16, name
        assert result["all"].recall_at_3 == 1.0, name
