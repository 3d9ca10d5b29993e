"""``vtslam evaluate map``: a run's graph scored against its recording's ground truth (rooms, doorways,
loop closures, ATE, edges through walls) by :func:`vtslam_cli.core.evaluation.graph_eval.evaluate_map`."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from vtslam_cli.core.evaluation.fusion_eval import against_inputs, fused_map_evaluation
from vtslam_cli.core.evaluation.graph_eval import MapEvaluation, evaluate_map, map_node_ate_m
from vtslam_cli.core.evaluation.traversal_eval import frame_recordings
from vtslam_cli.core.frames import Frames
from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.artefacts import Manifest, check_lineage, read_manifest
from vtslam_cli.io.floorplan import recorded_floorplan
from vtslam_cli.io.frames_table import read_frames
from vtslam_cli.io.graph_store import read_decisions, read_graph, read_graph_manifest, read_trajectory
from vtslam_cli.io.schemas import DESCRIPTORS, EDGES, FRAMES, NODE_DESCRIPTORS, NODES, SEGMENTS
from vtslam_cli.io.segments_table import read_segments
from vtslam_cli.io.simulated import REVISITS, read_revisits
from vtslam_cli.stages.build_graph import recording_is_panoramic

__all__ = ["evaluate"]


def evaluate(run_dir: Path, floorplan_dir: Path | None = None) -> MapEvaluation:
    """``vtslam evaluate map``: score the graph of ``run_dir`` against its recording's ground truth.

    The floor plan is ``floorplan_dir`` when given, else the one the frames stage found.
    """
    run_dir = Path(run_dir)
    graph = read_graph(run_dir)
    decisions = read_decisions(run_dir)
    trajectory = read_trajectory(run_dir)
    frames, frames_manifest = read_frames(run_dir)
    segments, segments_manifest = read_segments(run_dir)
    # a map built from segments or frames that have since been recomputed would be scored against the wrong ones
    graph_manifest = read_graph_manifest(run_dir)
    check_lineage({NODES.name: graph_manifest, SEGMENTS.name: segments_manifest, FRAMES.name: frames_manifest})
    if len(frames) != len(trajectory.frame):
        raise ArtefactError(f"{run_dir}: trajectory has {len(trajectory.frame)} frames, frames table {len(frames)}")
    floorplan = recorded_floorplan(run_dir, floorplan_dir)
    map_bytes = sum(p.stat().st_size for p in (NODES.path(run_dir), EDGES.path(run_dir),
                                                NODE_DESCRIPTORS.path(run_dir)))
    camera = _camera(run_dir, frames_manifest)
    offsets = graph_manifest.extra.get("frame_offsets")
    result = evaluate_map(graph, decisions, trajectory, segments.start, segments.end, segments.representative,
                          frames.room, in_doorway=frames.in_doorway, floorplan=floorplan, map_bytes=map_bytes,
                          frame_revisits=_simulated_revisits(frames_manifest, frames),
                          camera=camera, odometry=_odometry(frames_manifest),
                          recording=frame_recordings(offsets, trajectory.frame))
    fusion = fused_map_evaluation(offsets, graph, decisions, trajectory, segments.start, segments.end, frames.room,
                                  camera)
    if fusion is None:
        return result
    fusion = against_inputs(fusion, result.ate_opt_m, *_inputs_node_ate(graph_manifest))
    return dataclasses.replace(result, fusion=fusion.as_dict())


def _inputs_node_ate(manifest: Manifest) -> tuple[list[int], list[float | None]]:
    """Node count and own node ATE of each map a fused folder was aligned from (its manifest's inputs). An
    input whose folder is gone or whose nodes changed since alignment (checksum) has no ATE: another map than
    the one fused."""
    nodes: list[int] = []
    ate: list[float | None] = []
    for k, summary in enumerate(manifest.extra.get("inputs", [])):
        nodes.append(int(summary.get("nodes", 0)))
        if not summary.get("run_dir"):
            ate.append(None)
            continue
        source = Path(str(summary["run_dir"]))
        try:
            same = read_graph_manifest(source).sha256 == manifest.inputs.get(f"{NODES.name}[{k}]")
            ate.append(map_node_ate_m(read_graph(source)) if same else None)
        except (InputError, OSError):
            ate.append(None)
    return nodes, ate


def _camera(run_dir: Path, frames_manifest: Manifest) -> str:
    """``panoramic`` or ``forward``: which revisits the camera's loop-closure recall is judged over."""
    path = DESCRIPTORS.path(run_dir)
    if not path.is_file():
        return "forward"
    return "panoramic" if recording_is_panoramic(frames_manifest, read_manifest(path)) else "forward"


def _odometry(frames_manifest: Manifest) -> str | None:
    """The recording's simulated odometry (``realistic seed 17``), as the frames stage recorded it."""
    odometry = frames_manifest.extra.get("odometry")
    return f"{odometry['noise']} seed {odometry['seed']}" if isinstance(odometry, dict) else None


def _simulated_revisits(frames_manifest: Manifest, frames: Frames) -> list[np.ndarray] | None:
    """The simulator's ``groundtruth/revisits.parquet``, re-indexed to the frames table; None without one."""
    root = frames_manifest.extra.get("dataset_root")
    if not root or not (Path(root) / REVISITS).is_file():
        return None
    names, lists = read_revisits(root)
    index = {name: i for i, name in enumerate(frames.image_name)}
    if any(name not in index for name in names):
        return None  # another recording's ground truth
    to_frame = np.array([index[name] for name in names], dtype=np.int64)
    out = [np.zeros(0, np.int64)] * len(frames)
    for row, earlier in enumerate(lists):
        out[to_frame[row]] = to_frame[earlier]
    return out
