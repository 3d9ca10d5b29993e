"""``vtslam build-graph``, ``explain``, ``export``, ``plot map`` and ``evaluate map``."""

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
    flag_overrides,
    lazy_progress_bar,
    plot_app,
    resolve_config,
)
from vtslam_cli.cli.output import emit

PosesOption = Annotated[
    str | None,
    typer.Option("--poses", help="Pose source: odometry (default when the recording has it) or gt (the thesis's "
                                 "setting); sets graph.poses."),
]
FloorplanOption = Annotated[
    Path | None,
    typer.Option("--floorplan", help="Floor-plan folder (map.png + map.yaml …); default: the dataset's own."),
]


@app.command("build-graph")
def build_graph_command(
    run_dir: RunOrDataset,
    out: RunOut = None,
    image_topic: ImageTopic = None,
    odom_topic: OdomTopic = None,
    poses: PosesOption = None,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    overwrite: Overwrite = False,
    as_json: JsonFlag = False,
) -> None:
    """Turn segments into the topological map: loop closures from odometry and appearance, a GTSAM pose graph,
    rewiring. Writes nodes, edges, node descriptors, the decision log and the per-frame trajectory."""
    from vtslam_cli.core.mapping.graph_build import GraphConfig
    from vtslam_cli.io.bags import BagTopics
    from vtslam_cli.io.config import stage_config
    from vtslam_cli.stages import build_graph as stage
    from vtslam_cli.stages import pipeline

    extra = flag_overrides("graph", poses=poses)
    resolved = resolve_config(config, [*(overrides or []), *extra])
    conf = stage_config(resolved, GraphConfig)
    run_dir = pipeline.prepare_run(resolved, run_dir, out, pipeline.Step.BUILD_GRAPH, overwrite=overwrite,
                                   progress=None if as_json else lazy_progress_bar,
                                   topics=BagTopics(image_topic, odom_topic))
    with lazy_progress_bar("build-graph", enabled=not as_json) as progress:
        result = stage.run(conf, run_dir, overwrite=overwrite, progress=progress)
    emit(result.as_result(run_dir), as_json=as_json, console=console)


@app.command("explain")
def explain_command(
    run_dir: RunDir,
    node: Annotated[int, typer.Option("--node", "-n", help="Node id to explain.")],
    as_json: JsonFlag = False,
) -> None:
    """Why a place did or did not close a loop: its segments' decisions with their numbers, and the later places
    that had it as a candidate but went elsewhere."""
    from vtslam_cli.io.vtmap import map_folder
    from vtslam_cli.stages.explain import explain

    emit(explain(map_folder(run_dir), node).as_result(), as_json=as_json, console=console)


@app.command("export")
def export_command(
    run_dir: RunDir,
    fmt: Annotated[str, typer.Option(
        "--format", "-f", help="graphml, json (networkx node-link), tmap2 (topological_navigation .tmap2.yaml), "
                               "hydra (spark_dsg scene graph) or vtmap (the whole map in one file).")] = "graphml",
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Output file (default RUN/graph.<ext>).")] = None,
) -> None:
    """Export the graph for networkx, ROS topological navigation or Hydra, or pack the map into one .vtmap file."""
    from vtslam_cli.errors import InputError
    from vtslam_cli.io.graph_export import ExportFormat, export_map
    from vtslam_cli.io.vtmap import VTMAP_SUFFIX, beside, map_folder, pack_map

    formats = [f.value for f in ExportFormat] + ["vtmap"]
    if fmt.lower() not in formats:
        raise InputError(f"--format must be one of {', '.join(formats)}, got {fmt!r}")
    folder = map_folder(run_dir)
    if fmt.lower() == "vtmap":
        path = out or Path(run_dir).with_suffix(VTMAP_SUFFIX)
        packed = pack_map(folder, path)
        console.print(f"wrote {path} ({packed.files} artefacts, {packed.bytes / 1024:.1f} KiB)")
        return
    kind = ExportFormat(fmt.lower())
    path = out or beside(run_dir, f"graph{kind.suffix}")
    graph = export_map(folder, path, kind)
    console.print(f"wrote {path} ({graph.num_nodes} nodes, {graph.num_edges} edges, {kind.value})")


@plot_app.command("map")
def plot_map_command(
    run_dir: RunDir,
    floorplan: FloorplanOption = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="PNG path (default RUN/map.png).")] = None,
    objects: Annotated[bool, typer.Option("--objects", help="Annotate each node with its room type and top "
                                                            "objects (needs vtslam label).")] = False,
) -> None:
    """Trajectory (raw odometry and optimised), nodes coloured by room and edges by kind, over the floor plan."""
    from vtslam_cli.io.vtmap import beside, map_folder
    from vtslam_cli.stages.plot import map_view
    from vtslam_cli.viz.graph import save_map_figure

    view = map_view(map_folder(run_dir), floorplan, objects=objects)
    path = out or beside(run_dir, "map.png")
    save_map_figure(path, view.graph, trajectory=view.trajectory, floorplan=view.floorplan, labels=view.labels)
    console.print(f"wrote {path}")


@evaluate_app.command("map")
def evaluate_map_command(
    run_dir: RunDir,
    floorplan: FloorplanOption = None,
    as_json: JsonFlag = False,
) -> None:
    """Rooms covered, purity, doorways, loop-closure P/R/F1 against ground-truth revisits (and the camera's
    recall), false merges, node ATE (raw vs optimised, SE(2)-aligned), nodes inside their own room, edges and
    edge paths through walls, map size."""
    from vtslam_cli.io.vtmap import map_folder
    from vtslam_cli.stages.evaluate_map import evaluate

    emit(evaluate(map_folder(run_dir), floorplan).as_result(str(run_dir)), as_json=as_json, console=console)
