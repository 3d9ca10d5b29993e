"""``vtslam plot map``, ``plot segments``, ``plot lambda2``, ``plot floorplan`` and ``plot frames``: what a
figure draws, read from the artefacts.

The plot commands hand these views to :mod:`vtslam_cli.viz`; they read no file themselves, so that the
artefacts a figure shows are read (and checked) the way every other stage reads them.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from vtslam_cli.core.floorplan import Floorplan
from vtslam_cli.core.mapping.graph import Graph, PoseFrame, Trajectory
from vtslam_cli.errors import InputError
from vtslam_cli.io.floorplan import recorded_floorplan
from vtslam_cli.io.frames_table import read_frames
from vtslam_cli.io.graph_store import read_graph, read_graph_manifest, read_trajectory
from vtslam_cli.io.schemas import TRAJECTORY
from vtslam_cli.io.segments_table import read_segment_frames, read_segments

__all__ = ["FloorplanView", "FramesView", "Lambda2View", "MapView", "SegmentsView", "floorplan_view", "frames_view",
           "lambda2_view", "map_view", "segments_view"]


@dataclasses.dataclass(frozen=True)
class MapView:
    """A run's map (a single recording's or a fused one): its graph, the per-frame trajectory (when written),
    the floor plan under it and the nodes' labels (with ``objects``). A fused map's recordings before fusion
    are ``vtslam plot align``'s (:func:`vtslam_cli.stages.align.alignment_view`)."""

    graph: Graph
    trajectory: Trajectory | None
    floorplan: Floorplan | None
    labels: list | None


def map_view(run_dir: Path, floorplan_dir: Path | None = None, *, objects: bool = False) -> MapView:
    """The map of ``run_dir`` to draw; ``floorplan_dir`` overrides the recorded floor plan; ``objects`` adds
    the labels of ``vtslam label`` (refused when they belong to another graph)."""
    graph = read_graph(run_dir)
    labels = None
    if objects:
        from vtslam_cli.stages.query import load_semantic_map

        labels = load_semantic_map(run_dir).labels
    trajectory = read_trajectory(run_dir) if TRAJECTORY.path(run_dir).exists() else None
    if trajectory is not None and graph.pose_frame is PoseFrame.ALIGNED:
        trajectory = _apart(trajectory, read_graph_manifest(run_dir).extra.get("frame_offsets") or [])
    return MapView(graph, trajectory, recorded_floorplan(run_dir, floorplan_dir), labels)


def _apart(trajectory: Trajectory, frame_offsets: list[int]) -> Trajectory:
    """A fused map's trajectory with a NaN row between its recordings, so that no line joins one's end to the
    next one's start."""
    cut = np.searchsorted(trajectory.frame, np.asarray(frame_offsets[1:], dtype=np.int64))
    if not len(cut):
        return trajectory
    nan = np.full(3, np.nan)

    def split(values: np.ndarray, fill: object) -> np.ndarray:
        return np.insert(values, cut, fill, axis=0)

    return Trajectory(split(trajectory.frame, -1), split(trajectory.odom, nan), split(trajectory.opt, nan),
                      split(trajectory.gt, nan), split(trajectory.node, -1))


@dataclasses.dataclass(frozen=True)
class SegmentsView:
    """A recording cut into segments: per-frame positions and segment ids, each segment's representative."""

    xy: np.ndarray  # (N, 2) m, in ``pose_frame``
    segment: np.ndarray  # (N,) int64 segment of each frame
    representative: np.ndarray  # (S,) int64 frame
    pose_frame: str  # "ground-truth" or "odometry"
    floorplan: Floorplan | None  # only under ground-truth positions
    sequence: str


def segments_view(run_dir: Path, floorplan_dir: Path | None = None) -> SegmentsView:
    """The segments of ``run_dir`` over its ground-truth positions (else its odometry)."""
    frames, _ = read_frames(run_dir)
    per_frame, _ = read_segment_frames(run_dir)
    segments, _ = read_segments(run_dir)
    if frames.has_gt:
        xy, pose_frame = frames.pose_gt[:, :2], "ground-truth"
    elif frames.has_odometry:
        xy, pose_frame = frames.pose_odom[:, :2], "odometry"
    else:
        raise InputError(f"{run_dir}: the frames have neither ground-truth nor odometry poses to draw")
    plan = recorded_floorplan(run_dir, floorplan_dir) if frames.has_gt else None
    return SegmentsView(xy, per_frame.segment, np.asarray(segments.representative), pose_frame, plan, frames.sequence)


@dataclasses.dataclass(frozen=True)
class Lambda2View:
    """λ2 per frame with what the λ2 figure marks: the threshold the valley rule used, valleys, segment starts."""

    lambda2: np.ndarray  # (N,)
    window: int
    gamma: float
    levels: np.ndarray  # (N,) the value λ2 had to cross at each frame (NaN where no valley can open)
    rule: str  # the valley rule in a few words
    valleys: np.ndarray  # (V,) int64 frames
    boundaries: np.ndarray  # (S-1,) int64 first frame of every segment but the first
    room: list[str | None] | None  # each frame's true room; None when no frame carries one
    sequence: str


def lambda2_view(run_dir: Path) -> Lambda2View:
    """The λ2 series of ``run_dir``'s segments, with the configuration they were computed with and the frames'
    true rooms (where the recording has them)."""
    from vtslam_cli.core.mapping.segment import valley_levels
    from vtslam_cli.stages.segment import recorded_config, rule_text

    frames, _ = read_frames(run_dir)
    per_frame, _ = read_segment_frames(run_dir)
    segments, _ = read_segments(run_dir)
    conf = recorded_config(run_dir)
    room = frames.room if any(r is not None for r in frames.room) else None
    return Lambda2View(per_frame.lambda2, conf.window, conf.gamma, valley_levels(per_frame.lambda2, conf),
                       rule_text(conf), per_frame.is_valley.nonzero()[0], np.asarray(segments.start[1:]), room,
                       frames.sequence)


@dataclasses.dataclass(frozen=True)
class FloorplanView:
    """A floor plan with its outlines' place names and, when a sequence is given, its trajectory on the map."""

    floorplan: Floorplan
    place_names: dict[str, str]  # outline id → place name
    trajectory_xy_map: np.ndarray | None  # (N, 2) map metres


def floorplan_view(folder: Path, trajectory: Path | None = None) -> FloorplanView:
    """``folder`` (a floor-plan folder, or a sequence holding ``floorplan/``) and the ground-truth trajectory of
    the sequence ``trajectory``; a real COLD map's outlines are named by the labels of the frames inside them."""
    from vtslam_cli.core.simulation.simulation import majority_places
    from vtslam_cli.io.datasets import find_floorplan, read_dataset
    from vtslam_cli.io.floorplan import read_floorplan
    from vtslam_cli.io.simulated import read_place_names

    plan_dir = folder if (folder / "map.yaml").is_file() else find_floorplan(folder)
    if plan_dir is None:
        raise InputError(f"{folder}: neither a floor-plan folder (map.yaml) nor a sequence with floorplan/")
    plan = read_floorplan(plan_dir)
    names = read_place_names(plan_dir)
    xy = None
    if trajectory is not None:
        frames = read_dataset(trajectory)
        if not frames.has_gt:
            raise InputError(f"{trajectory}: the sequence has no ground-truth poses to draw")
        xy = plan.to_map(frames.pose_gt[:, :2])
        if not names:
            names = majority_places(plan.room_of(xy), frames.room)
    return FloorplanView(plan, names, xy)


@dataclasses.dataclass(frozen=True)
class FramesView:
    """The frames a contact sheet shows, one every ``every_s`` seconds: each one's image and its label."""

    sequence: str
    frames: int  # frames in the whole sequence
    every_s: float
    images: list[np.ndarray]  # (H, W, 3) uint8 BGR, one per tile
    labels: list[str]  # time since the first frame · room (place name) · lighting condition of a simulation


def frames_view(sequence_dir: Path, *, every_s: float = 3.0, max_frames: int = 48) -> FramesView:
    """A frame of ``sequence_dir`` every ``every_s`` seconds, at most ``max_frames`` of them spread evenly over
    the recording, read with their labels."""
    from vtslam_cli.io.datasets import read_dataset
    from vtslam_cli.io.images import read_image_bgr

    frames = read_dataset(sequence_dir)
    if not frames.has_images:
        raise InputError(f"{sequence_dir}: the sequence has no images to show")
    t = frames.timestamp_s - frames.timestamp_s[0]
    picks: list[int] = []
    next_t = 0.0
    for i, ti in enumerate(t):
        if ti >= next_t:
            picks.append(i)
            next_t = ti + every_s
    if len(picks) > max_frames:
        picks = [picks[int(k)] for k in np.linspace(0, len(picks) - 1, max_frames)]
    conditions = _conditions(sequence_dir, frames.image_name)
    labels = [" · ".join(x for x in (f"{t[i]:.0f} s", frames.room[i] or "?", conditions[i] or "") if x)
              for i in picks]
    images = [read_image_bgr(frames.image_path[i]) for i in picks]
    return FramesView(frames.sequence, len(frames), every_s, images, labels)


def _conditions(sequence_dir: Path, names: list[str]) -> list[str | None]:
    """Each frame's lighting condition from a simulated sequence's ground truth; None for a real one."""
    from vtslam_cli.io.simulated import GROUNDTRUTH, read_ground_truth

    if not (Path(sequence_dir) / GROUNDTRUTH).is_file():
        return [None] * len(names)
    table = read_ground_truth(sequence_dir)
    by_name = dict(zip(table.column("image_name").to_pylist(), table.column("condition").to_pylist(), strict=True))
    return [by_name.get(n) for n in names]
