"""Stage ``frames``: read a dataset folder or a ROS bag into the frames table of a run folder.

A bag's images are extracted into ``RUN/images/`` (atomically, by :func:`vtslam_cli.io.bags.read_bag`), so
that every later stage reads image files whatever the dataset was: ``embed`` keeps its decoding threads,
its resumable chunks and its flat memory, and ``label``/``plot`` find keyframes by path.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from vtslam_cli.core.frames import FramesSummary, summarise
from vtslam_cli.core.result import Result, Section, stage_title
from vtslam_cli.io.artefacts import is_fresh, locks_output, write_table
from vtslam_cli.io.bags import BagTopics, is_bag
from vtslam_cli.io.datasets import dataset_fingerprint, find_floorplan, read_dataset
from vtslam_cli.io.frames_table import frames_to_table, read_frames
from vtslam_cli.io.schemas import FRAMES
from vtslam_cli.io.simulated import read_odometry_model

__all__ = ["BAG_IMAGES_DIR", "FramesOutputs", "run"]

#: Where the images of a bag go inside the run folder.
BAG_IMAGES_DIR = "images"


@dataclasses.dataclass(frozen=True)
class FramesOutputs:
    """Where the frames table went, what it holds, and whether it was reused."""

    frames_path: Path
    summary: FramesSummary
    skipped: bool

    def as_result(self, dataset: Path) -> Result:
        """``vtslam frames``' report of reading ``dataset``: the summary's figures, one row of them."""
        summary = self.summary
        length = "—" if summary.path_length_m is None else f"{summary.path_length_m:.1f} m"
        row = (
            str(summary.frames),
            f"{summary.duration_s:.1f} s",
            length,
            f"{len(summary.rooms_visited)} ({summary.room_visits} visits): " + ", ".join(summary.rooms_visited),
            f"{'yes' if summary.has_images else 'no'} / {'yes' if summary.has_odometry else 'no'}",
        )
        return Result(
            {**dataclasses.asdict(summary), "skipped": self.skipped},
            (Section(stage_title(f"{dataset} → {self.frames_path}", self.skipped),
                     ("frames", "duration", "path length", "rooms visited", "images / odometry"), (row,),
                     right=("frames", "duration", "path length")),),
        )


def _images_present(frames_paths: list[str | None]) -> bool:
    return all(p is not None and Path(p).is_file() for p in frames_paths)


@locks_output("out_dir")
def run(dataset: Path, out_dir: Path, *, overwrite: bool = False, topics: BagTopics | None = None) -> FramesOutputs:
    """Read ``dataset`` and write ``out_dir/frames.parquet``; skip when it is already up to date.

    ``topics`` chooses a bag's image and odometry topics (None: found automatically).
    """
    dataset = Path(dataset)
    out_dir = Path(out_dir)
    path = FRAMES.path(out_dir)
    bag = is_bag(dataset)
    if not dataset.is_dir() and not bag:
        read_dataset(dataset)  # raises the reader's one-line error
    inputs = {"dataset": dataset_fingerprint(dataset)}
    config: dict[str, Any] = {"dataset": str(dataset.resolve())}
    if bag:
        topics = topics or BagTopics()
        config.update(image_topic=topics.image, odom_topic=topics.odom)
    if not overwrite and is_fresh(path, config, inputs, FRAMES.schema_version):
        frames, _ = read_frames(out_dir)
        if not bag or _images_present(frames.image_path):
            return FramesOutputs(path, summarise(frames), skipped=True)
    frames = read_dataset(dataset, images_dir=out_dir / BAG_IMAGES_DIR if bag else None, topics=topics)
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
            "odometry": read_odometry_model(dataset) if frames.has_odometry else None,
            "frames": len(frames),
        },
    )
    return FramesOutputs(path, summarise(frames), skipped=False)
