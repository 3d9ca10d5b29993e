"""``vtslam simulate``: render a COLD-format sequence of a generated office or of a real COLD trajectory."""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from vtslam_cli.cli.app import (
    ConfigFiles,
    JsonFlag,
    Overrides,
    Overwrite,
    app,
    console,
    flag_overrides,
    lazy_progress_bar,
    plot_app,
    resolve_config,
)
from vtslam_cli.cli.output import emit
from vtslam_cli.errors import InputError

if TYPE_CHECKING:
    from vtslam_cli.core.progress import ProgressFn
    from vtslam_cli.core.simulation.simulation import SimulateConfig
    from vtslam_cli.core.simulation.world import Projection
    from vtslam_cli.stages.simulate import SimulateOutputs

_SIZE = re.compile(r"^\s*(\d+)\s*[xX×]\s*(\d+)\s*$")


def _size_overrides(projection: Projection, size: str) -> list[str]:
    """The --size image size as overrides: a panorama's size when the projection is panoramic."""
    from vtslam_cli.core.simulation.world import Projection

    match = _SIZE.match(size)
    if match is None:
        raise InputError(f"--size expects WIDTHxHEIGHT, e.g. 320x240, got {size!r}")
    keys = ("panorama_width", "panorama_height") if projection is Projection.PANORAMIC else ("width", "height")
    return flag_overrides("simulate", **{keys[0]: int(match[1]), keys[1]: int(match[2])})


@app.command("simulate")
def simulate_command(
    out: Annotated[Path, typer.Option("--out", "-o", help="Sequence folder to write (COLD layout).")],
    layout: Annotated[str | None, typer.Option(
        "--layout", help="Procedural floor plan to generate: office (the default without --trajectory).")] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Seed of the generated office, route and looks.")] = None,
    trajectory: Annotated[Path | None, typer.Option(
        "--trajectory", help="A COLD sequence folder (localization/places.lst + floorplan/) to render instead.")
    ] = None,
    condition: Annotated[str | None, typer.Option(
        "--condition", help="Lighting: cloudy, sunny or night.")] = None,
    projection: Annotated[str | None, typer.Option(
        "--projection", help="Camera: perspective (COLD's forward camera) or panoramic (360°).")] = None,
    size: Annotated[str | None, typer.Option(
        "--size", help="Image size WIDTHxHEIGHT (default 320x240; a panorama's 512x160).")] = None,
    frames: Annotated[int | None, typer.Option(
        "--frames", help="Frames of a generated route (0: the whole route; cut or extended to this many).")] = None,
    fmt: Annotated[str, typer.Option(
        "--format", help="cold (a COLD sequence folder) or rosbag2 (a ROS 2 MCAP bag folder with the same images, "
                         "odometry and ground truth).")] = "cold",
    config: ConfigFiles = None,
    overrides: Overrides = None,
    overwrite: Overwrite = False,
    as_json: JsonFlag = False,
) -> None:
    """Render first-person images by ray casting through a floor plan, with odometry and full ground truth
    (rooms, doorways, visible objects, loop-closure revisits). The output is read by every other command."""
    from vtslam_cli.core.simulation.simulation import SimulateConfig
    from vtslam_cli.io.config import stage_config
    from vtslam_cli.stages import simulate as simulate_stage

    if trajectory is not None and (layout is not None or frames is not None):
        raise InputError("--trajectory renders a real trajectory: it takes neither --layout nor --frames")
    if fmt not in ("cold", "rosbag2"):
        raise InputError(f"--format must be cold or rosbag2, got {fmt!r}")
    extra = [*(overrides or []), *flag_overrides("simulate", layout=layout, seed=seed, condition=condition,
                                                      frames=frames, projection=projection)]
    conf = stage_config(resolve_config(config, extra), SimulateConfig)
    if size is not None:  # the keys --size sets depend on the projection the configuration resolved to
        conf = stage_config(resolve_config(config, [*extra, *_size_overrides(conf.projection, size)]), SimulateConfig)
    with lazy_progress_bar("simulate", enabled=not as_json) as progress:
        if fmt == "rosbag2":
            result = _simulate_rosbag2(conf, out, trajectory, progress)
        else:
            result = simulate_stage.run(conf, out, trajectory=trajectory, overwrite=overwrite, progress=progress)
    emit(result.as_result(out if fmt == "rosbag2" else None, fmt), as_json=as_json, console=console)


def _simulate_rosbag2(conf: SimulateConfig, out: Path, trajectory: Path | None,
                      progress: ProgressFn) -> SimulateOutputs:
    """Render into a temporary COLD folder beside ``out``, then write it as a ROS 2 MCAP bag folder ``out``."""
    import tempfile

    from vtslam_cli.io.bags import BagStorage, bag_from_sequence
    from vtslam_cli.stages import simulate as simulate_stage

    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{out.name}.render-", dir=out.parent) as tmp:
        result = simulate_stage.run(conf, Path(tmp) / out.name, trajectory=trajectory, progress=progress)
        bag_from_sequence(result.sequence_dir, out, BagStorage.MCAP)
    return result


@plot_app.command("frames")
def plot_frames_command(
    sequence: Annotated[Path, typer.Argument(help="A sequence folder (COLD layout) with images.")],
    out: Annotated[Path | None, typer.Option("--out", "-o", help="PNG path (default SEQ_frames.png beside SEQ).")
                   ] = None,
    every: Annotated[float, typer.Option("--every", help="Seconds between the frames shown.")] = 3.0,
    columns: Annotated[int, typer.Option("--columns", help="Tiles per row.")] = 6,
    max_frames: Annotated[int, typer.Option("--max-frames", help="At most this many tiles.")] = 48,
) -> None:
    """A contact sheet: a frame every few seconds, labelled with its time, room and lighting condition."""
    from vtslam_cli.stages.plot import frames_view
    from vtslam_cli.viz.simulate import save_contact_sheet

    if not every > 0 or columns < 1 or max_frames < 1:  # NaN is not positive either
        raise InputError("--every must be positive, --columns and --max-frames at least 1")
    view = frames_view(sequence, every_s=every, max_frames=max_frames)
    path = out or sequence.parent / f"{sequence.name}_frames.png"
    save_contact_sheet(view, path, columns=columns)
    console.print(f"wrote {path}")


@plot_app.command("floorplan")
def plot_floorplan_command(
    folder: Annotated[Path, typer.Argument(help="A floor-plan folder (map.yaml …), or a sequence holding floorplan/.")],
    trajectory: Annotated[Path | None, typer.Option(
        "--trajectory", help="A sequence whose ground-truth trajectory to draw (mapped with traj_to_map.yaml).")
    ] = None,
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="PNG path (default FOLDER_floorplan.png beside FOLDER).")] = None,
) -> None:
    """The occupancy map with room outlines (by category, named by place), doorway boxes and a trajectory."""
    from vtslam_cli.stages.plot import floorplan_view
    from vtslam_cli.viz.simulate import save_floorplan_figure

    view = floorplan_view(folder, trajectory)
    path = out or folder.parent / f"{folder.name}_floorplan.png"
    title = f"{folder.name}" + (f" · {trajectory.name}" if trajectory is not None else "")
    save_floorplan_figure(view.floorplan, path, place_names=view.place_names, trajectory_xy_map=view.trajectory_xy_map,
                          title=title)
    console.print(f"wrote {path}")

