"""The default segment configuration on real camera images (skips without ../shared).

The real-office tour (tests/data/real_office_tour.yaml, labelled by eye before any segmentation ran on it)
and the two Corridor traversals (one corridor: few segments is right). Levels measured with the default
(fixed δ, 2026-12-23): tour 2 segments for 13 labelled spans, its one boundary (61) within ± 2 keyframes of
a labelled change (60), recall 1/12 (the issue's ≥ 0.8 is not reached: 162 keyframes ~7 images apart, a
30-frame window spans two to three places); Corridor 1 and 1 segments (adaptive rule: 2 and 2).
With the window fitted to the frame spacing (segment.window_change 0.3, opt-in) the tour gets a 9-frame
window, 7 segments and recall 3/12 (3 of its 6 boundaries match); the Corridor keeps 30 frames, 1 and 1.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.support.real_office_tour import TOUR_TOLERANCE, Tour, image_descriptors, read_tour
from tests.support.shared_data import SHARED
from vtslam_cli.core.evaluation.segment_eval import match_boundaries
from vtslam_cli.core.mapping.segment import SegmentConfig, segment_descriptors
from vtslam_cli.io.config import load_config, section
from vtslam_cli.io.vpr_dataset import read_vpr_dataset

OFFICE = SHARED / "data" / "real-office"
CORRIDOR = SHARED / "data" / "vpr-corridor"


def _default() -> SegmentConfig:
    return section(load_config(), "segment", SegmentConfig)


@pytest.fixture(scope="module")
def tour() -> Tour:
    if not OFFICE.is_dir():
        pytest.skip("../shared/data/real-office is not available")
    return read_tour(OFFICE)


@pytest.fixture(scope="module")
def tour_descriptors(tour: Tour) -> np.ndarray:
    return image_descriptors(tour.images)


def test_real_office_tour_holds_its_level(tour: Tour, tour_descriptors: np.ndarray) -> None:
    result = segment_descriptors(tour_descriptors, _default())
    spans = len(tour.boundaries) + 1
    matched = match_boundaries(result.boundaries, tour.boundaries, TOUR_TOLERANCE)
    assert len(result.segments) / spans <= 2.0
    assert len(result.boundaries) >= 1 and len(matched) / len(result.boundaries) >= 0.5


def test_window_fitted_to_the_keyframe_spacing(tour: Tour, tour_descriptors: np.ndarray) -> None:
    """Keyframes ~7 images apart: the fitted window is short, and finds more of the labelled changes."""
    result = segment_descriptors(tour_descriptors, dataclasses.replace(_default(), window_change=0.3))
    matched = match_boundaries(result.boundaries, tour.boundaries, TOUR_TOLERANCE)
    assert 5 <= result.config.window <= 12
    assert len(result.segments) / (len(tour.boundaries) + 1) <= 2.0
    assert len(matched) / len(tour.boundaries) >= 0.25  # the 30-frame window: 1/12
    assert len(matched) / len(result.boundaries) >= 0.5


@pytest.mark.skipif(not CORRIDOR.is_dir(), reason="../shared/data/vpr-corridor is not available")
def test_corridor_traversals_are_few_segments() -> None:
    vpr = read_vpr_dataset(CORRIDOR)
    for images in (vpr.references, vpr.queries):
        desc = image_descriptors(images)
        for conf in (_default(), dataclasses.replace(_default(), window_change=0.3)):
            result = segment_descriptors(desc, conf)
            assert 1 <= len(result.segments) <= 3
            assert np.all(np.diff(result.segments.start) > 0)
