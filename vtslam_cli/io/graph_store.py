"""A graph in a run folder: ``nodes.parquet``, ``edges.parquet``, ``node_descriptors.npz`` (+ decisions, trajectory).

``nodes.parquet`` is written first; every other graph artefact lists the checksum of that nodes
table among its inputs (as ``nodes``), so a reader refuses an edge list or a descriptor file left
over from another build. ``edges.parquet`` (schema 2) holds each edge's driven path (``path_x``,
``path_y``: a polyline u → v in the pose frame); an edge table of schema 1 (an older vtslam) is read
with straight edges. The pose frame (``odometry``, ``gt`` or ``aligned``) is in every manifest's
``extra.pose_frame``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from vtslam_cli.core.mapping.graph import Decision, DecisionKind, EdgeKind, Graph, PoseFrame, Trajectory
from vtslam_cli.errors import ArtefactError
from vtslam_cli.io.artefacts import (
    Manifest,
    check_lineage,
    is_fresh,
    read_arrays,
    read_manifest,
    read_table,
    write_arrays,
    write_table,
)
from vtslam_cli.io.schemas import DECISIONS, EDGES, NODE_DESCRIPTORS, NODES, TRAJECTORY

__all__ = [
    "GraphPaths",
    "decisions_from_table",
    "decisions_to_table",
    "edges_to_table",
    "graph_is_fresh",
    "nodes_to_table",
    "read_decisions",
    "read_graph",
    "read_graph_manifest",
    "read_trajectory",
    "trajectory_to_table",
    "write_graph",
]


@dataclasses.dataclass(frozen=True)
class GraphPaths:
    """Where the graph artefacts went (decisions/trajectory None when not written)."""

    nodes: Path
    edges: Path
    node_descriptors: Path
    decisions: Path | None
    trajectory: Path | None


def nodes_to_table(graph: Graph) -> pa.Table:
    """Columns of ``nodes.parquet`` (see data/README.md)."""
    int_list = pa.list_(pa.int64())
    return pa.table({
        "node": pa.array(graph.node_id, pa.int64()),
        "x": pa.array(graph.pose[:, 0], pa.float64()),
        "y": pa.array(graph.pose[:, 1], pa.float64()),
        "theta": pa.array(graph.pose[:, 2], pa.float64()),
        "cov": pa.array([row.tolist() for row in graph.cov.reshape(-1, 9)], pa.list_(pa.float64())),
        "keyframes": pa.array([list(k) for k in graph.keyframes], int_list),
        "keyframe_images": pa.array([list(k) for k in graph.keyframe_images], pa.list_(pa.string())),
        "segments": pa.array([list(s) for s in graph.segments], int_list),
        "gt_x": pa.array(graph.gt_xy[:, 0], pa.float64()),
        "gt_y": pa.array(graph.gt_xy[:, 1], pa.float64()),
        "room": pa.array(list(graph.room), pa.string()),
        "category": pa.array(list(graph.category), pa.string()),
    })


def edges_to_table(graph: Graph) -> pa.Table:
    """Columns of ``edges.parquet``: u, v, kind, length_m, path_x, path_y (the driven path; empty: straight)."""
    floats = pa.list_(pa.float64())
    return pa.table({
        "u": pa.array(graph.edge_u, pa.int64()),
        "v": pa.array(graph.edge_v, pa.int64()),
        "kind": pa.array([k.value for k in graph.edge_kind], pa.string()),
        "length_m": pa.array(graph.edge_length_m, pa.float64()),
        "path_x": pa.array([p[:, 0] for p in graph.edge_path], floats),
        "path_y": pa.array([p[:, 1] for p in graph.edge_path], floats),
    })


def _edge_paths(edges: pa.Table) -> tuple[np.ndarray, ...]:
    """The driven paths of an edge table ((P, 2) each; none in a schema-1 table)."""
    if "path_x" not in edges.column_names:
        return ()
    xs, ys = edges.column("path_x").to_pylist(), edges.column("path_y").to_pylist()
    return tuple(np.column_stack([np.asarray(x or [], float), np.asarray(y or [], float)]).reshape(-1, 2)
                 for x, y in zip(xs, ys, strict=True))


def decisions_to_table(decisions: list[Decision]) -> pa.Table:
    """Columns of ``decisions.parquet``, one row per segment."""
    floats = pa.list_(pa.float64())
    return pa.table({
        "segment": pa.array([d.segment for d in decisions], pa.int64()),
        "node": pa.array([d.node for d in decisions], pa.int64()),
        "candidates": pa.array([list(d.candidates) for d in decisions], pa.list_(pa.int64())),
        "best_candidate": pa.array([d.best_candidate for d in decisions], pa.int64()),
        "mahalanobis": pa.array([d.mahalanobis for d in decisions], pa.float64()),
        "visual_similarity": pa.array([d.visual_similarity for d in decisions], pa.float64()),
        "margin": pa.array([d.margin for d in decisions], pa.float64()),
        "accepted": pa.array([d.accepted for d in decisions], pa.bool_()),
        "kind": pa.array([d.kind.value for d in decisions], pa.string()),
        "reason": pa.array([d.reason for d in decisions], pa.string()),
        "distance_m": pa.array([d.distance_m for d in decisions], pa.float64()),
        "candidate_mahalanobis": pa.array([list(d.candidate_mahalanobis) for d in decisions], floats),
        "candidate_similarity": pa.array([list(d.candidate_similarity) for d in decisions], floats),
        "candidate_score": pa.array([list(d.candidate_score) for d in decisions], floats),
        "frame_new": pa.array([d.frame_new if d.frame_new >= 0 else None for d in decisions], pa.int64()),
        "frame_old": pa.array([d.frame_old if d.frame_old >= 0 else None for d in decisions], pa.int64()),
        **{f"loop_{axis}": pa.array([d.loop_offset[i] for d in decisions], pa.float64())
           for i, axis in enumerate(("x_m", "y_m", "theta_rad"))},
    })


def decisions_from_table(table: pa.Table) -> list[Decision]:
    """Inverse of :func:`decisions_to_table`; a table written before loops were measured from views (no
    ``loop_*`` columns) took every loop's frames from one spot."""
    rows = table.to_pylist()
    offset_keys = ("loop_x_m", "loop_y_m", "loop_theta_rad")
    return [
        Decision(
            segment=int(r["segment"]), node=int(r["node"]), candidates=tuple(int(c) for c in r["candidates"] or ()),
            best_candidate=int(r["best_candidate"]), mahalanobis=float(r["mahalanobis"]),
            visual_similarity=float(r["visual_similarity"]), margin=float(r["margin"]),
            accepted=bool(r["accepted"]), kind=DecisionKind(r["kind"]), reason=str(r["reason"]),
            distance_m=float(r["distance_m"]),
            candidate_mahalanobis=tuple(float(v) for v in r["candidate_mahalanobis"] or ()),
            candidate_similarity=tuple(float(v) for v in r["candidate_similarity"] or ()),
            candidate_score=tuple(float(v) for v in r["candidate_score"] or ()),
            frame_new=-1 if r["frame_new"] is None else int(r["frame_new"]),
            frame_old=-1 if r["frame_old"] is None else int(r["frame_old"]),
            loop_offset=tuple(float(r.get(k) or 0.0) for k in offset_keys),  # type: ignore[arg-type]
        )
        for r in rows
    ]


def trajectory_to_table(trajectory: Trajectory) -> pa.Table:
    """Columns of ``trajectory.parquet``: frame, odom_x/y/theta, opt_x/y/theta, gt_x/y/theta, node."""
    columns: dict[str, pa.Array] = {"frame": pa.array(trajectory.frame, pa.int64())}
    for prefix, poses in (("odom", trajectory.odom), ("opt", trajectory.opt), ("gt", trajectory.gt)):
        for i, axis in enumerate(("x", "y", "theta")):
            columns[f"{prefix}_{axis}"] = pa.array(np.asarray(poses[:, i], dtype=np.float64))
    columns["node"] = pa.array(trajectory.node, pa.int64())
    return pa.table(columns)


def _graph_from_tables(nodes: pa.Table, edges: pa.Table, arrays: Mapping[str, np.ndarray],
                       pose_frame: PoseFrame, sequence: str) -> Graph:
    def col(name: str) -> np.ndarray:
        return nodes.column(name).to_numpy(zero_copy_only=False).astype(np.float64)

    k = nodes.num_rows
    cov = np.asarray(nodes.column("cov").to_pylist(), dtype=np.float64).reshape(k, 3, 3)
    try:
        return Graph(
            node_id=nodes.column("node").to_numpy().astype(np.int64),
            pose=np.column_stack([col("x"), col("y"), col("theta")]).reshape(k, 3),
            cov=cov,
            keyframes=tuple(tuple(v) for v in nodes.column("keyframes").to_pylist()),
            keyframe_images=tuple(tuple(v) for v in nodes.column("keyframe_images").to_pylist()),
            segments=tuple(tuple(v) for v in nodes.column("segments").to_pylist()),
            gt_xy=np.column_stack([col("gt_x"), col("gt_y")]).reshape(k, 2),
            room=tuple(nodes.column("room").to_pylist()),
            category=tuple(nodes.column("category").to_pylist()),
            edge_u=edges.column("u").to_numpy().astype(np.int64),
            edge_v=edges.column("v").to_numpy().astype(np.int64),
            edge_kind=tuple(EdgeKind(k) for k in edges.column("kind").to_pylist()),
            edge_length_m=edges.column("length_m").to_numpy().astype(np.float64),
            descriptors=arrays["descriptors"],
            descriptor_node=arrays["node"],
            descriptor_frame=arrays["frame"],
            pose_frame=pose_frame,
            sequence=sequence,
            edge_path=_edge_paths(edges),
        )
    except (KeyError, ValueError) as exc:
        raise ArtefactError(f"graph artefacts are inconsistent: {exc}") from None


def write_graph(
    out_dir: Path,
    graph: Graph,
    *,
    stage: str,
    config: Mapping[str, Any],
    inputs: Mapping[str, str],
    decisions: list[Decision] | None = None,
    trajectory: Trajectory | None = None,
    extra: Mapping[str, Any] | None = None,
) -> GraphPaths:
    """Write ``graph`` (and optionally its decisions and trajectory) into ``out_dir`` atomically.

    ``config`` and ``inputs`` go into the nodes manifest unchanged (they decide freshness, see
    :func:`graph_is_fresh`); the other artefacts add the nodes checksum to ``inputs``. ``extra``
    (e.g. ``floorplan``) is stored in every manifest next to ``pose_frame`` and ``sequence``.
    """
    out_dir = Path(out_dir)
    common = {"pose_frame": graph.pose_frame.value, "sequence": graph.sequence, **dict(extra or {})}
    nodes_manifest = write_table(
        NODES.path(out_dir), nodes_to_table(graph), artefact=NODES.name, schema_version=NODES.schema_version,
        stage=stage, config=config, inputs=inputs,
        extra={**common, "nodes": graph.num_nodes, "edges": graph.num_edges},
    )
    linked = {**dict(inputs), NODES.name: nodes_manifest.sha256}
    write_table(
        EDGES.path(out_dir), edges_to_table(graph), artefact=EDGES.name, schema_version=EDGES.schema_version,
        stage=stage, config=config, inputs=linked, extra=common,
    )
    write_arrays(
        NODE_DESCRIPTORS.path(out_dir),
        {"descriptors": graph.descriptors, "node": graph.descriptor_node, "frame": graph.descriptor_frame},
        artefact=NODE_DESCRIPTORS.name, schema_version=NODE_DESCRIPTORS.schema_version,
        stage=stage, config=config, inputs=linked, extra=common,
    )
    decisions_path = trajectory_path = None
    if decisions is not None:
        decisions_path = DECISIONS.path(out_dir)
        write_table(decisions_path, decisions_to_table(decisions), artefact=DECISIONS.name,
                    schema_version=DECISIONS.schema_version, stage=stage, config=config, inputs=linked,
                    extra=common)
    if trajectory is not None:
        trajectory_path = TRAJECTORY.path(out_dir)
        write_table(trajectory_path, trajectory_to_table(trajectory), artefact=TRAJECTORY.name,
                    schema_version=TRAJECTORY.schema_version, stage=stage, config=config, inputs=linked,
                    extra=common)
    return GraphPaths(NODES.path(out_dir), EDGES.path(out_dir), NODE_DESCRIPTORS.path(out_dir),
                      decisions_path, trajectory_path)


def read_graph_manifest(run_dir: Path) -> Manifest:
    """The checked manifest of ``RUN/nodes.parquet`` (pose frame, sequence, config of the build)."""
    return read_manifest(NODES.path(run_dir), NODES.name, NODES.schema_version)


def read_graph(run_dir: Path) -> Graph:
    """Read and check the graph of ``run_dir`` (nodes, edges, node descriptors; lineage checked)."""
    run_dir = Path(run_dir)
    nodes, nodes_manifest = read_table(NODES.path(run_dir), NODES.name, NODES.schema_version)
    edges, edges_manifest = _read_edges(run_dir)
    arrays, desc_manifest = read_arrays(
        NODE_DESCRIPTORS.path(run_dir), NODE_DESCRIPTORS.name, NODE_DESCRIPTORS.schema_version
    )
    check_lineage({NODES.name: nodes_manifest, EDGES.name: edges_manifest, NODE_DESCRIPTORS.name: desc_manifest})
    for name in ("descriptors", "node", "frame"):
        if name not in arrays:
            raise ArtefactError(f"{NODE_DESCRIPTORS.path(run_dir)}: has no array {name!r}")
    try:
        pose_frame = PoseFrame(nodes_manifest.extra.get("pose_frame", PoseFrame.ODOMETRY.value))
    except ValueError:
        raise ArtefactError(f"{NODES.path(run_dir)}: unknown pose frame {nodes_manifest.extra.get('pose_frame')!r}")\
            from None
    return _graph_from_tables(nodes, edges, arrays, pose_frame, str(nodes_manifest.extra.get("sequence", "")))


def _read_edges(run_dir: Path) -> tuple[pa.Table, Manifest]:
    """``edges.parquet`` of schema 2, or of schema 1 (no paths: an older vtslam's graph stays readable)."""
    path = EDGES.path(run_dir)
    try:
        version = read_manifest(path, EDGES.name).schema_version
    except ArtefactError:
        version = EDGES.schema_version  # let read_table say what is wrong
    return read_table(path, EDGES.name, 1 if version == 1 else EDGES.schema_version)


def _read_linked_table(path: Path, name: str, version: int, run_dir: Path) -> pa.Table:
    table, manifest = read_table(path, name, version)
    check_lineage({NODES.name: read_graph_manifest(run_dir), name: manifest})
    return table


def read_decisions(run_dir: Path) -> list[Decision]:
    """Read ``RUN/decisions.parquet`` (checked against the run's nodes table)."""
    return decisions_from_table(
        _read_linked_table(DECISIONS.path(run_dir), DECISIONS.name, DECISIONS.schema_version, Path(run_dir))
    )


def read_trajectory(run_dir: Path) -> Trajectory:
    """Read ``RUN/trajectory.parquet`` (checked against the run's nodes table)."""
    table = _read_linked_table(TRAJECTORY.path(run_dir), TRAJECTORY.name, TRAJECTORY.schema_version, Path(run_dir))

    def poses(prefix: str) -> np.ndarray:
        return np.column_stack([
            table.column(f"{prefix}_{a}").to_numpy(zero_copy_only=False).astype(np.float64)
            for a in ("x", "y", "theta")
        ]).reshape(table.num_rows, 3)

    return Trajectory(
        frame=table.column("frame").to_numpy().astype(np.int64),
        odom=poses("odom"), opt=poses("opt"), gt=poses("gt"),
        node=table.column("node").to_numpy().astype(np.int64),
    )


def graph_is_fresh(run_dir: Path, config: Mapping[str, Any], inputs: Mapping[str, str],
                   *, with_decisions: bool = True, with_trajectory: bool = True) -> bool:
    """True when the graph of ``run_dir`` was built from this config and inputs and is complete."""
    run_dir = Path(run_dir)
    if not is_fresh(NODES.path(run_dir), config, inputs, NODES.schema_version):
        return False
    nodes_manifest = read_graph_manifest(run_dir)
    wanted = [EDGES, NODE_DESCRIPTORS]
    if with_decisions:
        wanted.append(DECISIONS)
    if with_trajectory:
        wanted.append(TRAJECTORY)
    for artefact in wanted:
        try:
            manifest = read_manifest(artefact.path(run_dir), artefact.name, artefact.schema_version)
        except ArtefactError:
            return False
        if manifest.inputs.get(NODES.name) != nodes_manifest.sha256 or manifest.config != nodes_manifest.config:
            return False
    return True
