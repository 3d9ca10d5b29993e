import pytest
from hypothesis import given
from hypothesis import strategies as st

from vtslam_cli.core.semantics.temporal import vote_detections
from vtslam_cli.errors import ShapeError


def test_a_lone_frame_is_dropped_a_steady_object_kept() -> None:
    frames = [[("chair", 0.6)], [("chair", 0.55), ("tv", 0.9)], [("chair", 0.7)], [], [("bench", 0.8)]]
    voted = vote_detections(frames, window=1, min_votes=2)
    assert voted == [[("chair", 0.6)], [("chair", 0.55)], [("chair", 0.7)], [], []]


def test_below_threshold_neither_votes_nor_is_kept() -> None:
    frames = [[("tv", 0.3)], [("tv", 0.6)], [("tv", 0.3)]]
    assert vote_detections(frames, window=1, min_votes=2, min_confidence=0.5) == [[], [], []]
    assert vote_detections(frames, window=1, min_votes=1, min_confidence=0.5) == [[], [("tv", 0.6)], []]


def test_two_boxes_in_one_frame_are_one_vote() -> None:
    frames = [[("chair", 0.6), ("chair", 0.7)], [], []]
    assert vote_detections(frames, window=2, min_votes=2) == [[], [], []]


def test_bad_parameters_are_refused() -> None:
    with pytest.raises(ShapeError):
        vote_detections([], window=-1, min_votes=2)
    with pytest.raises(ShapeError):
        vote_detections([], window=1, min_votes=0)


frame_st = st.lists(st.tuples(st.sampled_from(["chair", "tv", "person"]), st.floats(0, 1)), max_size=3)


@given(st.lists(frame_st, max_size=12), st.integers(0, 3), st.integers(1, 4))
def test_voting_only_removes_and_more_votes_keep_less(frames, window, votes) -> None:
    strict = vote_detections(frames, window=window, min_votes=votes + 1)
    loose = vote_detections(frames, window=window, min_votes=votes)
    for original, a, b in zip(frames, strict, loose, strict=True):
        assert set(a) <= set(b) <= set(original)


def test_a_weak_box_beside_a_strong_one_of_its_class_is_not_kept() -> None:
    frames = [[("chair", 0.9), ("chair", 0.2)], [("chair", 0.8)]]
    assert vote_detections(frames, window=1, min_votes=2, min_confidence=0.5) == [[("chair", 0.9)], [("chair", 0.8)]]


def test_a_sequence_shorter_than_the_vote_needs_all_its_frames() -> None:
    assert vote_detections([[("cat", 0.9)]], window=2, min_votes=2) == [[("cat", 0.9)]]
    assert vote_detections([[("cat", 0.9)], []], window=2, min_votes=3) == [[], []]
