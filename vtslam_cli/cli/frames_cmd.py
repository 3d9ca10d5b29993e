"""``vtslam frames``: read a dataset into a run folder's frames table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vtslam_cli.cli.app import ImageTopic, JsonFlag, OdomTopic, Overwrite, app, console
from vtslam_cli.cli.output import emit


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
    emit(result.as_result(dataset), as_json=as_json, console=console)
