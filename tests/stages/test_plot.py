"""The plot views: what a figure shows, read from the artefacts (the plot commands only draw them)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.support.embed_data import make_image_cold
from tests.support.segment_data import ROOM_NAMES, make_segment_run
from vtslam_cli.core.mapping.segment import SegmentConfig
from vtslam_cli.errors import InputError
from vtslam_cli.io.config import load_config, stage_config
from vtslam_cli.io.images import read_image_bgr
from vtslam_cli.stages import segment
from vtslam_cli.stages.plot import frames_view, lambda2_view


def test_frames_view_takes_a_frame_every_few_seconds(tmp_path: Path) -> None:
    seq = make_image_cold(tmp_path / "seq", n=7)  # frames 0.2 s apart, rooms CR-A (frames 0-2) then 1PO-A
    view = frames_view(seq, every_s=0.5)
    # a frame at 0, then the first at or after 0.5 s after it: 0.0, 0.6, 1.2 s
    assert view.labels == ["0 s · CR-A", "1 s · 1PO-A", "1 s · 1PO-A"]
    assert view.sequence == "seq" and view.frames == 7 and view.every_s == 0.5
    images = sorted((seq / "std_cam").iterdir())
    assert all(np.array_equal(a, read_image_bgr(images[i])) for a, i in zip(view.images, (0, 3, 6), strict=True))


def test_frames_view_spreads_at_most_max_frames(tmp_path: Path) -> None:
    seq = make_image_cold(tmp_path / "seq", n=7)
    capped = frames_view(seq, every_s=0.1, max_frames=3)  # all 7 frames qualify; 3 of them, first to last
    images = sorted((seq / "std_cam").iterdir())
    assert len(capped.images) == 3
    assert all(np.array_equal(a, read_image_bgr(images[i])) for a, i in zip(capped.images, (0, 3, 6), strict=True))


def test_frames_view_names_a_missing_image(tmp_path: Path) -> None:
    seq = make_image_cold(tmp_path / "seq", n=3)
    first = sorted((seq / "std_cam").iterdir())[0]
    first.write_bytes(b"")
    with pytest.raises(InputError, match="is empty"):
        frames_view(seq)


def test_lambda2_view_carries_the_rooms_and_the_sequence(tmp_path: Path) -> None:
    run = make_segment_run(tmp_path, n_frames=120)
    segment.run(stage_config(load_config(), SegmentConfig), run)
    view = lambda2_view(run)
    assert view.sequence == "seq"
    assert view.room is not None and len(view.room) == 120 and set(view.room) <= set(ROOM_NAMES)
    assert len(view.lambda2) == 120
