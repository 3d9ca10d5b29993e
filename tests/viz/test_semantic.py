"""Labels of a map figure kept apart (vtslam_cli.viz.semantic)."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vtslam_cli.viz.semantic import LABEL_OFFSET_PT, stacked_label_offsets

HEIGHT = 7.5


def _boxes(anchor: np.ndarray, width: np.ndarray, offsets: np.ndarray) -> list[tuple[float, float, float, float]]:
    return [(x + LABEL_OFFSET_PT, x + LABEL_OFFSET_PT + w, y + dy, y + dy + HEIGHT)
            for (x, y), w, dy in zip(anchor, width, offsets, strict=True)]


def test_labels_of_one_spot_are_stacked_and_far_ones_stay() -> None:
    anchor = np.array([[100.0, 100.0], [100.5, 100.2], [400.0, 100.0]])
    offsets = stacked_label_offsets(anchor, np.array([60.0, 60.0, 60.0]), HEIGHT)
    assert offsets[0] == LABEL_OFFSET_PT and offsets[2] == LABEL_OFFSET_PT
    assert offsets[1] >= LABEL_OFFSET_PT + HEIGHT - 0.2
    assert len(stacked_label_offsets(np.zeros((0, 2)), np.zeros(0), HEIGHT)) == 0


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 300), st.floats(0, 300), st.floats(5, 120)), min_size=1, max_size=25))
def test_no_two_labels_overlap(rows: list[tuple[float, float, float]]) -> None:
    anchor = np.array([(x, y) for x, y, _ in rows])
    width = np.array([w for _, _, w in rows])
    offsets = stacked_label_offsets(anchor, width, HEIGHT)
    assert np.all(np.abs(offsets - LABEL_OFFSET_PT) <= len(rows) * HEIGHT)
    for (a0, a1, b0, b1), (c0, c1, d0, d1) in itertools.combinations(_boxes(anchor, width, offsets), 2):
        assert not (a0 < c1 and c0 < a1 and b0 < d1 and d0 < b1)
