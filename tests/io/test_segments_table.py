"""Round trips of segment_frames.parquet and segments.parquet; refusal of damaged tables."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from vtslam_cli.core.mapping.segment import Segments
from vtslam_cli.errors import ArtefactError
from vtslam_cli.io.artefacts import write_table
from vtslam_cli.io.schemas import SEGMENT_FRAMES, SEGMENTS
from vtslam_cli.io.segments_table import read_segment_frames, read_segments, segment_frames_table, segments_table

SEGS = Segments(np.array([0, 4, 9]), np.array([3, 8, 11]), np.array([1, 6, 9]),
                (np.array([0, 1, 3]), np.array([4, 6]), np.array([9])))


def _write(run: Path, table: pa.Table, spec: object) -> None:
    write_table(spec.path(run), table, artefact=spec.name, schema_version=spec.schema_version,  # type: ignore[attr-defined]
                stage="segment", config={}, inputs={})


def test_round_trip(tmp_path: Path) -> None:
    lam = np.array([np.nan, np.nan, 0.9, 0.8, 0.95, 0.3, 0.7, 1.0, 1.0, 0.2, 0.5, 0.9])
    valley = np.zeros(12, dtype=bool)
    valley[[5, 9]] = True
    _write(tmp_path, segment_frames_table(lam, valley, SEGS.labels(12)), SEGMENT_FRAMES)
    _write(tmp_path, segments_table(SEGS), SEGMENTS)
    per_frame, _ = read_segment_frames(tmp_path)
    np.testing.assert_array_equal(per_frame.lambda2, lam)
    np.testing.assert_array_equal(per_frame.is_valley, valley)
    np.testing.assert_array_equal(per_frame.segment, [0, 0, 0, 0, 1, 1, 1, 1, 1, 2, 2, 2])
    back, _ = read_segments(tmp_path)
    for name in ("start", "end", "representative"):
        np.testing.assert_array_equal(getattr(back, name), getattr(SEGS, name))
    assert [k.tolist() for k in back.keyframes] == [k.tolist() for k in SEGS.keyframes]
    table = segments_table(SEGS)
    assert table.schema.field("keyframes").type == pa.list_(pa.int64())


def test_missing_column_and_truncation(tmp_path: Path) -> None:
    _write(tmp_path, segments_table(SEGS).drop(["keyframes"]), SEGMENTS)
    with pytest.raises(ArtefactError, match="missing columns"):
        read_segments(tmp_path)
    _write(tmp_path, segments_table(SEGS), SEGMENTS)
    path = SEGMENTS.path(tmp_path)
    path.write_bytes(path.read_bytes()[:50])
    with pytest.raises(ArtefactError, match="checksum"):
        read_segments(tmp_path)
