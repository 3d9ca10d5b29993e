"""``vtslam align``: fuse the maps of two or more recordings of one environment into one map."""

from __future__ import annotations

import dataclasses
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
    app,
    console,
    lazy_progress_bar,
    print_json,
    resolve_config,
)


@app.command("align")
def align_command(
    graphs: Annotated[list[Path], typer.Argument(help="Run folders holding graphs (build-graph or align "
                                                      "output) of one environment; the first sets the frame (an "
                                                      "aligned map's recordings come first and keep its frame).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Run folder to write the fused graph into.")],
    assume_same_frame: Annotated[bool, typer.Option(
        "--assume-same-frame", help="Skip registration: the graphs' pose frames already agree (e.g. ground-truth "
                                    "poses of one lab).")] = False,
    no_expand: Annotated[bool, typer.Option(
        "--no-expand", help="Align an input that is an aligned map as one graph, instead of re-aligning from its "
                            "recordings (the default whenever they are unchanged).")] = False,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    overwrite: Overwrite = False,
    as_json: JsonFlag = False,
) -> None:
    """Register the recordings onto the first (descriptor matches, SE(2) RANSAC), fuse matching places, keep every
    recording's edges, re-route, and optimise all of them jointly in GTSAM. The output is an ordinary graph.

    Adding a recording to an aligned map re-aligns from the map's recordings when they are unchanged, so the
    result is the one of aligning all at once; otherwise (or with --no-expand) the map is one input, with a
    warning."""
    from vtslam_cli.core.mapping.align import AlignConfig
    from vtslam_cli.io.config import stage_config
    from vtslam_cli.stages import align as align_stage
    from vtslam_cli.viz.align import ALIGN_PNG, save_alignment_figure

    conf = stage_config(resolve_config(config, overrides), AlignConfig)
    with lazy_progress_bar("align", enabled=not as_json) as progress:
        result = align_stage.run(conf, graphs, out, assume_same_frame=assume_same_frame, expand=not no_expand,
                                 overwrite=overwrite, progress=progress)
    figure = out / ALIGN_PNG
    if not result.skipped or not figure.is_file():
        view = align_stage.alignment_view(out)
        save_alignment_figure(figure, view.fused, view.inputs, shared=view.shared, floorplan=view.floorplan)
    if as_json:
        print_json({
            "out": str(out),
            "nodes": result.nodes,
            "edges": result.edges,
            "fused_nodes": result.fused_nodes,
            "merged_input_nodes": result.merged_input_nodes,
            "rerouted_edges": result.rerouted_edges,
            "inputs": [dataclasses.asdict(i) for i in result.inputs],
            "recordings": [dataclasses.asdict(r) for r in result.recordings],
            "figure": str(figure),
            "skipped": result.skipped,
            "incremental": [{**dataclasses.asdict(e), "mode": e.mode.value} for e in result.expansions],
            "warnings": list(result.warnings),
        })
        return
    table = Table(title=f"align → {out}" + (" (up to date)" if result.skipped else ""))
    for column in ("input", "nodes", "edges", "registration", "inliers", "rms"):
        table.add_column(column, justify="left" if column in ("input", "registration") else "right")
    for summary in result.inputs:
        theta, tx, ty = summary.transform
        registered = summary.estimated
        table.add_row(
            summary.sequence or summary.run_dir,
            str(summary.nodes),
            str(summary.edges),
            f"{math.degrees(theta):.1f}°, ({tx:.2f}, {ty:.2f}) m" if registered else "reference" if
            summary is result.inputs[0] else "same frame",
            f"{summary.inliers}/{summary.matches}" if registered else "—",
            f"{summary.rms_m:.2f} m" if summary.rms_m is not None else "—",
        )
    console.print(table)
    console.print(
        f"fused ({len(result.recordings)} recordings): {result.nodes} nodes, {result.edges} edges; "
        f"{result.fused_nodes} places seen by two or more, {result.merged_input_nodes} input nodes merged, "
        f"{result.rerouted_edges} edges re-routed"
    )
    for expansion in result.expansions:
        if expansion.mode is align_stage.Incremental.EXPANDED:
            console.print(f"re-aligned {expansion.map_dir} from its {len(expansion.sources)} unchanged sources")
    for line in result.warnings:
        console.print(f"[yellow]warning:[/yellow] {line}", highlight=False)
    console.print(f"wrote {figure}")
