"""``vtslam segment``, ``vtslam evaluate segments``, ``vtslam plot lambda2`` and ``vtslam plot segments``."""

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
    RunDir,
    RunOrDataset,
    RunOut,
    app,
    console,
    evaluate_app,
    lazy_progress_bar,
    plot_app,
    resolve_config,
)
from vtslam_cli.cli.output import emit

OutOption = Annotated[Path | None, typer.Option("--out", "-o", help="PNG to write (default: in the run folder).")]


@app.command("segment")
def segment_command(
    run_dir: RunOrDataset,
    out: RunOut = None,
    image_topic: ImageTopic = None,
    odom_topic: OdomTopic = None,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    overwrite: Overwrite = False,
    as_json: JsonFlag = False,
) -> None:
    """Cut the recording into places at the valleys of λ2 (algebraic connectivity of the last n frames)."""
    from vtslam_cli.core.mapping.segment import SegmentConfig
    from vtslam_cli.io.bags import BagTopics
    from vtslam_cli.io.config import stage_config
    from vtslam_cli.stages import pipeline
    from vtslam_cli.stages import segment as stage

    resolved = resolve_config(config, overrides)
    conf = stage_config(resolved, SegmentConfig)
    run_dir = pipeline.prepare_run(resolved, run_dir, out, pipeline.Step.SEGMENT, overwrite=overwrite,
                                   progress=None if as_json else lazy_progress_bar,
                                   topics=BagTopics(image_topic, odom_topic))
    with lazy_progress_bar("λ2 of every window", enabled=not as_json) as progress:
        result = stage.run(conf, run_dir, overwrite=overwrite, progress=progress)
    emit(result.as_result(run_dir), as_json=as_json, console=console)


@evaluate_app.command("segments")
def evaluate_segments_command(
    run_dir: RunDir,
    tolerance: Annotated[int, typer.Option("--tolerance", "-k", min=0,
                                           help="± frames within which a boundary counts as found.")] = 5,
    as_json: JsonFlag = False,
) -> None:
    """Boundary precision/recall/F1, purity, rooms covered and over-segmentation against the true rooms."""
    from vtslam_cli.stages import segment as stage

    scores = stage.evaluate(run_dir, tolerance=tolerance)
    emit(scores.as_result(str(run_dir)), as_json=as_json, console=console)


@plot_app.command("lambda2")
def plot_lambda2_command(run_dir: RunDir, out: OutOption = None) -> None:
    """λ2 per frame with the detected valleys and, where the frames carry rooms, the true room changes."""
    from vtslam_cli.stages.plot import lambda2_view
    from vtslam_cli.viz.segment import save_lambda2_figure

    view = lambda2_view(run_dir)
    path = save_lambda2_figure(
        out or Path(run_dir) / "lambda2.png", view.lambda2, window=view.window, gamma=view.gamma,
        valleys=view.valleys, boundaries=view.boundaries, levels=view.levels, rule=view.rule, room=view.room,
        title=f"{view.sequence}: λ2 of the last {view.window} frames",
    )
    console.print(f"wrote {path}")


@plot_app.command("segments")
def plot_segments_command(
    run_dir: RunDir,
    floorplan: Annotated[Path | None, typer.Option(
        "--floorplan", help="Floor-plan folder (map.png + map.yaml …); default: the dataset's own, if any.")] = None,
    out: OutOption = None,
) -> None:
    """The trajectory coloured by segment, representative keyframes starred, over the floor plan."""
    from vtslam_cli.stages.plot import segments_view
    from vtslam_cli.viz.segment import save_segments_figure

    view = segments_view(run_dir, floorplan)
    path = save_segments_figure(
        out or Path(run_dir) / "segments.png", view.xy, view.segment, view.representative,
        floorplan=view.floorplan, pose_frame=view.pose_frame,
        title=f"{view.sequence}: {len(view.representative)} segments",
    )
    console.print(f"wrote {path}")
