"""``vtslam build-graph``, ``explain``, ``export``, ``plot map`` and ``evaluate map``."""

from __future__ import annotations

import dataclasses
import math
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
from vtslam_cli.cli.output import Result, Section, emit, fmt
from vtslam_cli.core.mapping.graph import Decision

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
    columns = ("poses", "segments", "nodes", "edges", "loop closures")
    row = (result.pose_frame.value, str(result.segments), str(result.nodes), str(result.edges),
           str(result.loop_closures))
    emit(Result(
        {"run": str(run_dir), "pose_frame": result.pose_frame.value, "segments": result.segments,
         "nodes": result.nodes, "edges": result.edges, "loop_closures": result.loop_closures,
         "skipped": result.skipped},
        (Section(f"build-graph {run_dir}" + (" (up to date)" if result.skipped else ""), columns, (row,),
                 right=columns),),
    ), as_json=as_json, console=console)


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

    why = explain(map_folder(run_dir), node)
    graph = why.graph
    row = graph.index_of(node)

    def decision_dict(d: Decision) -> dict[str, object]:
        return {**dataclasses.asdict(d), "kind": d.kind.value}

    x, y, theta = graph.pose[row]
    links = ", ".join(f"{v} ({k.value})" for v, k in graph.neighbours(node)) or "none"
    columns = ("segment", "→ node", "kind", "candidates", "best", "Mahal.", "dist", "sim", "margin")
    sections = tuple(
        Section(title, columns, tuple(_decision_row(d) for d in rows),
                right=tuple(c for c in columns if c not in ("kind", "candidates")),
                notes=tuple(_decision_note(d) for d in rows))
        for title, rows in (("decisions of its segments", why.own),
                            ("later places that had it as a candidate", why.considered)) if rows)
    emit(Result(
        {
            "node": node, "x": float(graph.pose[row, 0]), "y": float(graph.pose[row, 1]),
            "theta": float(graph.pose[row, 2]), "room": graph.room[row], "segments": list(graph.segments[row]),
            "keyframes": list(graph.keyframes[row]),
            "neighbours": [{"node": v, "kind": k.value} for v, k in graph.neighbours(node)],
            "decisions": [decision_dict(d) for d in why.own],
            "considered_by": [decision_dict(d) for d in why.considered],
        },
        sections,
        lead=(f"node {node} at ({x:.2f}, {y:.2f}) m, θ {math.degrees(theta):.0f}° ({graph.pose_frame.value} "
              f"frame); room {graph.room[row] or '?'}; {len(graph.segments[row])} segment(s), "
              f"{len(graph.keyframes[row])} keyframes", f"linked to: {links}"),
        lines=() if why.considered else ("no later place had this node among its candidates",),
    ), as_json=as_json, console=console)


def _decision_row(d: Decision) -> tuple[str, ...]:
    """A decision's cells in ``vtslam explain``'s tables."""
    return (str(d.segment), str(d.node), d.kind.value, ", ".join(map(str, d.candidates[:5])) or "—",
            str(d.best_candidate) if d.best_candidate >= 0 else "—", fmt(d.mahalanobis, 2), fmt(d.distance_m, 2),
            fmt(d.visual_similarity), fmt(d.margin))


def _decision_note(d: Decision) -> str:
    """A decision's reason, with the frame pair it matched when it has one."""
    pair = f" [matched frames new {d.frame_new} / old {d.frame_old}]" if d.frame_new >= 0 and d.frame_old >= 0 else ""
    return f"  segment {d.segment}: {d.reason}{pair}"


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

    result = evaluate(map_folder(run_dir), floorplan)
    rows = [
        ("nodes / edges / segments", f"{result.nodes} / {result.edges} / {result.segments}"),
        ("rooms covered", f"{fmt(result.rooms_covered)} of {result.rooms_visited}"),
        ("node purity", fmt(result.node_purity)),
        ("nodes per room instance", fmt(result.nodes_per_room_instance, 2)),
        ("doorway coverage (1 m)", f"{fmt(result.doorway_coverage)} of {result.doorways_traversed}"),
        ("loop closures (true)", f"{result.loop_closures} ({result.lc_true_positives}); "
                                 f"{result.revisit_segments} revisiting segments"),
        ("loop-closure precision / recall / F1 (matched frames)",
         f"{fmt(result.lc_precision)} / {fmt(result.lc_recall)} / {fmt(result.lc_f1)}"),
        ("loop-closure precision / recall (segments)",
         f"{fmt(result.lc_precision_segments)} / {fmt(result.lc_recall_segments)} "
         f"({result.lc_true_positives_segments} true)"),
        ("matched-frame gt distance median / max",
         f"{fmt(result.lc_pair_gt_distance_median_m, 2, ' m')} / {fmt(result.lc_pair_gt_distance_max_m, 2, ' m')}"
         + (f"; {result.loop_closures_unpaired} closures without a pair" if result.loop_closures_unpaired else "")),
        ("same-facing revisiting segments",
         f"{fmt(result.same_facing_share)} ({result.revisit_segments_same_facing} of {result.revisit_segments})"),
        ("false-merge rate", fmt(result.false_merge_rate)),
        ("node ATE raw → optimised (SE(2)-aligned)", f"{fmt(result.ate_raw_m, 2, ' m')} → "
                                                     f"{fmt(result.ate_opt_m, 2, ' m')}"),
        (f"loop-closure recall of the {result.camera} camera", fmt(result.lc_recall_camera)
         + (" (same-facing revisits)" if result.camera == "forward" else "")),
        ("nodes inside their own room (SE(2)-aligned)", fmt(result.nodes_in_own_room)),
        ("edges through walls: straight / driven paths",
         f"{fmt(result.edges_through_walls)} / {fmt(result.edge_paths_through_walls)} "
         f"({result.edges_with_path} of {result.edges} with a path)"),
        ("odometry", result.odometry or "—"),
        ("map size", f"{result.map_bytes / 1024:.1f} KiB"),
    ]
    if result.fusion:  # a fused map (vtslam align): its fusions and edges
        f = result.fusion
        rows += [("fusion precision / recall", f"{fmt(f['fusion_precision'])} ({f['fusion_true']} of {f['fusions']}) "
                  f"/ {fmt(f['fusion_recall'])} ({f['cross_revisits_fused']} of {f['cross_revisits']})"),
                 ("edges with no traversal behind them", str(f["edges_without_traversal"]))]
    title = f"evaluate map {run_dir} ({result.pose_frame} poses)"
    emit(Result(result.as_dict(), (Section(title, ("measure", "value"), tuple(rows), right=("value",)),)),
         as_json=as_json, console=console)
