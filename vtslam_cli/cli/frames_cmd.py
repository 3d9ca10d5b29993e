"""``vtslam frames``: read a dataset into a run folder's frames table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vtslam_cli.cli.app import ImageTopic, JsonFlag, OdomTopic, Overwrite, app, console
from vtslam_cli.cli.output import Result, Section, emit


@app.command("frames")
def frames_command(
    dataset: Annotated[Path, typer.Argument(
        help="Dataset folder (COLD layout, or images + poses.csv / TUM) or a ROS 1/ROS 2 bag.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Run folder to write frames.parquet into.")],
    image_topic: ImageTopic = None,
    odom_topic: OdomTopic = None,
    overwrite: Overwrite = False,
    as_json: JsonFlag = False,
) -> None:
    """Read a dataset into the frames table and summarise it (frames, duration, path length, rooms)."""
    from vtslam_cli.io.bags import BagTopics
    from vtslam_cli.stages import frames as frames_stage

    result = frames_stage.run(dataset, out, overwrite=overwrite, topics=BagTopics(image_topic, odom_topic))
    summary = result.summary
    length = "—" if summary.path_length_m is None else f"{summary.path_length_m:.1f} m"
    row = (
        str(summary.frames),
        f"{summary.duration_s:.1f} s",
        length,
        f"{len(summary.rooms_visited)} ({summary.room_visits} visits): " + ", ".join(summary.rooms_visited),
        f"{'yes' if summary.has_images else 'no'} / {'yes' if summary.has_odometry else 'no'}",
    )
    emit(Result(
        {
            "frames": summary.frames,
            "duration_s": summary.duration_s,
            "path_length_m": summary.path_length_m,
            "rooms_visited": summary.rooms_visited,
            "room_visits": summary.room_visits,
            "has_images": summary.has_images,
            "has_odometry": summary.has_odometry,
            "skipped": result.skipped,
        },
        (Section(f"{dataset} → {result.frames_path}" + (" (up to date)" if result.skipped else ""),
                 ("frames", "duration", "path length", "rooms visited", "images / odometry"), (row,),
                 right=("frames", "duration", "path length")),),
    ), as_json=as_json, console=console)
