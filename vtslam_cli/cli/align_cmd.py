"""``vtslam align``: fuse the maps of two or more recordings of one environment into one map."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from vtslam_cli.cli.app import (
    ConfigFiles,
    JsonFlag,
    Overrides,
    Overwrite,
    RunDir,
    app,
    console,
    lazy_progress_bar,
    plot_app,
    resolve_config,
)
from vtslam_cli.cli.output import Result, Section, emit

if TYPE_CHECKING:
    from vtslam_cli.core.mapping.align import AlignConfig
    from vtslam_cli.stages import align as align_stage
    from vtslam_cli.stages.align import InputSummary


@app.command("align")
def align_command(
    graphs: Annotated[list[Path], typer.Argument(help="Run folders or .vtmap files holding graphs (build-graph or "
                                                      "align output) of one environment; the first sets the frame "
                                                      "(an aligned map's recordings come first and keep its frame).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Run folder to write the fused graph into, or a .vtmap "
                                                          "file to pack it into.")],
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
    from vtslam_cli.io.vtmap import is_vtmap, map_folder, pack_map

    conf = stage_config(resolve_config(config, overrides), AlignConfig)
    graphs = [map_folder(g) for g in graphs]
    packed = out if is_vtmap(out) else None
    with contextlib.ExitStack() as stack:
        if packed is not None:  # fuse into a folder beside the map file, packed once done
            import tempfile

            packed.parent.mkdir(parents=True, exist_ok=True)
            out = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix=f".{packed.name}.", dir=packed.parent)))
            overwrite = True
        result, figure = _align_into(conf, graphs, out, assume_same_frame=assume_same_frame, expand=not no_expand,
                                     overwrite=overwrite, as_json=as_json)
        if packed is not None:
            kept = packed.with_name(f"{packed.stem}.{figure.name}")
            shutil.copyfile(figure, kept)
            pack_map(out, packed)
            out, figure = packed, kept
    _print_align(result, out, figure, as_json=as_json)


def _align_into(conf: AlignConfig, graphs: list[Path], out: Path, *, assume_same_frame: bool, expand: bool,
                overwrite: bool, as_json: bool) -> tuple[align_stage.AlignOutputs, Path]:
    """Run the align stage into the folder ``out`` and draw its figure there."""
    from vtslam_cli.stages import align as align_stage
    from vtslam_cli.viz.align import ALIGN_PNG, save_alignment_figure

    with lazy_progress_bar("align", enabled=not as_json) as progress:
        result = align_stage.run(conf, graphs, out, assume_same_frame=assume_same_frame, expand=expand,
                                 overwrite=overwrite, progress=progress)
    figure = out / ALIGN_PNG
    if not result.skipped or not figure.is_file():
        view = align_stage.alignment_view(out)
        save_alignment_figure(figure, view.fused, view.inputs, shared=view.shared, floorplan=view.floorplan)
    return result, figure


def _print_align(result: align_stage.AlignOutputs, out: Path, figure: Path, *, as_json: bool) -> None:
    """The summary (or JSON) of an align run."""
    from vtslam_cli.stages import align as align_stage

    columns = ("input", "nodes", "edges", "registration", "inliers", "rms")
    rows = tuple(_input_row(summary, summary is result.inputs[0]) for summary in result.inputs)
    expanded = tuple(f"re-aligned {e.map_dir} from its {len(e.sources)} unchanged sources"
                     for e in result.expansions if e.mode is align_stage.Incremental.EXPANDED)
    emit(Result(
        {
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
        },
        (Section(f"align → {out}" + (" (up to date)" if result.skipped else ""), columns, rows,
                 right=("nodes", "edges", "inliers", "rms")),),
        lines=(
            f"fused ({len(result.recordings)} recordings): {result.nodes} nodes, {result.edges} edges; "
            f"{result.fused_nodes} places seen by two or more, {result.merged_input_nodes} input nodes merged, "
            f"{result.rerouted_edges} edges re-routed",
            *expanded,
            *(f"warning: {line}" for line in result.warnings),
            f"wrote {figure}",
        ),
    ), as_json=as_json, console=console)


def _input_row(summary: InputSummary, first: bool) -> tuple[str, ...]:
    """One input's cells in the align table: its registration onto the reference, or why it has none."""
    theta, tx, ty = summary.transform
    registered = summary.estimated
    return (
        summary.sequence or summary.run_dir,
        str(summary.nodes),
        str(summary.edges),
        f"{math.degrees(theta):.1f}°, ({tx:.2f}, {ty:.2f}) m" if registered else "reference" if first
        else "same frame",
        f"{summary.inliers}/{summary.matches}" if registered else "—",
        f"{summary.rms_m:.2f} m" if summary.rms_m is not None else "—",
    )


@plot_app.command("align")
def plot_align_command(
    run_dir: RunDir,
    floorplan: Annotated[Path | None, typer.Option("--floorplan", help="Floor-plan folder; default: the "
                                                                        "first recording's.")] = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="PNG path (default RUN/align.png).")] = None,
) -> None:
    """A fused map's recordings as registered before fusion, one colour each, beside the fused map (what
    vtslam align draws); vtslam plot map draws the fused map itself."""
    from vtslam_cli.stages import align as align_stage
    from vtslam_cli.viz.align import ALIGN_PNG, save_alignment_figure

    view = align_stage.alignment_view(Path(run_dir), floorplan)
    path = out or Path(run_dir) / ALIGN_PNG
    save_alignment_figure(path, view.fused, view.inputs, shared=view.shared, floorplan=view.floorplan)
    console.print(f"wrote {path}")
