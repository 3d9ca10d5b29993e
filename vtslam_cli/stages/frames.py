"""Stage ``frames``: read a dataset folder into the frames table of a run folder."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from vtslam_cli.core.frames import FramesSummary, summarise
from vtslam_cli.io.artefacts import is_fresh, locks_output, write_table
from vtslam_cli.io.datasets import dataset_fingerprint, find_floorplan, read_dataset
from vtslam_cli.io.frames_table import frames_to_table, read_frames
from vtslam_cli.io.schemas import FRAMES

__all__ = ["FramesOutputs", "run"]


@dataclasses.dataclass(frozen=True)
class FramesOutputs:
    """Where the frames table went, what it holds, and whether it was reused."""

    frames_path: Path
    summary: FramesSummary
    skipped: bool


@locks_output("out_dir")
def run(dataset: Path, out_dir: Path, *, overwrite: bool = False) -> FramesOutputs:
    """Read ``dataset`` and write ``out_dir/frames.parquet``; skip when it is already up to date."""
    dataset = Path(dataset)
    path = FRAMES.path(out_dir)
    if not dataset.is_dir():
        read_dataset(dataset)  # raises the reader's one-line error
    inputs = {"dataset": dataset_fingerprint(dataset)}
    config: dict[str, Any] = {"dataset": str(dataset.resolve())}
    if not overwrite and is_fresh(path, config, inputs, FRAMES.schema_version):
        frames, _ = read_frames(out_dir)
        return FramesOutputs(path, summarise(frames), skipped=True)
    frames = read_dataset(dataset)
    floorplan = find_floorplan(dataset)
    write_table(
        path,
        frames_to_table(frames),
        artefact=FRAMES.name,
        schema_version=FRAMES.schema_version,
        stage="frames",
        config=config,
        inputs=inputs,
        extra={
            "dataset_root": str(dataset.resolve()),
            "floorplan": str(floorplan.resolve()) if floorplan else None,
            "has_images": frames.has_images,
            "has_gt": frames.has_gt,
            "has_odometry": frames.has_odometry,
            "has_labels": frames.has_labels,
            "frames": len(frames),
        },
    )
    return FramesOutputs(path, summarise(frames), skipped=False)
