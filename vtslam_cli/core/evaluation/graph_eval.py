"""How good is a topological map? Coverage, purity, loop closures, drift and walls, against ground truth.

Ground-truth revisits: frame f revisits an earlier frame f′ when both lie in the same room
instance within ``revisit_radius_m`` of each other and the robot travelled at least
``revisit_min_path_m`` between them — it went away and came back, rather than just moving on (1.5 m
and 3 m: the rule of ``revisits.parquet`` written by ``vtslam simulate``, which is used instead when
the recording has it). A
segment revisits an earlier segment when any of their frames do.

Loop-closure truth judges what the loop factor asserts: it ties the closure's matched keyframes
(``frame_new`` of segment s, ``frame_old`` of node n) as if taken from one spot, or (perspective views,
``Decision.loop_offset``) with ``frame_new`` where the two views placed it, so a closure is correct
when that pair lies where one place is: both frames in the same room instance, ``frame_new`` within
``revisit_radius_m`` of where the closure puts it (of ``frame_old``, for one spot) — however little the
robot drove between them (a re-observation of the place just left is a correct closure). Without room
labels, ``frame_old`` must be among ``frame_new``'s revisits (``revisits.parquet``). An aligned map's fusions record the
two views their factor ties (the members' most alike shared views, else their first visits'
representatives); a closure that records no
matched pair (an aligned map of an older vtslam) is judged at segment level. Recall is over the
segments that revisit some older segment (after travel: it went away and came back); one counts as
recalled when it got a correct closure. Recall is judged per camera (``lc_recall_camera``): a
forward camera cannot confirm a revisit that faces the other way, so its recall is over the
same-facing revisiting segments; a panoramic camera's over all of them.
The older, looser segment-level figures (``lc_*_segments``: correct when some older segment of n is
revisited by s, wherever the matched frames were) are kept for comparison.

Same-facing revisits: a camera confirms a revisit only when it sees the place again, so a
revisiting segment counts as *same-facing* when one of its revisit frame pairs also differs in
ground-truth heading by at most ``same_facing_dtheta_rad`` (45°). Their share of the revisiting
segments is what appearance confirmation of the revisit pairs themselves can recall (a match
between same-facing views farther apart than the revisit radius can still close a segment).

Nodes inside their own room: each node's pose, after the same SE(2) fit as the node ATE, lies in the
floor-plan outline that holds most of the node's frames (ground truth). Edge paths through walls: each
edge's path (the poses the robot drove between its nodes, :attr:`Graph.edge_path`; a straight line
where an edge has none), moved by that fit, crosses an occupied cell.

Node ATE compares each node's position (the mean of its segments' representative poses) with the
mean ground truth of the same frames, after an SE(2) Umeyama fit (rotation and translation, no
scale) of the estimate onto ground truth; the raw figure uses the same nodes placed by raw
odometry.

Edges with no traversal behind them: :func:`.traversal_eval.undriven_edges`, within ``revisit_radius_m``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from vtslam_cli.core.evaluation.map_summary import map_result
from vtslam_cli.core.evaluation.traversal_eval import undriven_edges
from vtslam_cli.core.floorplan import OCCUPIED, Floorplan, points_in_polygon
from vtslam_cli.core.geometry import fit_se2_svd, relative, transform_points, wrap_angle
from vtslam_cli.core.mapping.graph import Decision, DecisionKind, Graph, PoseFrame, Trajectory
from vtslam_cli.core.result import Result
from vtslam_cli.errors import ShapeError

__all__ = [
    "MapEvaluation",
    "ate_m",
    "evaluate_map",
    "map_node_ate_m",
    "point_polygon_distance",
    "polyline_hits_wall",
    "revisits_of_segments",
    "room_visits",
    "segment_revisits",
]


@dataclasses.dataclass(frozen=True)
class MapEvaluation:
    """Every figure ``vtslam evaluate map`` reports (None where the ground truth needed is missing)."""

    nodes: int
    edges: int
    segments: int
    rooms_visited: int
    rooms_covered: float | None  # share of visited room instances with a node whose majority room it is
    node_purity: float | None  # mean share of a node's frames in its majority room
    nodes_per_room_instance: float | None
    doorways_traversed: int
    doorway_coverage: float | None  # share of traversed doorways with a node within 1 m
    loop_closures: int
    revisit_segments: int  # segments that revisit an older segment (the loop-closure positives)
    lc_true_positives: int  # accepted closures whose matched frames are a true revisit pair
    lc_precision: float | None  # frame-pair truth (see module docstring)
    lc_recall: float | None  # share of revisiting segments recalled by a correct closure
    lc_f1: float | None
    false_merge_rate: float | None  # accepted closures that fused different room instances
    ate_raw_m: float | None  # node ATE of raw odometry (SE(2)-aligned)
    ate_opt_m: float | None  # node ATE after optimisation (SE(2)-aligned)
    edges_through_walls: float | None  # share of edges crossing an occupied floor-plan cell
    map_bytes: int
    pose_frame: str
    revisit_truth: str = "computed"  # where the loop-closure truth came from
    revisit_segments_same_facing: int | None = None  # revisiting segments with a same-facing revisit pair
    same_facing_share: float | None = None  # their share of the revisiting segments
    lc_true_positives_segments: int = 0  # closures whose segment revisits an older segment of the node
    lc_precision_segments: float | None = None  # segment-level truth (the looser, older figure)
    lc_recall_segments: float | None = None
    loop_closures_unpaired: int = 0  # accepted closures with no matched frame pair (judged at segment level)
    loop_ties: int = 0  # accepted closures that tied a new place to an old one without fusing them
    loop_revisits: int = 0  # accepted closures by geometry alone (a revisit the views could not confirm)
    lc_pair_gt_distance_median_m: float | None = None  # ground-truth distance of the closures' matched frames
    lc_pair_gt_distance_max_m: float | None = None
    camera: str | None = None  # forward or panoramic (what recall is judged over)
    lc_recall_same_facing: float | None = None  # share of same-facing revisiting segments recalled
    lc_recall_camera: float | None = None  # the camera's recall: same-facing (forward) or all (panoramic)
    nodes_in_own_room: float | None = None  # share of nodes drawn inside their own room after SE(2) alignment
    edge_paths_through_walls: float | None = None  # share of edge paths (as driven) crossing an occupied cell
    edges_with_path: int = 0  # edges that carry a driven path
    edges_without_traversal: int | None = None  # edges between places no recording drove between
    odometry: str | None = None  # the recording's simulated odometry (level and seed), when known
    fusion: dict[str, object] | None = None  # a fused map's figures (fusion_eval.FusionEvaluation.as_dict())

    def as_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)

    def as_result(self, run: str) -> Result:
        """``vtslam evaluate map``'s report on the map folder ``run`` (the table: :mod:`map_summary`)."""
        return map_result(self, run)


def ate_m(est_xy: np.ndarray, gt_xy: np.ndarray) -> float:
    """RMS position error (m) of ``est_xy`` (N, 2) against ``gt_xy`` after an SE(2) fit."""
    err = transform_points(fit_se2_svd(est_xy, gt_xy), est_xy) - gt_xy
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


def point_polygon_distance(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Distance (N,) from each point (N, 2) to a polygon (K, 2): 0 inside, else to the nearest side."""
    points = np.asarray(points, float).reshape(-1, 2)
    a = np.asarray(polygon, float)
    b = np.roll(a, -1, axis=0)
    ab = b - a  # (K, 2)
    ap = points[:, None, :] - a[None]  # (N, K, 2)
    t = np.clip(np.einsum("nkj,kj->nk", ap, ab) / np.maximum(np.einsum("kj,kj->k", ab, ab), 1e-12), 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    dist = np.linalg.norm(points[:, None, :] - nearest, axis=2).min(axis=1)
    return np.where(points_in_polygon(points, a), 0.0, dist)


def room_visits(room: Sequence[str | None]) -> np.ndarray:
    """Visit index (N,) of each frame: it changes whenever the room label changes (−1 where unknown)."""
    visit = np.full(len(room), -1, dtype=np.int64)
    current, previous = -1, object()
    for i, r in enumerate(room):
        if r != previous:
            current += 1
            previous = r
        if r is not None:
            visit[i] = current
    return visit


#: Frames searched for revisits at most (evenly subsampled beyond, to bound the cost on long recordings).
_MAX_REVISIT_POINTS = 20000


def _revisit_frame_pairs(gt_xy: np.ndarray, room_arr: np.ndarray, arc: np.ndarray, frame_segment: np.ndarray,
                         radius_m: float, min_path_m: float, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Frame pairs (a, b) (two (K,) int arrays) where one frame revisits the other (see module docstring).

    ``room_arr`` is :func:`_room_instances` of the frames' rooms and ``arc`` their :func:`_arc_length_m`.
    """
    gt_xy = np.asarray(gt_xy, float)
    n = len(gt_xy)
    none = (np.zeros(0, np.int64), np.zeros(0, np.int64))
    stride = max(1, math.ceil(n / max_points))
    idx = np.arange(0, n, stride)
    known = np.isfinite(gt_xy).all(axis=1)
    ok = idx[known[idx] & (room_arr[idx] != "") & (frame_segment[idx] >= 0)]
    if len(ok) < 2:
        return none
    pairs = cKDTree(gt_xy[ok]).query_pairs(radius_m, output_type="ndarray")
    if len(pairs) == 0:
        return none
    fa, fb = ok[pairs[:, 0]], ok[pairs[:, 1]]
    keep = _one_room_after_travel(fa, fb, room_arr, arc, min_path_m)
    return fa[keep], fb[keep]


def _segment_pairs(fa: np.ndarray, fb: np.ndarray, frame_segment: np.ndarray) -> set[tuple[int, int]]:
    """Pairs (s, s′), s′ < s, of the segments of frame pairs (a, b) that lie in different segments."""
    sa, sb = frame_segment[fa], frame_segment[fb]
    lo, hi = np.minimum(sa, sb), np.maximum(sa, sb)
    return {(int(h), int(lo_)) for h, lo_ in zip(hi, lo, strict=True) if h != lo_}


def _same_facing(fa: np.ndarray, fb: np.ndarray, gt_theta: np.ndarray, max_dtheta_rad: float) -> np.ndarray:
    """Which frame pairs differ in ground-truth heading by at most ``max_dtheta_rad`` (unknown: no)."""
    theta = np.asarray(gt_theta, float)
    return np.abs(wrap_angle(theta[fa] - theta[fb])) <= max_dtheta_rad  # in [0, π], NaN unknown


def segment_revisits(gt_xy: np.ndarray, room: Sequence[str | None], frame_segment: np.ndarray,
                     radius_m: float = 1.5, min_path_m: float = 3.0,
                     max_points: int = _MAX_REVISIT_POINTS, *, gt_theta: np.ndarray | None = None,
                     max_dtheta_rad: float = math.pi) -> set[tuple[int, int]]:
    """Pairs (s, s′) with s′ < s where some frame of s revisits some frame of s′ (see module docstring).

    Frames are subsampled evenly to at most ``max_points`` to bound the cost on long recordings.
    With ``gt_theta`` (N,) ground-truth headings (rad), only frame pairs whose headings differ by at
    most ``max_dtheta_rad`` count (same-facing revisits).
    """
    if gt_theta is not None and np.shape(gt_theta) != (len(gt_xy),):
        raise ShapeError(f"gt_theta must be ({len(gt_xy)},), got {np.shape(gt_theta)}")
    fa, fb = _revisit_frame_pairs(gt_xy, _room_instances(room), _arc_length_m(np.asarray(gt_xy, float)),
                                  frame_segment, radius_m, min_path_m, max_points)
    if gt_theta is not None:
        same = _same_facing(fa, fb, gt_theta, max_dtheta_rad)
        fa, fb = fa[same], fb[same]
    return _segment_pairs(fa, fb, frame_segment)


def revisits_of_segments(frame_revisits: Sequence[np.ndarray], frame_segment: np.ndarray) -> set[tuple[int, int]]:
    """Segment pairs (s, s′), s′ < s, from per-frame revisit lists (indices of earlier frames)."""
    if len(frame_revisits) != len(frame_segment):
        raise ShapeError(f"frame_revisits has {len(frame_revisits)} entries, expected {len(frame_segment)}")
    pairs: set[tuple[int, int]] = set()
    for frame, earlier in enumerate(frame_revisits):
        s = int(frame_segment[frame])
        if s < 0 or not len(earlier):
            continue
        for t in np.unique(frame_segment[np.asarray(earlier, dtype=np.int64)]).tolist():
            if 0 <= t < s:
                pairs.add((s, int(t)))
    return pairs


def _doorway_passages(gt_xy: np.ndarray, in_doorway: np.ndarray) -> list[np.ndarray]:
    """Mean positions of the runs of in-doorway frames, merged when within 1 m (one per doorway)."""
    runs: list[np.ndarray] = []
    start = None
    for i, flag in enumerate([*in_doorway.tolist(), False]):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            pts = gt_xy[start:i]
            pts = pts[np.isfinite(pts).all(axis=1)]
            if len(pts):
                runs.append(pts.mean(axis=0))
            start = None
    doors: list[np.ndarray] = []
    for p in runs:
        if not any(np.linalg.norm(p - d) <= 1.0 for d in doors):
            doors.append(p)
    return doors


def _ratio(num: float, den: float) -> float | None:
    return float(num) / float(den) if den else None


@dataclasses.dataclass(frozen=True)
class _RevisitTruth:
    """Which segments revisit which earlier ones in ground truth, and how many of them face the same way."""

    have_gt: bool  # the trajectory has ground-truth positions
    revisits: set[tuple[int, int]]  # (segment, earlier segment it revisits)
    revisiting: set[int]  # segments that revisit any earlier one
    same_facing: int | None  # revisiting segments with a same-facing frame pair (None: no headings or rooms)
    same_facing_share: float | None
    same_facing_segments: frozenset[int] = frozenset()


def _revisit_truth(trajectory: Trajectory, room_arr: np.ndarray | None, arc: np.ndarray, frame_segment: np.ndarray,
                   frame_revisits: Sequence[np.ndarray] | None, revisit_radius_m: float, revisit_min_path_m: float,
                   same_facing_dtheta_rad: float) -> _RevisitTruth:
    """Ground-truth revisits from ``revisits.parquet`` when given, else from the poses and rooms."""
    gt_xy_frames = trajectory.gt[:, :2]
    have_gt = bool(np.isfinite(gt_xy_frames).any())
    gt_theta = trajectory.gt[:, 2]
    with_facing = have_gt and room_arr is not None and bool(np.isfinite(gt_theta).any())
    frame_pairs = None
    if have_gt and room_arr is not None and (frame_revisits is None or with_facing):
        frame_pairs = _revisit_frame_pairs(gt_xy_frames, room_arr, arc, frame_segment, revisit_radius_m,
                                           revisit_min_path_m, _MAX_REVISIT_POINTS)
    if frame_revisits is not None:
        revisits = revisits_of_segments(frame_revisits, frame_segment)
    elif frame_pairs is not None:
        revisits = _segment_pairs(*frame_pairs, frame_segment)
    else:
        revisits = set()
    revisiting = {s for s, _ in revisits}
    same_facing = share = None
    facing_segments: frozenset[int] = frozenset()
    if with_facing and frame_pairs is not None:
        fa, fb = frame_pairs
        same = _same_facing(fa, fb, gt_theta, same_facing_dtheta_rad)
        facing = _segment_pairs(fa[same], fb[same], frame_segment)
        facing_segments = frozenset(s for s, t in facing if (s, t) in revisits)
        same_facing = len(facing_segments)
        share = _ratio(same_facing, len(revisiting))
    return _RevisitTruth(have_gt, revisits, revisiting, same_facing, share, facing_segments)


@dataclasses.dataclass(frozen=True)
class _JudgedClosures:
    """The accepted closures judged against ground truth, by their frame pair and at segment level."""

    true_positives: int  # the frame pair revisits (or, unpaired, the segments do)
    true_positives_segments: int  # some earlier segment of the node is revisited by the closing one
    unpaired: int  # closures without a frame pair
    false_merges: int  # the closing segment's room differs from the node's first segment's
    recalled: set[int]  # closing segments of true positives
    recalled_segments: set[int]
    pair_dist_m: list[float]  # ground-truth distance between the frames of each pair


def _placement_error_m(gt_old: np.ndarray, gt_new: np.ndarray, loop_offset: tuple[float, float, float]) -> float:
    """How far (m) from its true spot a closure puts its newer frame, seen from the older one.

    A closure that took the two frames from one spot is off by their distance; one whose offset was
    measured from two views is off by that measurement's error.
    """
    if loop_offset[0] == 0.0 and loop_offset[1] == 0.0:
        return float(np.linalg.norm(gt_new[:2] - gt_old[:2]))
    true = relative(gt_old, gt_new)
    return float(np.hypot(true[0] - loop_offset[0], true[1] - loop_offset[1]))


def _judge_closures(accepted: Sequence[Decision], graph: Graph, truth: _RevisitTruth, gt_frames: np.ndarray,
                    room_arr: np.ndarray | None, seg_room: Sequence[str | None],
                    frame_revisits: Sequence[np.ndarray] | None, revisit_radius_m: float) -> _JudgedClosures:
    """Judge each accepted closure: its frame pair in one room instance, the newer frame placed within
    ``revisit_radius_m`` of its true spot (:func:`_placement_error_m`; without rooms: the pair listed in
    ``revisits.parquet``), and at segment level."""
    n = len(gt_frames)
    gt_xy_frames = gt_frames[:, :2]
    rows = {int(node): row for row, node in enumerate(graph.node_id)}
    tp = tp_seg = unpaired = false_merges = 0
    recalled: set[int] = set()
    recalled_seg: set[int] = set()
    pair_dist: list[float] = []
    for d in accepted:
        tied = d.kind is DecisionKind.TIE  # a new place: its segment is judged against the place it tied to
        place = d.best_candidate if tied else d.node
        members = graph.segments[rows[place]] if place in rows else ()
        segment_ok = any((d.segment, m) in truth.revisits for m in members if m < d.segment)
        paired = 0 <= d.frame_new < n and 0 <= d.frame_old < n
        if paired:
            dist = float(np.linalg.norm(gt_xy_frames[d.frame_new] - gt_xy_frames[d.frame_old]))
            if math.isfinite(dist):
                pair_dist.append(dist)
            if room_arr is not None:
                error = _placement_error_m(gt_frames[d.frame_old], gt_frames[d.frame_new], d.loop_offset)
                pair_ok = (error <= revisit_radius_m and room_arr[d.frame_new] != ""
                           and room_arr[d.frame_new] == room_arr[d.frame_old])
            elif frame_revisits is not None:
                pair_ok = d.frame_old in set(np.asarray(frame_revisits[d.frame_new], np.int64).tolist())
            else:
                pair_ok = False
        else:
            unpaired += 1
            pair_ok = segment_ok
        if pair_ok:
            tp += 1
            recalled.add(d.segment)
        if segment_ok:
            tp_seg += 1
            recalled_seg.add(d.segment)
        first = min(members) if members else None
        if not tied and room_arr is not None and first is not None and seg_room[d.segment] != seg_room[first]:
            false_merges += 1
    return _JudgedClosures(tp, tp_seg, unpaired, false_merges, recalled, recalled_seg, pair_dist)


def map_node_ate_m(graph: Graph) -> float | None:
    """Node ATE (m) of the map's poses against their ground truth after an SE(2) fit; None with fewer than two
    nodes of known position."""
    finite = np.isfinite(graph.gt_xy).all(axis=1)
    return ate_m(graph.pose[finite, :2], graph.gt_xy[finite]) if finite.sum() >= 2 else None


def _node_ate(graph: Graph, trajectory: Trajectory, seg_rep: np.ndarray, finite: np.ndarray
              ) -> tuple[float | None, float | None]:
    """Node ATE (m) of the raw odometry (mean over a node's segment representatives) and of the map's poses."""
    if finite.sum() < 2:
        return None, None
    raw_nodes = np.array([trajectory.odom[seg_rep[list(segs)], :2].mean(axis=0) for segs in graph.segments])
    return ate_m(raw_nodes[finite], graph.gt_xy[finite]), map_node_ate_m(graph)


def evaluate_map(
    graph: Graph,
    decisions: Sequence[Decision],
    trajectory: Trajectory,
    seg_start: np.ndarray,
    seg_end: np.ndarray,
    seg_representative: np.ndarray,
    room: Sequence[str | None],
    *,
    in_doorway: np.ndarray | None = None,
    floorplan: Floorplan | None = None,
    map_bytes: int = 0,
    frame_revisits: Sequence[np.ndarray] | None = None,
    revisit_radius_m: float = 1.5,
    revisit_min_path_m: float = 3.0,
    doorway_radius_m: float = 1.0,
    same_facing_dtheta_rad: float = math.pi / 4,
    camera: str | None = None,
    odometry: str | None = None,
    recording: np.ndarray | None = None,
) -> MapEvaluation:
    """Score a map built from one recording against that recording's ground truth.

    Args:
        graph: the map (node poses in its pose frame, ``gt_xy`` in the trajectory frame).
        decisions: the builder's log, one per segment.
        trajectory: per-frame raw/optimised/ground-truth poses and node of each frame.
        seg_start, seg_end, seg_representative: (S,) the segments the map was built from.
        room: (N,) ground-truth room instance per frame (None where unknown).
        in_doorway: (N,) bool per frame (simulated data), used when there is no floor plan.
        floorplan: the floor plan (for doorway boxes and walls), trajectory frame → map by ``to_map``.
        map_bytes: size of the graph artefacts on disk.
        frame_revisits: (N,) per frame the earlier frames it revisits (``revisits.parquet``); computed
            from the ground-truth poses and rooms when None.
        same_facing_dtheta_rad: heading difference (rad) under which a revisit pair is same-facing.
        camera: ``forward`` or ``panoramic``: which revisits the camera's recall is over (None: not judged).
        odometry: the recording's simulated odometry (level and seed), reported as given.
        recording: (N,) which recording each frame belongs to (a fused map,
            :func:`.traversal_eval.frame_recordings`); None: one recording.
    """
    n = len(trajectory.frame)
    if len(room) not in (0, n):
        raise ShapeError(f"room must have {n} entries (one per frame), got {len(room)}")
    seg_start, seg_end = np.asarray(seg_start, np.int64), np.asarray(seg_end, np.int64)
    seg_rep = np.asarray(seg_representative, np.int64)
    n_seg = len(seg_start)
    frame_segment = np.full(n, -1, dtype=np.int64)
    for s, (a, b) in enumerate(zip(seg_start, seg_end, strict=True)):
        frame_segment[a: b + 1] = s
    gt_xy_frames = trajectory.gt[:, :2]
    labelled = bool(len(room)) and any(r is not None for r in room)
    room_arr = _room_instances(room) if labelled else None  # (N,) room instance per frame, "" unknown

    rooms_visited = sorted({r for r in room if r is not None}) if labelled else []
    rooms_covered = node_purity = nodes_per_room = None
    if labelled:
        rooms_covered, node_purity, nodes_per_room = _room_measures(graph, trajectory.node, room_arr, rooms_visited)

    arc = _arc_length_m(gt_xy_frames)
    truth = _revisit_truth(trajectory, room_arr, arc, frame_segment, frame_revisits, revisit_radius_m,
                           revisit_min_path_m, same_facing_dtheta_rad)
    accepted = [d for d in decisions if d.accepted]
    seg_room = _segment_rooms(room, seg_start, seg_end) if labelled else [None] * n_seg
    judged = _judge_closures(accepted, graph, truth, trajectory.gt, room_arr, seg_room, frame_revisits,
                             revisit_radius_m)
    revisiting = truth.revisiting
    gt_ready = (truth.have_gt and labelled) or frame_revisits is not None
    precision = _ratio(judged.true_positives, len(accepted)) if gt_ready else None
    recall = _ratio(len(judged.recalled & revisiting), len(revisiting)) if gt_ready else None
    precision_seg = _ratio(judged.true_positives_segments, len(accepted)) if gt_ready else None
    recall_seg = _ratio(len(judged.recalled_segments & revisiting), len(revisiting)) if gt_ready else None
    f1 = None
    if precision is not None and recall is not None:
        f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    false_merge_rate = _ratio(judged.false_merges, len(accepted)) if labelled else None
    recall_facing = (_ratio(len(judged.recalled & truth.same_facing_segments), len(truth.same_facing_segments))
                     if gt_ready and truth.same_facing is not None else None)
    recall_camera = recall_facing if camera == "forward" else recall if camera == "panoramic" else None

    node_gt = graph.gt_xy
    finite = np.isfinite(node_gt).all(axis=1)
    ate_raw, ate_opt = _node_ate(graph, trajectory, seg_rep, finite)
    doorways_traversed, doorway_coverage, undriven = 0, None, None
    if truth.have_gt:
        doorways_traversed, doorway_coverage = _doorway_measures(node_gt[finite], gt_xy_frames, floorplan, in_doorway,
                                                                 doorway_radius_m)
        undriven = len(undriven_edges(graph, trajectory.node, gt_xy_frames,
                                      np.zeros(n, np.int64) if recording is None else recording, revisit_radius_m))
    walls = path_walls = in_room = None
    if floorplan is not None and finite.sum() >= 2:
        node_map = _aligned_nodes_map(graph, floorplan)
        in_room = _nodes_in_own_room(graph, trajectory, node_map, floorplan)
        if graph.num_edges:
            walls = _wall_share(graph, node_map, floorplan)
            path_walls = _path_wall_share(graph, floorplan)

    return MapEvaluation(
        nodes=graph.num_nodes, edges=graph.num_edges, segments=n_seg, rooms_visited=len(rooms_visited),
        rooms_covered=rooms_covered, node_purity=node_purity, nodes_per_room_instance=nodes_per_room,
        doorways_traversed=doorways_traversed, doorway_coverage=doorway_coverage,
        loop_closures=len(accepted), revisit_segments=len(revisiting), lc_true_positives=judged.true_positives,
        lc_precision=precision, lc_recall=recall, lc_f1=f1, false_merge_rate=false_merge_rate,
        ate_raw_m=ate_raw, ate_opt_m=ate_opt, edges_through_walls=walls, map_bytes=int(map_bytes),
        pose_frame=graph.pose_frame.value,
        revisit_truth="revisits.parquet" if frame_revisits is not None else "computed",
        revisit_segments_same_facing=truth.same_facing, same_facing_share=truth.same_facing_share,
        lc_true_positives_segments=judged.true_positives_segments, lc_precision_segments=precision_seg,
        lc_recall_segments=recall_seg, loop_closures_unpaired=judged.unpaired,
        loop_ties=sum(1 for d in accepted if d.kind is DecisionKind.TIE),
        loop_revisits=sum(1 for d in accepted if d.kind is DecisionKind.REVISIT),
        lc_pair_gt_distance_median_m=float(np.median(judged.pair_dist_m)) if judged.pair_dist_m else None,
        lc_pair_gt_distance_max_m=max(judged.pair_dist_m) if judged.pair_dist_m else None,
        camera=camera, lc_recall_same_facing=recall_facing, lc_recall_camera=recall_camera,
        nodes_in_own_room=in_room, edge_paths_through_walls=path_walls,
        edges_with_path=sum(len(p) >= 2 for p in graph.edge_path), odometry=odometry,
        edges_without_traversal=undriven,
    )


def _room_measures(graph: Graph, frame_node: np.ndarray, room_arr: np.ndarray, rooms_visited: Sequence[str]
                   ) -> tuple[float | None, float | None, float | None]:
    """Rooms covered (share of visited room instances that are some node's majority room), node purity (mean
    share of a node's frames in its majority room) and nodes per visited room instance."""
    node_rooms = [r for r in graph.room if r is not None]
    rooms_covered = _ratio(len(set(node_rooms) & set(rooms_visited)), len(rooms_visited))
    nodes_per_room = _ratio(len(node_rooms), len(rooms_visited))
    purities = []
    for node, majority in zip(graph.node_id.tolist(), graph.room, strict=True):
        frames = np.flatnonzero(frame_node == node)
        if majority is not None and len(frames):
            purities.append(float(np.mean(room_arr[frames] == majority)))
    return rooms_covered, float(np.mean(purities)) if purities else None, nodes_per_room


def _doorway_measures(places: np.ndarray, gt_xy_frames: np.ndarray, floorplan: Floorplan | None,
                      in_doorway: np.ndarray | None, doorway_radius_m: float) -> tuple[int, float | None]:
    """Doorways the robot went through and the share of them with a node (``places``, ground truth) within
    ``doorway_radius_m``: the floor plan's doorway outlines when it has some, else the per-frame flags."""
    if floorplan is not None and floorplan.doorways:
        traj_map = floorplan.to_map(gt_xy_frames[np.isfinite(gt_xy_frames).all(axis=1)])
        nodes_map = floorplan.to_map(places) if len(places) else np.zeros((0, 2))
        traversed = covered = 0
        for door in floorplan.doorways:
            if not points_in_polygon(traj_map, door.polygon_m).any():
                continue
            traversed += 1
            if len(nodes_map) and point_polygon_distance(nodes_map, door.polygon_m).min() <= doorway_radius_m:
                covered += 1
        return traversed, _ratio(covered, traversed)
    if in_doorway is not None and np.any(in_doorway):
        doors = _doorway_passages(gt_xy_frames, np.asarray(in_doorway, bool))
        covered = sum(bool(len(places)) and float(np.linalg.norm(places - d, axis=1).min()) <= doorway_radius_m
                      for d in doors)
        return len(doors), _ratio(covered, len(doors))
    return 0, None


def _alignment(graph: Graph) -> np.ndarray:
    """The SE(2) fit (theta_rad, tx_m, ty_m) of the map's node poses onto their ground truth (identity for a
    ground-truth map)."""
    if graph.pose_frame is PoseFrame.GT:
        return np.zeros(3)
    finite = np.isfinite(graph.gt_xy).all(axis=1)
    return fit_se2_svd(graph.pose[finite, :2], graph.gt_xy[finite])


def _aligned_nodes_map(graph: Graph, floorplan: Floorplan) -> np.ndarray:
    """Node positions (K, 2) in the floor-plan frame, where the map draws them after the SE(2) fit."""
    return floorplan.to_map(transform_points(_alignment(graph), graph.pose[:, :2]))


def _wall_share(graph: Graph, node_map: np.ndarray, floorplan: Floorplan) -> float:
    """Share of straight edges crossing an occupied cell, drawn between the aligned nodes ``node_map``."""
    ru, rv = graph.rows_of(graph.edge_u), graph.rows_of(graph.edge_v)
    return float(np.mean(floorplan.segment_hits_wall(node_map[ru], node_map[rv])))


def polyline_hits_wall(floorplan: Floorplan, path_map: np.ndarray) -> bool:
    """Whether the polyline ``path_map`` (P, 2), floor-plan frame, crosses an occupied cell."""
    path_map = np.asarray(path_map, float)
    if len(path_map) < 2:
        return False
    step = np.linalg.norm(np.diff(path_map, axis=0), axis=1)
    count = np.maximum(1, np.ceil(step / floorplan.resolution_m).astype(np.int64))
    seg = np.repeat(np.arange(len(step)), count)
    frac = (np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)) / np.repeat(count, count)
    samples = path_map[seg] + frac[:, None] * (path_map[seg + 1] - path_map[seg])
    samples = np.vstack([samples, path_map[-1:]])
    return bool(np.any(floorplan.cell_values(samples) == OCCUPIED))


def _path_wall_share(graph: Graph, floorplan: Floorplan) -> float:
    """Share of edges whose path (as driven; straight where an edge has none) crosses an occupied cell, moved by
    the map's SE(2) fit onto ground truth."""
    transform = _alignment(graph)
    ru, rv = graph.rows_of(graph.edge_u), graph.rows_of(graph.edge_v)
    hits = []
    for e in range(graph.num_edges):
        path = graph.edge_path[e] if e < len(graph.edge_path) and len(graph.edge_path[e]) >= 2 else \
            graph.pose[[ru[e], rv[e]], :2]
        hits.append(polyline_hits_wall(floorplan, floorplan.to_map(transform_points(transform, path))))
    return float(np.mean(hits))


def _nodes_in_own_room(graph: Graph, trajectory: Trajectory, node_map: np.ndarray, floorplan: Floorplan
                       ) -> float | None:
    """Share of nodes whose aligned position (``node_map``) lies in the outline holding most of their frames."""
    known = np.isfinite(trajectory.gt[:, :2]).all(axis=1) & (trajectory.node >= 0)
    if not known.any() or not floorplan.places:
        return None
    frames = np.flatnonzero(known)
    outline = floorplan.room_of(floorplan.to_map(trajectory.gt[frames, :2]))
    votes: dict[int, dict[str, int]] = {}
    for node, room in zip(trajectory.node[frames].tolist(), outline, strict=True):
        if room is not None:
            counts = votes.setdefault(int(node), {})
            counts[room] = counts.get(room, 0) + 1
    drawn = floorplan.room_of(node_map)
    inside = [drawn[row] == max(sorted(votes[node]), key=votes[node].__getitem__)
              for row, node in enumerate(graph.node_id.tolist()) if node in votes]
    return float(np.mean(inside)) if inside else None


def _room_instances(room: Sequence[str | None]) -> np.ndarray:
    """(N,) object array of each frame's room instance, "" where unknown."""
    return np.array([r if r is not None else "" for r in room], dtype=object)


def _one_room_after_travel(fa: np.ndarray, fb: np.ndarray, room_arr: np.ndarray, arc: np.ndarray,
                           min_path_m: float) -> np.ndarray:
    """Which frame pairs (fa[i], fb[i]) lie in one known room instance with at least ``min_path_m`` of travel
    between them: the revisit rule, less its distance bound (see the module docstring)."""
    return (room_arr[fa] != "") & (room_arr[fa] == room_arr[fb]) & (np.abs(arc[fb] - arc[fa]) >= min_path_m)


def _arc_length_m(gt_xy: np.ndarray) -> np.ndarray:
    """Ground-truth path length (N,) travelled up to each frame (m); unknown steps add nothing."""
    known = np.isfinite(gt_xy).all(axis=1)
    if not len(gt_xy):
        return np.zeros(0)
    step = np.linalg.norm(np.diff(np.where(known[:, None], gt_xy, 0.0), axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(np.where(known[1:] & known[:-1], step, 0.0))])


def _segment_rooms(room: Sequence[str | None], start: np.ndarray, end: np.ndarray) -> list[str | None]:
    """Majority room instance of each segment's frames."""
    out: list[str | None] = []
    for a, b in zip(start.tolist(), end.tolist(), strict=True):
        counts: dict[str, int] = {}
        for r in room[a: b + 1]:
            if r is not None:
                counts[r] = counts.get(r, 0) + 1
        out.append(max(sorted(counts), key=counts.__getitem__) if counts else None)
    return out
