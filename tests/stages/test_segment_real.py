"""The default segment configuration on real camera images (skips without ../shared).

The real-office tour (tests/data/real_office_tour.yaml, labelled by eye before any segmentation ran on it)
and the two Corridor traversals (one corridor: few segments is right). Levels measured with the adaptive
default (2026-12-23): tour 2 segments for 13 labelled spans, its one boundary (61) within ± 2 keyframes of
a labelled change (60), recall 1/12 (the issue's ≥ 0.8 is not reached: 162 keyframes ~7 images apart, a
30-frame window spans two to three places); Corridor 2 and 2 segments (main's fixed δ: 1 and 1).
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.support.real_office_tour import TOUR_TOLERANCE, image_descriptors, read_tour
from tests.support.shared_data import SHARED
from vtslam_cli.core.evaluation.segment_eval import match_boundaries
from vtslam_cli.core.mapping.segment import SegmentConfig, segment_descriptors
from vtslam_cli.io.config import load_config, section
from vtslam_cli.io.vpr_dataset import read_vpr_dataset

OFFICE = SHARED / "data" / "real-office"
CORRIDOR = SHARED / "data" / "vpr-corridor"


def _default() -> SegmentConfig:
    return section(load_config(), "segment", SegmentConfig)


@pytest.mark.skipif(not OFFICE.is_dir(), reason="../shared/data/real-office is not available")
def test_real_office_tour_holds_its_level() -> None:
    tour = read_tour(OFFICE)
    result = segment_descriptors(image_descriptors(tour.images), _default())
    spans = len(tour.boundaries) + 1
    matched = match_boundaries(result.boundaries, tour.boundaries, TOUR_TOLERANCE)
    assert len(result.segments) / spans <= 2.0
    assert len(result.boundaries) >= 1 and len(matched) / len(result.boundaries) >= 0.5


@pytest.mark.skipif(not CORRIDOR.is_dir(), reason="../shared/data/vpr-corridor is not available")
def test_corridor_traversals_are_few_segments() -> None:
    vpr = read_vpr_dataset(CORRIDOR)
    for images in (vpr.references, vpr.queries):
        result = segment_descriptors(image_descriptors(images), _default())
        assert 1 <= len(result.segments) <= 3
        assert np.all(np.diff(result.segments.start) > 0)
