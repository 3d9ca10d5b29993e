import math

import pytest

from vtslam_cli.core.semantics.detection_eval import LabelledFrame, score_detections


def test_maybe_is_neither_false_positive_nor_needed() -> None:
    frames = [LabelledFrame(frozenset({"chair", "tv"}), frozenset({"couch"})),
              LabelledFrame(frozenset(), frozenset({"tv"})),
              LabelledFrame(frozenset({"tv"}))]
    scores = score_detections(frames, [["chair", "couch", "chair"], ["tv", "car"], []])
    assert scores.per_class["chair"].precision == 1.0 and scores.per_class["chair"].recall == 1.0
    assert scores.per_class["tv"].recall == 0.0 and math.isnan(scores.per_class["tv"].precision)
    assert "couch" not in scores.per_class or scores.per_class["couch"].false_positives == 0
    assert scores.per_class["car"].false_positives == 1
    total = scores.total
    assert (total.true_positives, total.false_positives, total.positives) == (1, 1, 3)


def test_lengths_must_match() -> None:
    with pytest.raises(ValueError):
        score_detections([LabelledFrame(frozenset())], [])
