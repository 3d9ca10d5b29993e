"""Boundary P/R/F1 with tolerance and doorways, purity, rooms covered, over-segmentation."""

from __future__ import annotations

import numpy as np
import pytest

from vtslam_cli.core.evaluation.segment_eval import evaluate_segments, match_boundaries, room_visits, true_boundaries
from vtslam_cli.errors import ShapeError

ROOM = ["CR"] * 10 + ["KT"] * 10 + [None] * 2 + ["KT"] * 3 + ["CR"] * 5 + ["1PO"] * 10


def test_true_boundaries_fill_unknown_labels() -> None:
    assert true_boundaries(ROOM).tolist() == [10, 25, 30]
    assert room_visits(ROOM) == [("CR", 0, 9), ("KT", 10, 24), ("CR", 25, 29), ("1PO", 30, 39)]


def test_perfect_segmentation() -> None:
    s = evaluate_segments(np.array([0, 10, 25, 30]), np.array([3, 12, 27, 35]), ROOM)
    assert (s.boundary_precision, s.boundary_recall, s.boundary_f1) == (1.0, 1.0, 1.0)
    assert s.purity == 1.0 and s.rooms_covered == 1.0 and s.over_segmentation == 1.0
    assert s.mean_offset_frames == 0.0 and s.rooms_visited == 3 and s.room_visits == 4


def test_tolerance_and_one_to_one_matching() -> None:
    s = evaluate_segments(np.array([0, 8, 12, 36]), np.array([0, 9, 20, 38]), ROOM, tolerance=2)
    # 8 and 12 both lie within ±2 of 10, only one may match it; 36 is 6 frames from 30
    assert s.matched_boundaries == 1 and s.detected_boundaries == 3 and s.true_boundaries == 3
    assert s.boundary_precision == pytest.approx(1 / 3) and s.boundary_recall == pytest.approx(1 / 3)
    assert s.rooms_covered == pytest.approx(2 / 3)  # no representative in 1PO
    assert s.over_segmentation == 1.0
    assert s.purity == pytest.approx((8 + 2 + 11 + 4) / 38)  # majorities CR, CR/KT tie, KT, 1PO


def test_doorway_widens_the_match() -> None:
    door = np.zeros(len(ROOM), dtype=bool)
    door[24:29] = True  # a doorway crossed between KT and CR (true change at 25)
    assert match_boundaries(np.array([29]), np.array([25]), 0, door) == [(29, 25)]
    assert match_boundaries(np.array([29]), np.array([25]), 0) == []


def test_one_segment() -> None:
    s = evaluate_segments(np.array([0]), np.array([5]), ROOM)
    assert s.boundary_precision == 1.0 and s.boundary_recall == 0.0 and s.boundary_f1 == 0.0
    assert s.over_segmentation == 0.25


@pytest.mark.parametrize(("starts", "reps"), [([1, 5], [1, 6]), ([0, 5, 5], [0, 5, 6]), ([0], [99]), ([0, 4], [0])])
def test_bad_segments(starts: list[int], reps: list[int]) -> None:
    with pytest.raises(ShapeError):
        evaluate_segments(np.array(starts), np.array(reps), ROOM)


def test_no_labels() -> None:
    with pytest.raises(ShapeError):
        evaluate_segments(np.array([0]), np.array([0]), [None] * 5)
