"""``vtslam align``: fuse the maps of two or more recordings of one environment into one map."""

from __future__ import annotations

import contextlib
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
from vtslam_cli.cli.output import emit

if TYPE_CHECKING:
    from vtslam_cli.core.mapping.align import AlignConfig
    from vtslam_cli.stages import align as align_stage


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
    from vtslam_cli.stages.align_summary import align_result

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
    emit(align_result(result, out, figure), as_json=as_json, console=console)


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
