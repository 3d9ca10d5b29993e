"""The frames table (Parquet) ↔ :class:`Frames`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa

from vtslam_cli.core.frames import Frames
from vtslam_cli.core.geometry import apply_se2
from vtslam_cli.io.artefacts import Manifest, read_table
from vtslam_cli.io.schemas import FRAMES
from vtslam_cli.io.tables import replace_columns

__all__ = [
    "concat_frames_tables",
    "frames_from_table",
    "frames_to_table",
    "gt_poses",
    "read_frames",
    "replace_gt_poses",
]

_POSE_AXES = ("x", "y", "theta")


def frames_to_table(frames: Frames) -> pa.Table:
    """Columns: frame, timestamp, image_name, image_path, gt_x/y/theta, odom_x/y/theta, room, category,
    in_doorway, visible_objects, sequence."""
    n = len(frames)
    columns: dict[str, pa.Array] = {
        "frame": pa.array(np.arange(n, dtype=np.int64)),
        "timestamp": pa.array(frames.timestamp_s, pa.float64()),
        "image_name": pa.array(frames.image_name, pa.string()),
        "image_path": pa.array(frames.image_path, pa.string()),
        "gt_x": pa.array(frames.pose_gt[:, 0]),
        "gt_y": pa.array(frames.pose_gt[:, 1]),
        "gt_theta": pa.array(frames.pose_gt[:, 2]),
        "odom_x": pa.array(frames.pose_odom[:, 0]),
        "odom_y": pa.array(frames.pose_odom[:, 1]),
        "odom_theta": pa.array(frames.pose_odom[:, 2]),
        "room": pa.array(frames.room, pa.string()),
        "category": pa.array(frames.category, pa.string()),
        "in_doorway": pa.array(
            None if frames.in_doorway is None else frames.in_doorway.tolist(), pa.bool_()
        ) if frames.in_doorway is not None else pa.nulls(n, pa.bool_()),
        "visible_objects": pa.array(frames.visible_objects, pa.list_(pa.string()))
        if frames.visible_objects is not None else pa.nulls(n, pa.list_(pa.string())),
        "sequence": pa.array([frames.sequence] * n, pa.string()),
    }
    return pa.table(columns)


def frames_from_table(table: pa.Table) -> Frames:
    """Inverse of :func:`frames_to_table`."""

    def col(name: str) -> np.ndarray:
        return table.column(name).to_numpy(zero_copy_only=False).astype(float)

    n = table.num_rows
    doorway_col = table.column("in_doorway")
    objects_col = table.column("visible_objects")
    sequence = table.column("sequence")[0].as_py() if n else ""
    return Frames(
        sequence=sequence,
        timestamp_s=col("timestamp"),
        image_name=table.column("image_name").to_pylist(),
        image_path=table.column("image_path").to_pylist(),
        pose_gt=np.column_stack([col("gt_x"), col("gt_y"), col("gt_theta")]).reshape(n, 3),
        pose_odom=np.column_stack([col("odom_x"), col("odom_y"), col("odom_theta")]).reshape(n, 3),
        room=table.column("room").to_pylist(),
        category=table.column("category").to_pylist(),
        in_doorway=None if doorway_col.null_count == n else np.asarray(doorway_col.to_pylist(), dtype=bool),
        visible_objects=None if objects_col.null_count == n else [list(v or []) for v in objects_col.to_pylist()],
    )


def read_frames(run_dir: Path) -> tuple[Frames, Manifest]:
    """Read and check ``RUN/frames.parquet``."""
    table, manifest = read_table(FRAMES.path(run_dir), FRAMES.name, FRAMES.schema_version)
    return frames_from_table(table), manifest


def gt_poses(table: pa.Table, prefix: str = "gt") -> np.ndarray:
    """(N, 3) float64 poses of a frames table's ``{prefix}_x/y/theta`` columns (NaN where unknown)."""
    return np.column_stack([table.column(f"{prefix}_{a}").to_numpy(zero_copy_only=False).astype(float)
                            for a in _POSE_AXES]).reshape(table.num_rows, 3)


def replace_gt_poses(table: pa.Table, pose: np.ndarray, prefix: str = "gt") -> pa.Table:
    """``table`` with its ``{prefix}_x/y/theta`` columns set to ``pose`` (N, 3)."""
    return replace_columns(table, {f"{prefix}_{a}": pose[:, i] for i, a in enumerate(_POSE_AXES)})


def concat_frames_tables(tables: Sequence[pa.Table], frame_offsets: Sequence[int],
                         gt_transforms: Sequence[np.ndarray | None]) -> tuple[pa.Table, list[float]]:
    """Several recordings' frames tables as one: each one's frames offset by its ``frame_offsets`` entry, its
    ground truth moved by its transform (theta_rad, tx_m, ty_m; None: kept), and its timestamps shifted to
    start after the previous one's end (one timeline). Returns the table and each table's shift (s)."""
    parts, shifts = [], []
    end = -np.inf
    for table, frame_offset, transform in zip(tables, frame_offsets, gt_transforms, strict=True):
        t = table.column("timestamp").to_numpy().astype(float)
        shift = 0.0 if not len(t) or t[0] > end else float(end + 1.0 - t[0])
        shifts.append(shift)
        end = float(t[-1] + shift) if len(t) else end
        gt = gt_poses(table)
        if transform is not None and table.num_rows:
            gt = apply_se2(transform, gt)
        parts.append(replace_gt_poses(replace_columns(table, {
            "frame": table.column("frame").to_numpy().astype(np.int64) + frame_offset,
            "timestamp": t + shift,
        }), gt))
    return pa.concat_tables(parts, promote_options="default"), shifts
