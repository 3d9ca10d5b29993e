"""Stage ``align``: fuse the graphs of several run folders into one graph artefact.

The output is an ordinary graph (``nodes.parquet``, ``edges.parquet``, ``node_descriptors.npz``)
with ``extra.pose_frame = "aligned"``, so every later stage reads it like a single recording's.
Frame indices are made unique across recordings: recording ``r``'s frame ``f`` becomes
``frame_offsets[r] + f`` in the keyframes and descriptors; ``extra.recordings`` (run folders),
``extra.recording_sequences``, ``extra.frame_offsets`` and ``extra.frame_counts`` undo that. An
aligned graph may itself be an input (incremental alignment): its recordings are carried over.

Ground-truth positions (``gt_x``, ``gt_y``) of a recording are moved into the trajectory frame of
the first one when both have the same floor plan (one map image) but different trajectory-to-map
transforms; recordings with floor plans of their own (COLD's sequences of one lab each come with
one) keep their ground truth, which COLD gives in one frame per lab. ``extra.floorplan`` is the
first recording's floor plan, so that plots and wall checks use the right transform.

When every input has them, the per-frame artefacts are combined too, so that ``vtslam evaluate
map`` and ``vtslam label`` read the fused folder like any run: ``frames.parquet`` (frames renumbered
as above, ground truth in the common frame, each recording's timestamps shifted to start after the
previous one's so the table is one timeline — ``extra.timestamp_shifts_s``; odometry columns stay in
each recording's own frame), ``segments.parquet`` (segment ids offset per recording,
``extra.segment_offsets``), ``trajectory.parquet`` (raw odometry and optimised poses in the aligned
frame; each frame follows its node's correction by the joint optimisation) and
``decisions.parquet`` (every input's decisions on the fused nodes, plus one accepted ``loop``
decision per input node that alignment fused into a place, with the frame pair the fusion ties: the
two nodes' most alike shared views, or the representatives of their first visits where they share none).

Incremental alignment: an input that is itself an aligned map is replaced by the run folders it
was aligned from (``extra.aligned_from``, recursively) when they are all still there and unchanged
(their artefacts' checksums equal those the aligned map's manifest recorded), so ``align F(A, B) C``
is ``align A B C``, exactly. Expanded maps come first, in the order given, each contributing its
sources in their order; the other inputs follow in the order given. When a source is missing or
changed (or with ``expand=False``), the aligned map enters whole, as one input (the fallback):
``extra.incremental`` says which happened, ``extra.expanded_from`` what replaced what, and
:attr:`AlignOutputs.warnings` why a map was not expanded.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from vtslam_cli.core.evaluation.traversal_eval import frame_recordings
from vtslam_cli.core.floorplan import Floorplan
from vtslam_cli.core.geometry import apply_se2, compose, compose_se2, inverse_se2, relative
from vtslam_cli.core.mapping.align import (
    AlignConfig,
    AlignResult,
    MatchViews,
    OdometryChain,
    OptimiseFrom,
    Views,
    align_graphs,
    offset_frames,
    transform_graph,
)
from vtslam_cli.core.mapping.graph import Graph, PoseFrame, Trajectory
from vtslam_cli.core.memory import align_peak_bytes
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.artefacts import Manifest, file_sha256, locks_output, read_manifest, read_table, write_table
from vtslam_cli.io.descriptors import read_descriptors
from vtslam_cli.io.floorplan import read_floorplan, recorded_floorplan, recorded_floorplan_dir
from vtslam_cli.io.frames_table import concat_frames_tables
from vtslam_cli.io.graph_store import (
    GraphPaths,
    graph_is_fresh,
    read_graph,
    read_graph_manifest,
    read_trajectory,
    write_graph,
)
from vtslam_cli.io.resources import check_memory, files_bytes
from vtslam_cli.io.schemas import (
    DECISIONS,
    EDGES,
    FRAMES,
    NODE_DESCRIPTORS,
    NODES,
    SEGMENTS,
    TRAJECTORY,
)
from vtslam_cli.io.segments_table import concat_segments_tables
from vtslam_cli.stages.align_decisions import fusion_decisions
from vtslam_cli.stages.align_inputs import (
    PER_FRAME,
    Expansion,
    Incremental,
    check_input_lineage,
    dataset_root,
    expand_inputs,
    input_checksums,
    input_manifests_of,
    recording_names,
)

__all__ = [
    "AlignOutputs",
    "AlignmentView",
    "Expansion",
    "Incremental",
    "InputSummary",
    "RecordingInfo",
    "alignment_view",
    "expand_inputs",
    "recordings_of",
    "run",
]

STAGE = "align"


@dataclasses.dataclass(frozen=True)
class RecordingInfo:
    """One recording inside a graph: its run folder, sequence, frame offset and frame count."""

    run_dir: str
    sequence: str
    frame_offset: int
    frames: int


@dataclasses.dataclass(frozen=True)
class InputSummary:
    """One input graph and how it was registered onto the first."""

    run_dir: str
    sequence: str
    nodes: int
    edges: int
    transform: tuple[float, float, float]  # (theta_rad, tx_m, ty_m) into the first input's frame
    matches: int
    inliers: int
    rms_m: float | None  # None for the first input and with --assume-same-frame
    estimated: bool


@dataclasses.dataclass(frozen=True)
class AlignOutputs:
    """Where the fused graph went and what it holds."""

    paths: GraphPaths
    per_frame: tuple[Path, ...]  # the combined frames/segments/decisions/trajectory written (may be none)
    inputs: tuple[InputSummary, ...]
    recordings: tuple[RecordingInfo, ...]
    nodes: int
    edges: int
    fused_nodes: int
    merged_input_nodes: int
    rerouted_edges: int
    skipped: bool
    expansions: tuple[Expansion, ...] = ()  # one per aligned map given as input

    @property
    def warnings(self) -> tuple[str, ...]:
        """One line per aligned map that was not (wholly) expanded, saying why."""
        return tuple(f"{e.map_dir}: {reason}" for e in self.expansions for reason in e.reasons)


def _config_dict(conf: AlignConfig, graph_dirs: Sequence[Path], assume_same_frame: bool) -> dict[str, Any]:
    values = {k: (v.value if hasattr(v, "value") else v) for k, v in dataclasses.asdict(conf).items()}
    return {**values, "assume_same_frame": bool(assume_same_frame), "graphs": [str(p) for p in graph_dirs]}


def _frames_manifest(run_dir: Path) -> Manifest | None:
    try:
        return read_manifest(FRAMES.path(run_dir), FRAMES.name, FRAMES.schema_version)
    except ArtefactError:
        return None


def recordings_of(run_dir: Path, manifest: Manifest, graph: Graph) -> list[RecordingInfo]:
    """The recordings a graph holds: itself, or those an earlier alignment listed."""
    extra = manifest.extra
    if extra.get("pose_frame") == PoseFrame.ALIGNED.value and "recordings" in extra:
        try:
            return [
                RecordingInfo(str(r), str(s), int(o), int(n))
                for r, s, o, n in zip(extra["recordings"], extra["recording_sequences"], extra["frame_offsets"],
                                      extra["frame_counts"], strict=True)
            ]
        except (KeyError, TypeError, ValueError):
            raise ArtefactError(f"{NODES.path(run_dir)}: aligned graph without a consistent recordings list") from None
    frames = _frames_manifest(run_dir)
    used = [f for row in graph.keyframes for f in row] + graph.descriptor_frame.tolist()
    count = int(frames.extra.get("frames", 0)) if frames is not None else 0
    count = max(count, max(used, default=-1) + 1)
    return [RecordingInfo(str(run_dir.resolve()), graph.sequence, 0, count)]


@dataclasses.dataclass(frozen=True)
class _GroundTruthFrame:
    """Which floor plan a recording's ground truth refers to, and its trajectory-to-map transform."""

    map_sha256: str  # checksum of the floor plan's map image: one map, one frame
    traj_to_map: tuple[float, float, float]


def _gt_frame(run_dir: Path, manifest: Manifest) -> _GroundTruthFrame | None:
    """The floor plan of a graph's (first) recording, when it has one with a transform."""
    if manifest.extra.get("pose_frame") == PoseFrame.ALIGNED.value:
        value, sha = manifest.extra.get("gt_traj_to_map"), manifest.extra.get("gt_map_sha256")
        if value is None or sha is None:
            return None
        return _GroundTruthFrame(str(sha), (float(value[0]), float(value[1]), float(value[2])))
    folder = recorded_floorplan_dir(run_dir)
    if folder is None or not (Path(folder) / "traj_to_map.yaml").is_file():
        return None
    image = Path(folder) / "map.png"
    if not image.is_file():
        return None
    theta, tx, ty = read_floorplan(folder).traj_to_map
    return _GroundTruthFrame(file_sha256(image), (float(theta), float(tx), float(ty)))


def _summaries(dirs: Sequence[Path], graphs: Sequence[Graph], result: AlignResult) -> tuple[InputSummary, ...]:
    return tuple(
        InputSummary(str(d), g.sequence, g.num_nodes, g.num_edges,
                     (float(r.transform[0]), float(r.transform[1]), float(r.transform[2])),
                     r.matches, r.inliers, r.rms_m if r.estimated else None, r.estimated)
        for d, g, r in zip(dirs, graphs, result.registrations, strict=True)
    )


def _outputs_from_manifest(out_dir: Path, manifest: Manifest, paths: GraphPaths,
                           per_frame: tuple[Path, ...]) -> AlignOutputs:
    extra = manifest.extra
    inputs = tuple(InputSummary(**{**i, "transform": tuple(i["transform"])}) for i in extra["inputs"])
    recordings = tuple(
        RecordingInfo(str(r), str(s), int(o), int(n))
        for r, s, o, n in zip(extra["recordings"], extra["recording_sequences"], extra["frame_offsets"],
                              extra["frame_counts"], strict=True)
    )
    expansions = tuple(
        Expansion(str(e["map_dir"]), Incremental(e["mode"]), tuple(e["sources"]), tuple(e["reasons"]))
        for e in extra.get("expanded_from", [])
    )
    return AlignOutputs(paths, per_frame, inputs, recordings, int(extra["nodes"]), int(extra["edges"]),
                        int(extra["fused_nodes"]), int(extra["merged_input_nodes"]), int(extra["rerouted_edges"]),
                        skipped=True, expansions=expansions)


def _absolute_images(graph: Graph, frames: pa.Table | None) -> Graph:
    """Keyframe image names resolved to absolute paths through the recording's frames table."""
    if frames is None:
        return graph
    paths = frames.column("image_path").to_pylist()
    out = []
    for row_frames, row_images in zip(graph.keyframes, graph.keyframe_images, strict=True):
        if len(row_images) != len(row_frames):
            out.append(row_images)
            continue
        out.append(tuple(
            paths[f] if 0 <= f < len(paths) and paths[f] and not Path(image).is_absolute() else image
            for f, image in zip(row_frames, row_images, strict=True)
        ))
    return dataclasses.replace(graph, keyframe_images=tuple(out))


@dataclasses.dataclass(frozen=True)
class _Input:
    """One input folder with what the fusion needs from it."""

    run_dir: Path
    manifest: Manifest
    graph: Graph
    recordings: list[RecordingInfo]
    frame_offset: int
    segment_offset: int
    segments: int  # segment ids this input uses (max + 1)
    gt_transform: np.ndarray | None  # into the first input's ground-truth frame


def _segment_count(graph: Graph, segments: pa.Table | None, manifest: Manifest) -> int:
    if manifest.extra.get("pose_frame") == PoseFrame.ALIGNED.value and "segment_count" in manifest.extra:
        return int(manifest.extra["segment_count"])
    used = [s for row in graph.segments for s in row]
    if segments is not None and segments.num_rows:
        used.append(int(np.max(segments.column("segment").to_numpy())))
    return max(used, default=-1) + 1


def _read_optional(run_dir: Path, spec: Any) -> pa.Table | None:
    try:
        return read_table(spec.path(run_dir), spec.name, spec.schema_version)[0]
    except ArtefactError:
        return None


def _keyframe_pose(item: _Input, traj: Trajectory) -> np.ndarray:
    """The camera pose at each descriptor row (M, 3): the input's optimised trajectory, else its node's pose."""
    row_of = {int(f): r for r, f in enumerate(traj.frame)}
    graph = item.graph
    out = graph.pose[graph.rows_of(graph.descriptor_node)].copy()
    for i, f in enumerate(graph.descriptor_frame.tolist()):
        r = row_of.get(int(f))
        if r is not None and np.all(np.isfinite(traj.opt[r])):
            out[i] = traj.opt[r]
    return out


def _views(item: _Input, traj: Trajectory, segments: pa.Table) -> Views | None:
    """Every frame of a single recording's segments with its descriptor, node and estimated camera pose.

    None for an aligned input (its recordings' frames are not kept together) or a folder without
    ``descriptors.npz``; frames of segments no node holds are left out.
    """
    if len(item.recordings) != 1:
        return None
    try:
        frames = read_descriptors(item.run_dir)
    except ArtefactError:
        return None
    row_of = {int(f): r for r, f in enumerate(traj.frame)}
    node_of = {int(s): int(n) for n, segs in zip(item.graph.node_id.tolist(), item.graph.segments, strict=True)
               for s in segs}
    seg_ids = segments.column("segment").to_numpy().astype(np.int64)
    starts = segments.column("start").to_numpy().astype(np.int64)
    ends = segments.column("end").to_numpy().astype(np.int64)
    order = np.argsort(starts)
    seg_ids, starts, ends = seg_ids[order], starts[order], ends[order]
    at = np.searchsorted(starts, frames.frame, side="right") - 1
    keep, node, pose, frame = [], [], [], []
    for i, (f, s) in enumerate(zip(frames.frame.tolist(), at.tolist(), strict=True)):
        r = row_of.get(int(f))
        if s < 0 or f > ends[s] or r is None or int(seg_ids[s]) not in node_of or not np.isfinite(traj.opt[r]).all():
            continue
        keep.append(i)
        node.append(node_of[int(seg_ids[s])])
        pose.append(traj.opt[r])
        frame.append(int(f) + item.frame_offset)
    if not keep:
        return None
    return Views(frames.descriptors[np.array(keep)], np.array(node, dtype=np.int64), np.array(pose).reshape(-1, 3),
                 np.array(frame, dtype=np.int64))


def _descriptor_groups(item: _Input) -> np.ndarray | None:
    """The recording (index within the input) of each descriptor row (M,), for inputs of several recordings."""
    if len(item.recordings) < 2:
        return None
    start = np.array([r.frame_offset for r in item.recordings], dtype=np.int64)  # the input's own numbering
    return np.searchsorted(start, item.graph.descriptor_frame, side="right").astype(np.int64) - 1


def _chain(item: _Input, traj: Trajectory, segments: pa.Table) -> OdometryChain | None:
    """The input's visits (segments) in time order with raw odometry and its estimate at each representative."""
    row_of = {int(f): r for r, f in enumerate(traj.frame)}
    rep = dict(zip(segments.column("segment").to_pylist(), segments.column("representative").to_pylist(),
                   strict=True))
    visits = sorted((int(seg), int(node)) for node, segs in zip(item.graph.node_id.tolist(), item.graph.segments,
                                                                strict=True) for seg in segs)
    # item.recordings carry the input's own frame numbering, as its segments table does.
    local_start = np.array([r.frame_offset for r in item.recordings], dtype=np.int64)
    node, odom, pose, start = [], [], [], []
    last_recording = -1
    for seg, node_id in visits:
        frame = rep.get(seg)
        row = row_of.get(int(frame)) if frame is not None else None
        if row is None or not (np.isfinite(traj.odom[row]).all() and np.isfinite(traj.opt[row]).all()):
            continue
        recording = int(np.searchsorted(local_start, int(frame), side="right")) - 1
        node.append(node_id)
        odom.append(traj.odom[row])
        pose.append(traj.opt[row])
        start.append(recording != last_recording)
        last_recording = recording
    if not node:
        return None
    return OdometryChain(np.array(node), np.array(odom), np.array(pose), np.array(start))


def _fused_id_maps(inputs: list[_Input], result: AlignResult) -> list[dict[int, int]]:
    """Per input: input node id → fused node id."""
    maps: list[dict[int, int]] = [{} for _ in inputs]
    for row, group in enumerate(result.members):
        for k, node in group:
            maps[k][node] = int(result.graph.node_id[row])
    return maps


def _trajectory(inputs: list[_Input], trajectories: Sequence[Trajectory], result: AlignResult,
                fused_of: list[dict[int, int]]) -> Trajectory:
    """Each input's trajectory in the aligned frame, every frame moved with its node's correction."""
    frame, odom, opt, gt, node = [], [], [], [], []
    for k, (item, traj) in enumerate(zip(inputs, trajectories, strict=True)):
        transform = result.registrations[k].transform
        registered = result.registered[k]
        rows = {int(n): r for r, n in enumerate(registered.node_id)}
        opt_reg = apply_se2(transform, traj.opt) if len(traj.frame) else traj.opt.copy()
        node_rows = np.array([rows.get(int(n), -1) for n in traj.node], dtype=np.int64)
        valid = np.flatnonzero(node_rows >= 0)
        if len(valid):
            # Frames without a node follow the nearest frame that has one.
            nearest = valid[np.clip(np.searchsorted(valid, np.arange(len(node_rows))), 0, len(valid) - 1)]
            use = np.where(node_rows >= 0, node_rows, node_rows[nearest])
            local = relative(registered.pose[use], opt_reg)
            opt_aligned = compose(result.optimised[k][use], local)
        else:
            opt_aligned = opt_reg
        frame.append(traj.frame + item.frame_offset)
        odom.append(apply_se2(transform, traj.odom) if len(traj.frame) else traj.odom)
        opt.append(opt_aligned)
        gt_k = traj.gt if item.gt_transform is None or not len(traj.frame) else apply_se2(item.gt_transform, traj.gt)
        gt.append(gt_k)
        node.append(np.array([fused_of[k].get(int(n), -1) for n in traj.node], dtype=np.int64))
    return Trajectory(np.concatenate(frame), np.concatenate(odom).reshape(-1, 3), np.concatenate(opt).reshape(-1, 3),
                      np.concatenate(gt).reshape(-1, 3), np.concatenate(node))


def _checked_inputs(graph_dirs: Sequence[Path], out_dir: Path, expand: bool
                    ) -> tuple[list[Path], tuple[Expansion, ...]]:
    """The input folders, resolved and expanded; refuses fewer than two, repeats, and ``out_dir`` among them."""
    dirs = [Path(d).resolve() for d in graph_dirs]
    if len(dirs) < 2:
        raise InputError(f"align needs at least two graphs, got {len(dirs)}")
    if len(set(dirs)) != len(dirs):
        raise InputError("the same graph was given twice: " + ", ".join(sorted({str(d) for d in dirs
                                                                                if dirs.count(d) > 1})))
    if out_dir.resolve() in dirs:
        raise InputError(f"output folder {out_dir} is one of the inputs; choose another -o")
    for d in dirs:
        if not d.is_dir():
            raise InputError(f"{d}: not a run folder")
    dirs, expansions = expand_inputs(dirs, expand)
    repeated = sorted({str(d) for d in dirs if dirs.count(d) > 1})
    if repeated:
        raise InputError(f"recording {repeated[0]} is in more than one input graph")
    if out_dir.resolve() in dirs:
        raise InputError(f"output folder {out_dir} is a source of an input map; choose another -o")
    return dirs, expansions


def _items(dirs: Sequence[Path], manifests: Sequence[Manifest], graphs: Sequence[Graph],
           frames_tables: Sequence[pa.Table | None], segments_tables: Sequence[pa.Table | None],
           gt_frames: Sequence[_GroundTruthFrame | None]) -> tuple[list[_Input], list[RecordingInfo]]:
    """Every input with its recordings, its frame and segment offsets in the fused numbering, and the transform
    of its ground truth into the first input's (when both lie on one floor plan)."""
    items: list[_Input] = []
    recordings: list[RecordingInfo] = []
    frame_offset = segment_offset = 0
    for k, (d, m, g) in enumerate(zip(dirs, manifests, graphs, strict=True)):
        own = recordings_of(d, m, g)
        clash = {r.run_dir for r in own} & {r.run_dir for r in recordings}
        if clash:
            raise InputError(f"recording {sorted(clash)[0]} is in more than one input graph")
        recordings.extend(RecordingInfo(r.run_dir, r.sequence, frame_offset + r.frame_offset, r.frames) for r in own)
        gt_transform = None
        ref, own_frame = gt_frames[0], gt_frames[k]
        if k > 0 and ref is not None and own_frame is not None and ref.map_sha256 == own_frame.map_sha256:
            gt_transform = compose_se2(inverse_se2(np.asarray(ref.traj_to_map)), np.asarray(own_frame.traj_to_map))
        n_segments = _segment_count(g, segments_tables[k], m)
        items.append(_Input(d, m, _absolute_images(g, frames_tables[k]), own, frame_offset, segment_offset,
                            n_segments, gt_transform))
        frame_offset += sum(r.frames for r in own)
        segment_offset += n_segments
    return items, recordings


def _fuse(items: Sequence[_Input], trajectories: Sequence[Trajectory] | None,
          segments_tables: Sequence[pa.Table | None], conf: AlignConfig, assume_same_frame: bool,
          progress: ProgressFn) -> AlignResult:
    """:func:`align_graphs` on the inputs moved into the fused numbering (and ground-truth frame), with their
    keyframe poses, odometry chains and views where the inputs carry ``trajectories``."""
    shifted = []
    for item in items:
        moved = offset_frames(item.graph, item.frame_offset, item.segment_offset)
        if item.gt_transform is not None:
            moved = dataclasses.replace(moved, gt_xy=apply_se2(item.gt_transform, moved.gt_xy))
        shifted.append(moved)
    groups = [_descriptor_groups(item) for item in items]
    keyframe_pose: list[np.ndarray | None] | None = None
    chains: list[OdometryChain | None] | None = None
    views: list[Views | None] | None = None
    if trajectories is not None:
        keyframe_pose = [_keyframe_pose(item, traj) for item, traj in zip(items, trajectories, strict=True)]
        if conf.optimise_from is OptimiseFrom.ODOMETRY:
            chains = [_chain(item, traj, table) if table is not None else None
                      for item, traj, table in zip(items, trajectories, segments_tables, strict=True)]
        if conf.match_views is MatchViews.FRAMES:
            views = [_views(item, traj, table) if table is not None else None
                     for item, traj, table in zip(items, trajectories, segments_tables, strict=True)]
    return align_graphs(shifted, conf, assume_same_frame=assume_same_frame, keyframe_pose=keyframe_pose,
                        chains=chains, descriptor_groups=groups, views=views, progress=progress)


def _manifest_extra(dirs: Sequence[Path], manifests: Sequence[Manifest], items: Sequence[_Input],
                    recordings: Sequence[RecordingInfo], summaries: Sequence[InputSummary], result: AlignResult,
                    expansions: Sequence[Expansion], assume_same_frame: bool, gt_frame: _GroundTruthFrame | None
                    ) -> dict[str, Any]:
    """What the fused graph's manifest records: the recordings and their offsets, the inputs, the fusion."""
    extra: dict[str, Any] = {
        "recordings": [r.run_dir for r in recordings],
        "recording_sequences": [r.sequence for r in recordings],
        "frame_offsets": [r.frame_offset for r in recordings],
        "frame_counts": [r.frames for r in recordings],
        "segment_offsets": [item.segment_offset for item in items],
        "segment_count": items[-1].segment_offset + items[-1].segments,
        "aligned_from": [str(d) for d in dirs],
        "inputs": [dataclasses.asdict(s) for s in summaries],
        "floorplan": recorded_floorplan_dir(dirs[0]),
        "gt_traj_to_map": None if gt_frame is None else list(gt_frame.traj_to_map),
        "gt_map_sha256": None if gt_frame is None else gt_frame.map_sha256,
        "assume_same_frame": bool(assume_same_frame),
        "fused_nodes": result.fused_nodes,
        "merged_input_nodes": result.merged_input_nodes,
        "rerouted_edges": result.rerouted_edges,
        "undone_fusions": [dataclasses.asdict(u) for u in result.undone],
    }
    if expansions:
        extra["incremental"] = (Incremental.FALLBACK if any(e.mode is Incremental.FALLBACK for e in expansions)
                                else Incremental.EXPANDED).value
        extra["expanded_from"] = [{**dataclasses.asdict(e), "mode": e.mode.value} for e in expansions]
    return extra


@locks_output("out_dir")
def run(
    conf: AlignConfig,
    graph_dirs: Sequence[Path],
    out_dir: Path,
    *,
    assume_same_frame: bool = False,
    expand: bool = True,
    overwrite: bool = False,
    progress: ProgressFn | None = None,
) -> AlignOutputs:
    """Fuse the graphs of ``graph_dirs`` (run folders, two or more) into ``out_dir``.

    An aligned map among the inputs is replaced by its unchanged sources (see :func:`expand_inputs`;
    ``expand=False`` keeps it whole). Skips when ``out_dir`` already holds the fusion of these inputs
    (the expanded ones) under this configuration. Raises :class:`InputError` for fewer than two
    inputs, a repeated recording or an output folder that is also an input (or a source of one), and
    :class:`NoMatchError` when a recording cannot be registered.
    """
    progress = progress or no_progress
    out_dir = Path(out_dir)
    dirs, expansions = _checked_inputs(graph_dirs, out_dir, expand)
    manifests = [read_graph_manifest(d) for d in dirs]
    inputs: dict[str, str] = {}
    present = {spec.name: True for spec in PER_FRAME}
    for i, d in enumerate(dirs):
        input_manifests, missing = input_manifests_of(d)
        check_input_lineage(d, input_manifests)
        inputs.update(input_checksums(input_manifests, i))
        for name in missing:
            present[name] = False
    config = _config_dict(conf, dirs, assume_same_frame)
    if expansions:
        config["expanded_from"] = {e.map_dir: list(e.sources) for e in expansions}
    per_frame_paths = tuple(spec.path(out_dir) for spec in PER_FRAME if present[spec.name])
    if not overwrite and graph_is_fresh(out_dir, config, inputs, with_decisions=present[DECISIONS.name],
                                        with_trajectory=present[TRAJECTORY.name]) and all(
            _read_optional(out_dir, spec) is not None for spec in (FRAMES, SEGMENTS) if present[spec.name]):
        manifest = read_graph_manifest(out_dir)
        paths = GraphPaths(NODES.path(out_dir), EDGES.path(out_dir), NODE_DESCRIPTORS.path(out_dir),
                           DECISIONS.path(out_dir) if present[DECISIONS.name] else None,
                           TRAJECTORY.path(out_dir) if present[TRAJECTORY.name] else None)
        try:
            return _outputs_from_manifest(out_dir, manifest, paths, per_frame_paths)
        except (KeyError, TypeError, ValueError):
            pass  # an output of an older vtslam: recompute

    check_memory(align_peak_bytes([int(m.extra.get("nodes", 0)) for m in manifests], files_bytes(dirs, "*.npz"),
                                  files_bytes(dirs, "*.parquet")), f"vtslam align ({len(dirs)} graphs)",
                 "fuse fewer graphs at a time")
    graphs = [read_graph(d) for d in dirs]
    # Recordings named apart (COLD's sequences all sit in a folder "data"): in the manifest, decisions, figures.
    names = recording_names([g.sequence for g in graphs], [dataset_root(d) for d in dirs])
    graphs = [g if g.sequence == n or "+" in g.sequence else dataclasses.replace(g, sequence=n)
              for g, n in zip(graphs, names, strict=True)]
    encoders = {str(read_manifest(NODE_DESCRIPTORS.path(d)).extra.get("encoder")) for d in dirs} - {"None"}
    if len(encoders) > 1:
        raise InputError(f"the graphs' descriptors come from different encoders ({', '.join(sorted(encoders))}); "
                         "embed every recording with one encoder")
    frames_tables = [_read_optional(d, FRAMES) for d in dirs]
    segments_tables = [_read_optional(d, SEGMENTS) for d in dirs]
    gt_frames = [_gt_frame(d, m) for d, m in zip(dirs, manifests, strict=True)]
    items, recordings = _items(dirs, manifests, graphs, frames_tables, segments_tables, gt_frames)
    # Each input's trajectory, read once for the keyframe poses, chains and views and the fused trajectory.
    trajectories = [read_trajectory(d) for d in dirs] if present[TRAJECTORY.name] else None
    result = _fuse(items, trajectories, segments_tables, conf, assume_same_frame, progress)
    summaries = _summaries(dirs, graphs, result)
    fused_of = _fused_id_maps(items, result)
    extra = _manifest_extra(dirs, manifests, items, recordings, summaries, result, expansions, assume_same_frame,
                            gt_frames[0])
    frames_out = None
    if present[FRAMES.name]:
        frames_out, shifts = concat_frames_tables([t for t in frames_tables if t is not None],
                                                  [item.frame_offset for item in items],
                                                  [item.gt_transform for item in items])
        extra["timestamp_shifts_s"] = shifts
    paths = write_graph(
        out_dir, result.graph, stage=STAGE, config=config, inputs=inputs, extra=extra,
        decisions=fusion_decisions(items, result, fused_of, segments_tables) if present[DECISIONS.name] else None,
        trajectory=_trajectory(items, trajectories, result, fused_of) if trajectories is not None else None,
    )
    linked = {**inputs, NODES.name: read_graph_manifest(out_dir).sha256}
    common = {"pose_frame": result.graph.pose_frame.value, "sequence": result.graph.sequence, **extra}
    if frames_out is not None:
        write_table(FRAMES.path(out_dir), frames_out, artefact=FRAMES.name, schema_version=FRAMES.schema_version,
                    stage=STAGE, config=config, inputs=linked,
                    extra={**common, "frames": frames_out.num_rows, "dataset_root": None})
    if present[SEGMENTS.name]:
        segments_out = concat_segments_tables([t for t in segments_tables if t is not None],
                                              [item.segment_offset for item in items],
                                              [item.frame_offset for item in items])
        write_table(SEGMENTS.path(out_dir), segments_out,
                    artefact=SEGMENTS.name, schema_version=SEGMENTS.schema_version, stage=STAGE, config=config,
                    inputs=linked, extra=common)
    return AlignOutputs(paths, per_frame_paths, summaries, tuple(recordings), result.graph.num_nodes,
                        result.graph.num_edges, result.fused_nodes, result.merged_input_nodes, result.rerouted_edges,
                        skipped=False, expansions=expansions)


@dataclasses.dataclass(frozen=True)
class AlignmentView:
    """What the alignment figure shows: the fused graph, the registered inputs, the shared places."""

    fused: Graph
    inputs: tuple[tuple[str, Graph], ...]  # (label, graph moved into the aligned frame); missing inputs left out
    shared: np.ndarray  # (K,) bool: fused nodes with keyframes of two or more recordings
    floorplan: Floorplan | None


def alignment_view(run_dir: Path, floorplan_dir: Path | None = None) -> AlignmentView:
    """Read an aligned run folder and its inputs for plotting (inputs that moved away are skipped)."""
    run_dir = Path(run_dir)
    manifest = read_graph_manifest(run_dir)
    if manifest.extra.get("pose_frame") != PoseFrame.ALIGNED.value or "aligned_from" not in manifest.extra:
        raise InputError(f"{run_dir}: not the output of vtslam align")
    fused = read_graph(run_dir)
    inputs: list[tuple[str, Graph]] = []
    for source, summary in zip(manifest.extra["aligned_from"], manifest.extra["inputs"], strict=True):
        try:
            graph = read_graph(Path(source))
        except (ArtefactError, InputError):
            continue
        moved = transform_graph(graph, np.array(summary["transform"]))
        inputs.append((summary["sequence"] or Path(source).name, moved))
    offsets = manifest.extra["frame_offsets"]
    shared = np.array([len(np.unique(frame_recordings(offsets, np.asarray(row, np.int64)))) > 1
                       for row in fused.keyframes], dtype=bool)
    floorplan = recorded_floorplan(run_dir, floorplan_dir)
    return AlignmentView(fused, tuple(inputs), shared, floorplan)
