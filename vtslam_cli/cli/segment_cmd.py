"""``vtslam segment``, ``vtslam evaluate segments``, ``vtslam plot lambda2`` and ``vtslam plot segments``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from vtslam_cli.cli.app import (
    ConfigFiles,
    JsonFlag,
    Overrides,
    Overwrite,
    RunDir,
    app,
    console,
    evaluate_app,
    lazy_progress_bar,
    plot_app,
    print_json,
    resolve_config,
)

OutOption = Annotated[Path | None, typer.Option("--out", "-o", help="PNG to write (default: in the run folder).")]


def _fmt(value: float, digits: int = 3) -> str:
    return "—" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


@app.command("segment")
def segment_command(
    run_dir: RunDir,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    overwrite: Overwrite = False,
    as_json: JsonFlag = False,
) -> None:
    """Cut the recording into places at the valleys of λ2 (algebraic connectivity of the last n frames)."""
    from vtslam_cli.core.mapping.segment import SegmentConfig
    from vtslam_cli.io.config import stage_config
    from vtslam_cli.stages import segment as stage

    conf = stage_config(resolve_config(config, overrides), SegmentConfig)
    with lazy_progress_bar("λ2 of every window", enabled=not as_json) as progress:
        result = stage.run(conf, run_dir, overwrite=overwrite, progress=progress)
    if as_json:
        print_json({
            "frames": result.frames, "segments": result.segments, "valleys": result.valleys,
            "lambda2_frames_per_s": result.lambda2_frames_per_s, "dense_windows": result.dense_windows,
            "skipped": result.skipped, "segments_path": str(result.segments_path),
            "segment_frames_path": str(result.segment_frames_path),
        })
        return
    table = Table(title=f"{run_dir} → {result.segments_path.name}, {result.segment_frames_path.name}")
    for column in ("frames", "valleys", "segments", "speed", "dense windows", "status"):
        table.add_column(column, justify="right")
    speed = "—" if result.lambda2_frames_per_s is None else f"{result.lambda2_frames_per_s:,.0f} frames/s"
    table.add_row(str(result.frames), str(result.valleys), str(result.segments), speed, str(result.dense_windows),
                  "up to date" if result.skipped else "computed")
    console.print(table)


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
    if as_json:
        print_json(scores.as_dict())
        return
    table = Table(title=f"segments of {run_dir} against the ground-truth rooms (±{tolerance} frames)")
    table.add_column("measure")
    table.add_column("value", justify="right")
    table.add_column("target", justify="right")
    rows = [
        ("boundary precision", _fmt(scores.boundary_precision), ""),
        ("boundary recall", _fmt(scores.boundary_recall), ""),
        ("boundary F1", _fmt(scores.boundary_f1), "≥ 0.70"),
        ("segment purity", _fmt(scores.purity), "≥ 0.90"),
        ("rooms covered", _fmt(scores.rooms_covered), "≥ 0.90"),
        ("over-segmentation (segments per room visit)", _fmt(scores.over_segmentation, 2), "≤ 2"),
        ("mean boundary offset (frames)", _fmt(scores.mean_offset_frames, 1), ""),
        ("segments / room visits / rooms", f"{scores.segments} / {scores.room_visits} / {scores.rooms_visited}", ""),
        ("boundaries detected / true / matched",
         f"{scores.detected_boundaries} / {scores.true_boundaries} / {scores.matched_boundaries}", ""),
    ]
    for row in rows:
        table.add_row(*row)
    console.print(table)


@plot_app.command("lambda2")
def plot_lambda2_command(run_dir: RunDir, out: OutOption = None) -> None:
    """λ2 per frame with the detected valleys and, where the frames carry rooms, the true room changes."""
    from vtslam_cli.io.artefacts import read_manifest
    from vtslam_cli.io.frames_table import read_frames
    from vtslam_cli.io.schemas import SEGMENTS
    from vtslam_cli.io.segments_table import read_segment_frames, read_segments
    from vtslam_cli.viz.segment import save_lambda2_figure

    per_frame, manifest = read_segment_frames(run_dir)
    segments, _ = read_segments(run_dir)
    frames, _ = read_frames(run_dir)
    conf = read_manifest(SEGMENTS.path(run_dir)).config
    room = frames.room if any(r is not None for r in frames.room) else None
    path = save_lambda2_figure(
        out or Path(run_dir) / "lambda2.png", per_frame.lambda2, window=int(manifest.extra["window"]),
        gamma=float(conf["gamma"]), delta=float(conf["delta"]),
        valleys=per_frame.is_valley.nonzero()[0], boundaries=segments.start[1:], room=room,
        title=f"{frames.sequence}: λ2 of the last {manifest.extra['window']} frames",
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
    import numpy as np

    from vtslam_cli.errors import InputError
    from vtslam_cli.io.floorplan import recorded_floorplan
    from vtslam_cli.io.frames_table import read_frames
    from vtslam_cli.io.segments_table import read_segment_frames, read_segments
    from vtslam_cli.viz.segment import save_segments_figure

    frames, _ = read_frames(run_dir)
    per_frame, _ = read_segment_frames(run_dir)
    segments, _ = read_segments(run_dir)
    if frames.has_gt:
        xy, pose_frame = frames.pose_gt[:, :2], "ground-truth"
    elif frames.has_odometry:
        xy, pose_frame = frames.pose_odom[:, :2], "odometry"
    else:
        raise InputError(f"{run_dir}: the frames have neither ground-truth nor odometry poses to draw")
    plan = recorded_floorplan(run_dir, floorplan) if frames.has_gt else None
    path = save_segments_figure(
        out or Path(run_dir) / "segments.png", xy, per_frame.segment, np.asarray(segments.representative),
        floorplan=plan, pose_frame=pose_frame, title=f"{frames.sequence}: {len(segments)} segments",
    )
    console.print(f"wrote {path}")
