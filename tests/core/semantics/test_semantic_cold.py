"""Regression: natural-language goals on rendered COLD part-A maps (groundtruth objects, held-out queries).

The nodes are those ``vtslam label --set label.detector=groundtruth`` made of the rendered part-A
recordings (tests/data/cold_a_nodes.yaml: per node its labelled frames' visible objects and how large each
shows), scored as the label stage scores them (:func:`presence_from_detections`), each map with its lab's
configuration (configs/labs/<lab>_a.yaml: the room types that building has). Held out, nothing fitted on
them: tests/data/queries_cold_a.yaml and tests/data/queries_cold_a_heldout2.yaml (written for #26 before the
room types per lab were set); query.min_score and the label section's prominence and prior parameters were
chosen on tests/data/queries_cold_a_calibration.yaml. Issue targets: Recall@1 ≥ 0.9 in English and in Spanish,
rejection AUROC ≥ 0.9, room-type accuracy ≥ 0.85; the thresholds below hold the level reached (means over the
12 maps, see each test), short where a node in a doorway shows the next room throughout (Freiburg's stairs
looking into the toilet), where corridors show only a plant (the map's shape, which tells corridors, is not
in these node lists) and in Spanish phrasings that neither the English nor the Spanish names
(configs/languages/es.yaml) reach.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from vtslam_cli.core.evaluation.semantic_eval import QueryEvaluation, evaluate_queries, fit_threshold
from vtslam_cli.core.places import normalise_category
from vtslam_cli.core.semantics.config import LabelConfig, QueryConfig
from vtslam_cli.core.semantics.presence import presence_from_detections
from vtslam_cli.core.semantics.semantic import build_vocabulary, score_queries
from vtslam_cli.io.config import load_config, section
from vtslam_cli.io.labels_store import read_queries
from vtslam_cli.io.vocabulary_files import read_languages
from vtslam_cli.models.text import load_text_encoder

DATA = Path(__file__).resolve().parents[2] / "data"
#: The held-out sets (nothing fitted on them) and the calibration set.
QUERY_SETS = ("queries_cold_a", "queries_cold_a_heldout2", "queries_cold_a_calibration")


def lab_config(map_name: str) -> str:
    """The bundled lab configuration of a map (``freiburg_seq1_cloudy_gt`` → ``freiburg_a``): its room types."""
    return f"{map_name.split('_')[0]}_a"


def _frames(runs: list[str]) -> tuple[list[list[tuple[str, float]]], list[list[float]]]:
    """``["k*a:123|b:45", …]`` → per-frame ``[(class, 1.0), …]`` and box areas (shares of the image)."""
    detections, areas = [], []
    for run in runs:
        count, frame = run.split("*", 1) if "*" in run else ("1", run)
        seen = [(o, int(a) * 1e-5) for o, a in (item.rsplit(":", 1) for item in frame.split("|") if item)]
        detections += [[(o, 1.0) for o, _ in seen] for _ in range(int(count))]
        areas += [[a for _, a in seen] for _ in range(int(count))]
    return detections, areas


@pytest.fixture(scope="module")
def scored() -> dict[str, tuple]:
    """Per map and query set: (queries, scores, support, node categories)."""
    query = section(load_config(), "query", QueryConfig)
    default_label = section(load_config(), "label", LabelConfig)
    encoder = load_text_encoder(default_label.text_encoder)
    languages, _ = read_languages(default_label.languages)
    background_emb = encoder.encode([*query.background, *(b for lang in languages for b in lang.background)])
    sets = {name: read_queries(DATA / f"{name}.yaml") for name in QUERY_SETS}
    query_emb = {name: encoder.encode([q.text for q in queries]) for name, queries in sets.items()}
    maps = yaml.safe_load((DATA / "cold_a_nodes.yaml").read_text(encoding="utf-8"))["maps"]
    out = {}
    for name, entries in maps.items():
        label = section(load_config([lab_config(name)]), "label", LabelConfig)
        vocabulary = build_vocabulary(label.rooms, label.object_names, languages=read_languages(label.languages)[0])
        phrase_emb = encoder.encode(list(vocabulary.phrases))
        frames = [_frames(e["frames"]) for e in entries]
        nodes = presence_from_detections(list(range(len(entries))), [d for d, _ in frames], label, vocabulary,
                                         [a for _, a in frames])
        category = [str(e["category"]) for e in entries]
        sentence_emb = np.zeros((len(entries), phrase_emb.shape[1]))  # unused by the concepts method
        for set_name, queries in sets.items():
            scores = score_queries(query_emb[set_name], phrase_emb, vocabulary, background_emb, nodes.presence,
                                   sentence_emb, support=nodes.support, method=query.method,
                                   temperature=query.temperature)
            out[name, set_name] = (queries, scores, category)
    return out


def _evaluate(scored: dict, set_name: str) -> dict[str, dict[str, QueryEvaluation]]:
    min_score = section(load_config(), "query", QueryConfig).min_score
    return {name: evaluate_queries(queries, scores.scores, scores.support, np.arange(len(category)), category,
                                   min_score)
            for (name, s), (queries, scores, category) in scored.items() if s == set_name}


@pytest.mark.parametrize("lang", ["en", "es"])
def test_recall_and_rejection_hold_the_level_reached(scored: dict, lang: str) -> None:
    results = _evaluate(scored, "queries_cold_a")
    recall = {name: r[lang].recall_at_1 for name, r in results.items()}
    auroc = {name: r[lang].rejection_auroc for name, r in results.items()}
    assert np.mean(list(recall.values())) >= 0.89 and min(recall.values()) >= 0.7, recall
    assert np.mean(list(auroc.values())) >= 0.89 and min(auroc.values()) >= 0.85, auroc
    assert all(r[lang].recall_at_3 >= 0.9 for r in results.values())


@pytest.mark.parametrize(("lang", "recall", "auroc"), [("en", 0.9, 0.93), ("es", 0.87, 0.93)])
def test_second_held_out_set_holds_the_level_reached(scored: dict, lang: str, recall: float, auroc: float) -> None:
    """Mean over the maps, English: Recall@1 0.91, AUROC 0.95; Spanish: 0.89, 0.95 with the Spanish vocabulary
    (configs/languages/es.yaml; 0.78, 0.88 without it). Targets: 0.9 each."""
    results = _evaluate(scored, "queries_cold_a_heldout2")
    assert np.mean([r[lang].recall_at_1 for r in results.values()]) >= recall
    assert np.mean([r[lang].rejection_auroc for r in results.values()]) >= auroc
    assert min(r[lang].rejection_auroc for r in results.values()) >= auroc - 0.05


#: The room type each COLD category should be labelled as (the lab configurations' names).
ROOM_OF = {"CR": "corridor", "KT": "kitchen", "TL": "toilet", "1PO": "office", "2PO": "office", "LO": "office",
           "PA": "printer area", "ST": "stairs", "CNR": "conference room", "TR": "terminal room",
           "RL": "robotics lab"}


def test_room_types_hold_the_level_reached() -> None:
    """Share of nodes labelled with their category's room type: mean 0.67, worst 0.62 (main: 0.55, 0.44)."""
    maps = yaml.safe_load((DATA / "cold_a_nodes.yaml").read_text(encoding="utf-8"))["maps"]
    accuracy = []
    for name, entries in maps.items():
        label = section(load_config([lab_config(name)]), "label", LabelConfig)
        frames = [_frames(e["frames"]) for e in entries]
        nodes = presence_from_detections(list(range(len(entries))), [d for d, _ in frames], label,
                                         build_vocabulary(label.rooms, label.object_names), [a for _, a in frames])
        names = [r.name for r in label.rooms]
        predicted = [names[int(np.argmax(a))] if a.sum() > 0 else "unknown" for a in nodes.room_affinity]
        assert set(predicted) - {"unknown"} <= set(names)
        accuracy.append(np.mean([p == ROOM_OF[normalise_category(str(e["category"]))]
                                 for p, e in zip(predicted, entries, strict=True)]))
    assert np.mean(accuracy) >= 0.65 and min(accuracy) >= 0.6, accuracy


def test_every_map_has_positives_and_negatives(scored: dict) -> None:
    for name, result in _evaluate(scored, "queries_cold_a").items():
        assert result["all"].positives >= 8 and result["all"].negatives >= 16, name


def test_default_min_score_is_the_calibration_fit(scored: dict) -> None:
    """query.min_score is Youden's J optimum of the calibration queries' best scores, pooled over the maps."""
    positive, negative = [], []
    for (_, set_name), (queries, scores, category) in scored.items():
        if set_name != "queries_cold_a_calibration":
            continue
        present = {normalise_category(c) for c in category}
        for query, best in zip(queries, scores.best, strict=True):
            (positive if {normalise_category(c) for c in query.expect} & present else negative).append(best)
    fitted = fit_threshold(np.asarray(positive), np.asarray(negative))
    assert section(load_config(), "query", QueryConfig).min_score == pytest.approx(fitted, abs=0.03)
