"""``vtslam build-graph``, ``explain``, ``export``, ``plot map`` and ``evaluate map``."""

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
    RunDir,
    app,
    console,
    evaluate_app,
    flag_overrides,
    lazy_progress_bar,
    plot_app,
    print_json,
    resolve_config,
)
from vtslam_cli.core.mapping.graph import Decision, PoseFrame

PosesOption = Annotated[
    str | None,
    typer.Option("--poses", help="Pose source: odometry (default when the recording has it) or gt (the thesis's "
                                 "setting); sets graph.poses."),
]
FloorplanOption = Annotated[
    Path | None,
    typer.Option("--floorplan", help="Floor-plan folder (map.png + map.yaml …); default: the dataset's own."),
]


def _fmt(value: float | None, digits: int = 3, unit: str = "") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    return f"{value:.{digits}f}{unit}"


@app.command("build-graph")
def build_graph_command(
    run_dir: RunDir,
    poses: PosesOption = None,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    overwrite: Overwrite = False,
    as_json: JsonFlag = False,
) -> None:
    """Turn segments into the topological map: loop closures from odometry and appearance, a GTSAM pose graph,
    rewiring. Writes nodes, edges, node descriptors, the decision log and the per-frame trajectory."""
    from vtslam_cli.core.mapping.graph_build import GraphConfig
    from vtslam_cli.io.config import stage_config
    from vtslam_cli.stages import build_graph as stage

    extra = flag_overrides("graph", poses=poses)
    conf = stage_config(resolve_config(config, [*(overrides or []), *extra]), GraphConfig)
    with lazy_progress_bar("build-graph", enabled=not as_json) as progress:
        result = stage.run(conf, run_dir, overwrite=overwrite, progress=progress)
    if as_json:
        print_json({"run": str(run_dir), "pose_frame": result.pose_frame.value, "segments": result.segments,
                    "nodes": result.nodes, "edges": result.edges, "loop_closures": result.loop_closures,
                    "skipped": result.skipped})
        return
    table = Table(title=f"build-graph {run_dir}" + (" (up to date)" if result.skipped else ""))
    for column in ("poses", "segments", "nodes", "edges", "loop closures"):
        table.add_column(column, justify="right")
    table.add_row(result.pose_frame.value, str(result.segments), str(result.nodes), str(result.edges),
                  str(result.loop_closures))
    console.print(table)


@app.command("explain")
def explain_command(
    run_dir: RunDir,
    node: Annotated[int, typer.Option("--node", "-n", help="Node id to explain.")],
    as_json: JsonFlag = False,
) -> None:
    """Why a place did or did not close a loop: its segments' decisions with their numbers, and the later places
    that had it as a candidate but went elsewhere."""
    from vtslam_cli.stages.explain import explain

    why = explain(run_dir, node)
    graph = why.graph
    row = graph.index_of(node)

    def decision_dict(d: Decision) -> dict[str, object]:
        return {**dataclasses.asdict(d), "kind": d.kind.value}

    if as_json:
        print_json({
            "node": node, "x": float(graph.pose[row, 0]), "y": float(graph.pose[row, 1]),
            "theta": float(graph.pose[row, 2]), "room": graph.room[row], "segments": list(graph.segments[row]),
            "keyframes": list(graph.keyframes[row]),
            "neighbours": [{"node": v, "kind": k.value} for v, k in graph.neighbours(node)],
            "decisions": [decision_dict(d) for d in why.own],
            "considered_by": [decision_dict(d) for d in why.considered],
        })
        return
    x, y, theta = graph.pose[row]
    console.print(f"[bold]node {node}[/] at ({x:.2f}, {y:.2f}) m, θ {math.degrees(theta):.0f}° "
                  f"({graph.pose_frame.value} frame); room {graph.room[row] or '?'}; "
                  f"{len(graph.segments[row])} segment(s), {len(graph.keyframes[row])} keyframes")
    links = ", ".join(f"{v} ({k.value})" for v, k in graph.neighbours(node)) or "none"
    console.print(f"linked to: {links}")
    for title, rows in (("decisions of its segments", why.own), ("later places that had it as a candidate",
                                                                  why.considered)):
        if not rows:
            continue
        table = Table(title=title)
        for column in ("segment", "→ node", "kind", "candidates", "best", "Mahal.", "dist", "sim", "margin"):
            table.add_column(column, justify="left" if column in ("kind", "candidates") else "right")
        for d in rows:
            table.add_row(str(d.segment), str(d.node), d.kind.value, ", ".join(map(str, d.candidates[:5])) or "—",
                          str(d.best_candidate) if d.best_candidate >= 0 else "—", _fmt(d.mahalanobis, 2),
                          _fmt(d.distance_m, 2), _fmt(d.visual_similarity), _fmt(d.margin))
        console.print(table)
        for d in rows:
            pair = (f" [matched frames new {d.frame_new} / old {d.frame_old}]"
                    if d.frame_new >= 0 and d.frame_old >= 0 else "")
            console.print(f"  segment {d.segment}: {d.reason}{pair}", highlight=False, markup=False)
    if not why.considered:
        console.print("no later place had this node among its candidates")


@app.command("export")
def export_command(
    run_dir: RunDir,
    fmt: Annotated[str, typer.Option("--format", "-f", help="graphml or json (networkx node-link).")] = "graphml",
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Output file (default RUN/graph.<ext>).")] = None,
) -> None:
    """Export the graph for networkx and other tools (GraphML or node-link JSON)."""
    from vtslam_cli.errors import InputError
    from vtslam_cli.io.graph_export import ExportFormat, export_graph
    from vtslam_cli.io.graph_store import read_graph

    try:
        kind = ExportFormat(fmt.lower())
    except ValueError:
        raise InputError(f"--format must be graphml or json, got {fmt!r}") from None
    graph = read_graph(run_dir)
    path = out or Path(run_dir) / f"graph.{kind.value}"
    export_graph(graph, path, kind)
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
    from vtslam_cli.io.floorplan import recorded_floorplan
    from vtslam_cli.io.graph_store import read_graph, read_trajectory
    from vtslam_cli.io.schemas import TRAJECTORY
    from vtslam_cli.viz.graph import save_map_figure

    graph = read_graph(run_dir)
    labels = None
    if objects:
        from vtslam_cli.stages.query import load_semantic_map

        semantic = load_semantic_map(run_dir)  # refuses labels of another graph
        labels = semantic.labels
    path = out or Path(run_dir) / "map.png"
    if graph.pose_frame is PoseFrame.ALIGNED:  # vtslam align: the recordings before fusion, the fused map after
        from vtslam_cli.stages.align import alignment_view
        from vtslam_cli.viz.align import save_alignment_figure

        view = alignment_view(run_dir, floorplan)
        save_alignment_figure(path, view.fused, view.inputs, shared=view.shared, floorplan=view.floorplan,
                              labels=labels)
        console.print(f"wrote {path}")
        return
    trajectory = read_trajectory(run_dir) if TRAJECTORY.path(run_dir).exists() else None
    plan = recorded_floorplan(run_dir, floorplan)
    save_map_figure(path, graph, trajectory=trajectory, floorplan=plan, labels=labels)
    console.print(f"wrote {path}")


@evaluate_app.command("map")
def evaluate_map_command(
    run_dir: RunDir,
    floorplan: FloorplanOption = None,
    as_json: JsonFlag = False,
) -> None:
    """Rooms covered, purity, doorways, loop-closure P/R/F1 against ground-truth revisits, false merges, node ATE
    (raw vs optimised, SE(2)-aligned), edges through walls and map size."""
    from vtslam_cli.stages.evaluate_map import evaluate

    result = evaluate(run_dir, floorplan)
    payload = result.as_dict()
    if as_json:
        print_json(payload)
        return
    table = Table(title=f"evaluate map {run_dir} ({result.pose_frame} poses)")
    table.add_column("measure")
    table.add_column("value", justify="right")
    rows = [
        ("nodes / edges / segments", f"{result.nodes} / {result.edges} / {result.segments}"),
        ("rooms covered", f"{_fmt(result.rooms_covered)} of {result.rooms_visited}"),
        ("node purity", _fmt(result.node_purity)),
        ("nodes per room instance", _fmt(result.nodes_per_room_instance, 2)),
        ("doorway coverage (1 m)", f"{_fmt(result.doorway_coverage)} of {result.doorways_traversed}"),
        ("loop closures (true)", f"{result.loop_closures} ({result.lc_true_positives}); "
                                 f"{result.revisit_segments} revisiting segments"),
        ("loop-closure precision / recall / F1 (matched frames)",
         f"{_fmt(result.lc_precision)} / {_fmt(result.lc_recall)} / {_fmt(result.lc_f1)}"),
        ("loop-closure precision / recall (segments)",
         f"{_fmt(result.lc_precision_segments)} / {_fmt(result.lc_recall_segments)} "
         f"({result.lc_true_positives_segments} true)"),
        ("matched-frame gt distance median / max",
         f"{_fmt(result.lc_pair_gt_distance_median_m, 2, ' m')} / {_fmt(result.lc_pair_gt_distance_max_m, 2, ' m')}"
         + (f"; {result.loop_closures_unpaired} closures without a pair" if result.loop_closures_unpaired else "")),
        ("same-facing revisiting segments",
         f"{_fmt(result.same_facing_share)} ({result.revisit_segments_same_facing} of {result.revisit_segments})"),
        ("false-merge rate", _fmt(result.false_merge_rate)),
        ("node ATE raw → optimised (SE(2)-aligned)", f"{_fmt(result.ate_raw_m, 2, ' m')} → "
                                                     f"{_fmt(result.ate_opt_m, 2, ' m')}"),
        ("edges through walls", _fmt(result.edges_through_walls)),
        ("map size", f"{result.map_bytes / 1024:.1f} KiB"),
    ]
    for name, value in rows:
        table.add_row(name, value)
    console.print(table)
