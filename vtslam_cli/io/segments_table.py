"""``RUN/segment_frames.parquet`` and ``RUN/segments.parquet`` ↔ arrays and :class:`Segments`."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa

from vtslam_cli.core.mapping.segment import Segments
from vtslam_cli.errors import ArtefactError
from vtslam_cli.io.artefacts import Manifest, read_table
from vtslam_cli.io.schemas import SEGMENT_FRAMES, SEGMENTS
from vtslam_cli.io.tables import replace_columns

__all__ = [
    "SegmentFrames",
    "concat_segments_tables",
    "offset_segments_table",
    "read_segment_frames",
    "read_segments",
    "segment_frames_table",
    "segments_from_table",
    "segments_table",
]


@dataclasses.dataclass(frozen=True)
class SegmentFrames:
    """Per frame: λ2 of the window ending there, whether it is a valley minimum, its segment."""

    lambda2: np.ndarray  # (N,) float64, NaN during the warm-up
    is_valley: np.ndarray  # (N,) bool
    segment: np.ndarray  # (N,) int64


def segment_frames_table(lambda2: np.ndarray, is_valley: np.ndarray, segment: np.ndarray) -> pa.Table:
    """Columns frame (int64), lambda2 (float64), is_valley (bool), segment (int64)."""
    n = len(lambda2)
    return pa.table({
        "frame": pa.array(np.arange(n, dtype=np.int64)),
        "lambda2": pa.array(np.asarray(lambda2, dtype=np.float64)),
        "is_valley": pa.array(np.asarray(is_valley, dtype=bool)),
        "segment": pa.array(np.asarray(segment, dtype=np.int64)),
    })


def segments_table(segments: Segments) -> pa.Table:
    """Columns segment, start, end (inclusive), representative (int64) and keyframes (list<int64>)."""
    return pa.table({
        "segment": pa.array(np.arange(len(segments), dtype=np.int64)),
        "start": pa.array(np.asarray(segments.start, dtype=np.int64)),
        "end": pa.array(np.asarray(segments.end, dtype=np.int64)),
        "representative": pa.array(np.asarray(segments.representative, dtype=np.int64)),
        "keyframes": pa.array([np.asarray(k, dtype=np.int64) for k in segments.keyframes], pa.list_(pa.int64())),
    })


def _columns(table: pa.Table, path: Path, names: set[str]) -> None:
    missing = names - set(table.column_names)
    if missing:
        raise ArtefactError(f"{path}: missing columns {sorted(missing)}")


def segments_from_table(table: pa.Table) -> Segments:
    """Inverse of :func:`segments_table` (rows in segment order)."""
    table = table.sort_by("segment")

    def ints(name: str) -> np.ndarray:
        return table.column(name).to_numpy().astype(np.int64)

    keyframes = tuple(np.asarray(k or [], dtype=np.int64) for k in table.column("keyframes").to_pylist())
    return Segments(ints("start"), ints("end"), ints("representative"), keyframes)


def read_segments(run_dir: Path) -> tuple[Segments, Manifest]:
    """Read and check ``RUN/segments.parquet``."""
    path = SEGMENTS.path(run_dir)
    table, manifest = read_table(path, SEGMENTS.name, SEGMENTS.schema_version)
    _columns(table, path, {"segment", "start", "end", "representative", "keyframes"})
    return segments_from_table(table), manifest


def read_segment_frames(run_dir: Path) -> tuple[SegmentFrames, Manifest]:
    """Read and check ``RUN/segment_frames.parquet``."""
    path = SEGMENT_FRAMES.path(run_dir)
    table, manifest = read_table(path, SEGMENT_FRAMES.name, SEGMENT_FRAMES.schema_version)
    _columns(table, path, {"frame", "lambda2", "is_valley", "segment"})
    table = table.sort_by("frame")
    return SegmentFrames(
        table.column("lambda2").to_numpy(zero_copy_only=False).astype(np.float64),
        table.column("is_valley").to_numpy(zero_copy_only=False).astype(bool),
        table.column("segment").to_numpy().astype(np.int64),
    ), manifest


def offset_segments_table(table: pa.Table, *, segment_offset: int, frame_offset: int) -> pa.Table:
    """``table`` with its segment ids offset by ``segment_offset`` and its frames (start, end, representative,
    keyframes) by ``frame_offset``, as when recordings are numbered one after another."""
    f = frame_offset
    return replace_columns(table, {
        "segment": table.column("segment").to_numpy().astype(np.int64) + segment_offset,
        "start": table.column("start").to_numpy().astype(np.int64) + f,
        "end": table.column("end").to_numpy().astype(np.int64) + f,
        "representative": table.column("representative").to_numpy().astype(np.int64) + f,
        "keyframes": [[int(k) + f for k in row or []] for row in table.column("keyframes").to_pylist()],
    })


def concat_segments_tables(tables: Sequence[pa.Table], segment_offsets: Sequence[int],
                           frame_offsets: Sequence[int]) -> pa.Table:
    """Several recordings' segments tables as one, each offset by :func:`offset_segments_table`."""
    return pa.concat_tables([offset_segments_table(t, segment_offset=s, frame_offset=f)
                             for t, s, f in zip(tables, segment_offsets, frame_offsets, strict=True)],
                            promote_options="default")
