"""``vtslam run``: every stage on a dataset with one command, skipping what is up to date."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vtslam_cli.cli.app import (
    ConfigFiles,
    ImageTopic,
    JsonFlag,
    OdomTopic,
    Overrides,
    Overwrite,
    app,
    console,
    lazy_progress_bar,
    resolve_config,
)
from vtslam_cli.cli.output import emit

STEPS = ("frames", "embed", "segment", "build-graph", "label")


@app.command("run")
def run_command(
    dataset: Annotated[Path, typer.Argument(
        help="Dataset folder (COLD layout, or images + poses.csv / TUM) or a ROS 1/ROS 2 bag.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Run folder for every artefact.")],
    until: Annotated[str, typer.Option("--until", help=f"Last step: one of {', '.join(STEPS)}.")] = "label",
    image_topic: ImageTopic = None,
    odom_topic: OdomTopic = None,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    overwrite: Overwrite = False,
    as_json: JsonFlag = False,
) -> None:
    """Run frames → embed → segment → build-graph → label on DATASET; unchanged steps are skipped."""
    from vtslam_cli.errors import InputError
    from vtslam_cli.io.bags import BagTopics
    from vtslam_cli.stages import pipeline

    try:
        last = pipeline.Step(until)
    except ValueError:
        raise InputError(f"--until must be one of {', '.join(STEPS)}, got {until!r}") from None
    reports = pipeline.run(resolve_config(config, overrides), dataset, out, until=last, overwrite=overwrite,
                           progress=None if as_json else lazy_progress_bar,
                           topics=BagTopics(image_topic, odom_topic))
    emit(pipeline.run_result(dataset, out, reports), as_json=as_json, console=console)
