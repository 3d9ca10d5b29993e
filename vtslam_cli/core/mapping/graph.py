"""The topological map as arrays: nodes with poses and keyframes, typed edges, keyframe descriptors.

A :class:`Graph` is what ``vtslam build-graph`` writes and every later stage (align, label, query,
route) reads. Poses are in the graph's :class:`PoseFrame`: the odometry frame, the ground-truth
trajectory frame, or a common frame after alignment. Node ids are arbitrary unique integers; edges
refer to them by id, not by row. Each edge carries the path the robot drove between its two nodes
(``edge_path``: a polyline in the graph's pose frame, from node u to node v), so a route follows
the corridors and doorways the robot used, not a straight line through walls.
"""

from __future__ import annotations

import dataclasses
import enum
import itertools
from collections.abc import Sequence

import numpy as np

from vtslam_cli.errors import ShapeError

__all__ = [
    "Decision",
    "DecisionKind",
    "EdgeKind",
    "Graph",
    "PoseFrame",
    "Trajectory",
    "further_visits",
    "path_lengths",
]


class PoseFrame(str, enum.Enum):
    """The frame the node poses of a graph are expressed in."""

    ODOMETRY = "odometry"
    GT = "gt"
    ALIGNED = "aligned"


class EdgeKind(str, enum.Enum):
    """Why two places are linked."""

    SEQUENTIAL = "sequential"  # consecutive places of the traversal
    LOOP = "loop"  # an accepted loop closure (the places were fused; kept between their neighbours)
    PROXIMITY = "proximity"  # the "passing close" rule: no valley, but near an existing place
    REWIRED = "rewired"  # an edge split by projecting a place onto it


class DecisionKind(str, enum.Enum):
    """What a segment became."""

    FIRST = "first"  # the first place of the map
    NEW = "new"  # a new place, linked to the previous one
    LOOP = "loop"  # fused into an existing place (loop closure)
    TIE = "tie"  # tied by a loop closure to an existing place it only meets (not fused): a new place, or on
    # the spot the last segment stood (see STAY) a further visit of the place just left
    STAY = "stay"  # a further visit of the place just left: the segment stands on the spot the last one stood
    REVISIT = "revisit"  # fused into an older place by geometry alone (accepted): it drove that place's ground
    # again, as the map knows to revisit_max_sigma_m, where the views could not say so (facing the other way)


def _as_tuple_of_int_tuples(values: object, name: str, n: int) -> tuple[tuple[int, ...], ...]:
    out = tuple(tuple(int(v) for v in row) for row in values)  # type: ignore[union-attr]
    if len(out) != n:
        raise ShapeError(f"Graph.{name} has {len(out)} rows, expected {n}")
    return out


@dataclasses.dataclass(frozen=True)
class Graph:
    """Nodes, edges and keyframe descriptors of a topological map.

    Node arrays share one row order; ``node_id`` gives each row's id. ``descriptors`` hold every
    keyframe of every node (a fused node keeps the keyframes of all the places fused into it).
    """

    node_id: np.ndarray  # (K,) int64, unique
    pose: np.ndarray  # (K, 3) float64 (x_m, y_m, theta_rad) in pose_frame
    cov: np.ndarray  # (K, 3, 3) float64 pose covariance (m², rad²), in pose_frame
    keyframes: tuple[tuple[int, ...], ...]  # (K,) frame indices of each node's keyframes
    keyframe_images: tuple[tuple[str, ...], ...]  # (K,) image names of those keyframes
    segments: tuple[tuple[int, ...], ...]  # (K,) segments fused into each node
    gt_xy: np.ndarray  # (K, 2) float64 mean ground-truth position (trajectory frame), NaN if unknown
    room: tuple[str | None, ...]  # (K,) majority ground-truth room instance
    category: tuple[str | None, ...]  # (K,) majority ground-truth room category
    edge_u: np.ndarray  # (E,) int64 node ids
    edge_v: np.ndarray  # (E,) int64 node ids
    edge_kind: tuple[EdgeKind, ...]  # (E,)
    edge_length_m: np.ndarray  # (E,) float64 Euclidean length between the node poses (see edge_path_length_m)
    descriptors: np.ndarray  # (M, D) float32 L2-normalised, one per keyframe
    descriptor_node: np.ndarray  # (M,) int64 node id of each descriptor
    descriptor_frame: np.ndarray  # (M,) int64 frame of each descriptor
    pose_frame: PoseFrame = PoseFrame.ODOMETRY
    sequence: str = ""
    edge_path: tuple[np.ndarray, ...] = ()  # (E,) (P, 2) float64 driven path u → v, pose frame; () or (0, 2): none

    # complexity: one independent shape check per array field: split up, the graph's invariants would scatter
    def __post_init__(self) -> None:  # noqa: C901
        set_ = object.__setattr__
        node_id = np.asarray(self.node_id, dtype=np.int64).reshape(-1)
        k = len(node_id)
        if len(np.unique(node_id)) != k:
            raise ShapeError(f"Graph.node_id must be unique, got {k} ids with duplicates")
        pose = np.asarray(self.pose, dtype=np.float64)
        if pose.shape != (k, 3):
            raise ShapeError(f"Graph.pose must be ({k}, 3), got {pose.shape}")
        cov = np.asarray(self.cov, dtype=np.float64)
        if cov.shape != (k, 3, 3):
            raise ShapeError(f"Graph.cov must be ({k}, 3, 3), got {cov.shape}")
        gt_xy = np.asarray(self.gt_xy, dtype=np.float64)
        if gt_xy.shape != (k, 2):
            raise ShapeError(f"Graph.gt_xy must be ({k}, 2), got {gt_xy.shape}")
        for name in ("room", "category"):
            if len(getattr(self, name)) != k:
                raise ShapeError(f"Graph.{name} has {len(getattr(self, name))} entries, expected {k}")
        keyframe_images = tuple(tuple(str(v) for v in row) for row in self.keyframe_images)
        if len(keyframe_images) != k:
            raise ShapeError(f"Graph.keyframe_images has {len(keyframe_images)} rows, expected {k}")
        edge_u = np.asarray(self.edge_u, dtype=np.int64).reshape(-1)
        edge_v = np.asarray(self.edge_v, dtype=np.int64).reshape(-1)
        edge_length = np.asarray(self.edge_length_m, dtype=np.float64).reshape(-1)
        kinds = tuple(EdgeKind(kind) for kind in self.edge_kind)
        e = len(edge_u)
        if not (len(edge_v) == len(edge_length) == len(kinds) == e):
            raise ShapeError(
                f"Graph edges disagree in length: u {e}, v {len(edge_v)}, kind {len(kinds)}, "
                f"length {len(edge_length)}"
            )
        known = set(node_id.tolist())
        unknown = sorted({*edge_u.tolist(), *edge_v.tolist()} - known)
        if unknown:
            raise ShapeError(f"Graph edges refer to unknown node ids {unknown[:5]}")
        desc = np.asarray(self.descriptors, dtype=np.float32)
        desc_node = np.asarray(self.descriptor_node, dtype=np.int64).reshape(-1)
        desc_frame = np.asarray(self.descriptor_frame, dtype=np.int64).reshape(-1)
        if desc.ndim != 2 or len(desc) != len(desc_node) or len(desc) != len(desc_frame):
            raise ShapeError(
                f"Graph.descriptors must be (M, D) with M node and frame entries, got {desc.shape}, "
                f"{desc_node.shape}, {desc_frame.shape}"
            )
        stray = sorted(set(desc_node.tolist()) - known)
        if stray:
            raise ShapeError(f"Graph.descriptor_node refers to unknown node ids {stray[:5]}")
        set_(self, "node_id", node_id)
        set_(self, "pose", pose)
        set_(self, "cov", cov)
        set_(self, "gt_xy", gt_xy)
        set_(self, "keyframes", _as_tuple_of_int_tuples(self.keyframes, "keyframes", k))
        set_(self, "keyframe_images", keyframe_images)
        set_(self, "segments", _as_tuple_of_int_tuples(self.segments, "segments", k))
        set_(self, "room", tuple(self.room))
        set_(self, "category", tuple(self.category))
        set_(self, "edge_u", edge_u)
        set_(self, "edge_v", edge_v)
        set_(self, "edge_kind", kinds)
        set_(self, "edge_length_m", edge_length)
        set_(self, "descriptors", desc)
        set_(self, "descriptor_node", desc_node)
        set_(self, "descriptor_frame", desc_frame)
        set_(self, "pose_frame", PoseFrame(self.pose_frame))
        set_(self, "edge_path", _edge_paths(self.edge_path, e))

    @property
    def num_nodes(self) -> int:
        return len(self.node_id)

    @property
    def num_edges(self) -> int:
        return len(self.edge_u)

    def index_of(self, node: int) -> int:
        """Row of node id ``node``; raises ``KeyError`` for an unknown id."""
        rows = np.flatnonzero(self.node_id == int(node))
        if len(rows) == 0:
            raise KeyError(node)
        return int(rows[0])

    def rows_of(self, nodes: np.ndarray) -> np.ndarray:
        """Rows of the node ids ``nodes`` (N,) → (N,) int64; every id must exist."""
        order = np.argsort(self.node_id)
        nodes = np.asarray(nodes, dtype=np.int64)
        pos = np.searchsorted(self.node_id, nodes, sorter=order)
        pos = np.clip(pos, 0, max(self.num_nodes - 1, 0))
        rows = order[pos] if self.num_nodes else pos
        if len(nodes) and (self.num_nodes == 0 or np.any(self.node_id[rows] != nodes)):
            raise KeyError(f"unknown node ids among {nodes[:5].tolist()}")
        return rows.astype(np.int64)

    def descriptors_of(self, node: int) -> np.ndarray:
        """Keyframe descriptors (m, D) float32 of node id ``node``."""
        return self.descriptors[self.descriptor_node == int(node)]

    def neighbours(self, node: int) -> list[tuple[int, EdgeKind]]:
        """Nodes linked to ``node`` with the kind of the link, in edge order."""
        out: list[tuple[int, EdgeKind]] = []
        for u, v, kind in zip(self.edge_u.tolist(), self.edge_v.tolist(), self.edge_kind, strict=True):
            if u == node:
                out.append((v, kind))
            elif v == node:
                out.append((u, kind))
        return out

    def with_poses(self, pose: np.ndarray, cov: np.ndarray | None = None,
                   pose_frame: PoseFrame | None = None) -> Graph:
        """A copy with new node poses (K, 3) (and covariances), edge lengths recomputed.

        Edge paths follow their nodes: a path point a fraction t along the path moves by the blend
        (1 − t)·(move of u) + t·(move of v), each move the rigid motion of that node's pose.
        """
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != self.pose.shape:
            raise ShapeError(f"pose must be {self.pose.shape}, got {pose.shape}")
        rows_u, rows_v = self.rows_of(self.edge_u), self.rows_of(self.edge_v)
        length = np.linalg.norm(pose[rows_u, :2] - pose[rows_v, :2], axis=1) if self.num_edges else np.zeros(0)
        paths = tuple(_follow(path, self.pose[u], pose[u], self.pose[v], pose[v]) if len(path) else path
                      for path, u, v in zip(self.edge_path, rows_u.tolist(), rows_v.tolist(), strict=True))
        return dataclasses.replace(
            self,
            pose=pose,
            cov=self.cov if cov is None else np.asarray(cov, dtype=np.float64),
            edge_length_m=length,
            pose_frame=self.pose_frame if pose_frame is None else pose_frame,
            edge_path=paths,
        )

    @property
    def edge_path_length_m(self) -> np.ndarray:
        """Length (E,) of each edge along its driven path (the straight distance where it has none)."""
        rows_u, rows_v = self.rows_of(self.edge_u), self.rows_of(self.edge_v)
        return path_lengths(self.edge_path, self.pose[rows_u, :2], self.pose[rows_v, :2])

    def route_path(self, nodes: Sequence[int]) -> np.ndarray:
        """The polyline (P, 2) a route over ``nodes`` (ids, consecutive ones joined by an edge) follows: each
        leg along the driven path of the shortest edge between its two nodes, oriented along the route."""
        if len(nodes) == 0:
            return np.zeros((0, 2))
        lengths = self.edge_path_length_m
        best: dict[tuple[int, int], int] = {}
        for e, (a, b) in enumerate(zip(self.edge_u.tolist(), self.edge_v.tolist(), strict=True)):
            key = (min(a, b), max(a, b))
            if key not in best or lengths[e] < lengths[best[key]]:
                best[key] = e
        parts = [self.pose[[self.index_of(int(nodes[0]))], :2]]
        for a, b in itertools.pairwise(nodes):
            e = best.get((min(int(a), int(b)), max(int(a), int(b))))
            if e is None:
                raise ShapeError(f"route_path: no edge joins nodes {a} and {b}")
            leg = self.path_of(e)
            parts.append((leg if int(self.edge_u[e]) == int(a) else leg[::-1])[1:])
        return np.vstack(parts)

    def path_of(self, edge: int) -> np.ndarray:
        """The driven path (P, 2) of edge row ``edge``, u → v; the straight segment where it has none."""
        path = self.edge_path[edge]
        if len(path) >= 2:
            return path
        return self.pose[[self.index_of(int(self.edge_u[edge])), self.index_of(int(self.edge_v[edge]))], :2]


def _edge_paths(paths: object, e: int) -> tuple[np.ndarray, ...]:
    """Edge paths as (P, 2) float64 arrays, one per edge (empty ones where none is given)."""
    out = tuple(np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in paths)  # type: ignore[union-attr]
    if not out:
        return tuple(np.zeros((0, 2)) for _ in range(e))
    if len(out) != e:
        raise ShapeError(f"Graph.edge_path has {len(out)} paths, expected one per edge ({e})")
    return out


def path_lengths(paths: tuple[np.ndarray, ...], a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Length (E,) of each edge: along its path when it has one, else the straight distance a → b."""
    straight = np.linalg.norm(np.asarray(a, float) - np.asarray(b, float), axis=1) if len(a) else np.zeros(0)
    return np.array([float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) >= 2 else straight[i]
                     for i, p in enumerate(paths)], dtype=np.float64)


def _move(old: np.ndarray, new: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Points ``xy`` (P, 2) carried by the rigid motion that takes pose ``old`` to pose ``new``."""
    turn = new[2] - old[2]
    c, s = np.cos(turn), np.sin(turn)
    d = xy - old[:2]
    return new[:2] + np.column_stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]])


def _follow(path: np.ndarray, old_u: np.ndarray, new_u: np.ndarray, old_v: np.ndarray, new_v: np.ndarray
            ) -> np.ndarray:
    """``path`` (P, 2) bent so that its ends follow nodes u and v from their old poses to their new ones."""
    step = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    t = (arc / arc[-1] if arc[-1] > 0 else np.linspace(0.0, 1.0, len(path)))[:, None]
    return (1.0 - t) * _move(old_u, new_u, path) + t * _move(old_v, new_v, path)


@dataclasses.dataclass(frozen=True)
class Decision:
    """What the builder decided for one segment, with the numbers it decided on.

    ``mahalanobis``, ``distance_m``, ``visual_similarity`` and ``margin`` refer to the best
    candidate (NaN when there was none); ``candidates`` are the node ids that passed the geometric
    gate, best combined score first, and the ``candidate_*`` tuples hold each one's numbers.
    ``frame_new`` and ``frame_old`` (frame indices) are the best candidate's best-matching keyframes —
    for an accepted loop, the pair its loop factor ties together, ``frame_new`` standing where
    ``loop_offset`` puts it seen from ``frame_old``.
    """

    segment: int
    node: int  # the node the segment ended up in
    candidates: tuple[int, ...]
    best_candidate: int  # -1 when there was no candidate
    mahalanobis: float  # NaN with ground-truth poses (the gate is the fusion distance)
    visual_similarity: float
    margin: float
    accepted: bool  # True when a loop closure was accepted
    kind: DecisionKind
    reason: str
    distance_m: float = float("nan")  # Euclidean distance to the best candidate (pose frame)
    candidate_mahalanobis: tuple[float, ...] = ()
    candidate_similarity: tuple[float, ...] = ()
    candidate_score: tuple[float, ...] = ()  # combined score (lower is better)
    frame_new: int = -1  # frame of this segment in the best candidate's matched pair (-1: none)
    frame_old: int = -1  # frame of the candidate node in that pair; an accepted loop's factor ties the two
    #: an accepted loop's frame_new seen from frame_old (x forward, y left in m, heading in rad): (0, 0, turn)
    #: where the closure took the two from one spot, else where two perspective views placed them
    loop_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


def further_visits(decisions: Sequence[Decision]) -> set[int]:
    """The segments that became a further visit of the place just left without being fused into it: the
    stays, and the ties whose segment stood on that spot too (it ended up in the node of the segment before
    it). Such a segment is the way back out of the place, facing its exit: it sees mostly what lies beyond. In a
    fused map, whose log gives every segment its fused node, a tie that alignment fused with the place before
    it counts too."""
    node_of = {d.segment: d.node for d in decisions}
    return {d.segment for d in decisions if d.kind is DecisionKind.STAY
            or (d.kind is DecisionKind.TIE and d.segment > 0 and node_of.get(d.segment - 1) == d.node)}


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """Per-frame poses: raw odometry (or gt), after optimisation, ground truth, and the node of each frame."""

    frame: np.ndarray  # (N,) int64
    odom: np.ndarray  # (N, 3) float64 raw pose in the graph's pose frame before optimisation
    opt: np.ndarray  # (N, 3) float64 pose after the pose-graph optimisation
    gt: np.ndarray  # (N, 3) float64 ground truth (trajectory frame), NaN if unknown
    node: np.ndarray  # (N,) int64 node id of the frame's segment, -1 if none

    def __post_init__(self) -> None:
        n = len(self.frame)
        for name in ("odom", "opt", "gt"):
            if np.shape(getattr(self, name)) != (n, 3):
                raise ShapeError(f"Trajectory.{name} must be ({n}, 3), got {np.shape(getattr(self, name))}")
        if np.shape(self.node) != (n,):
            raise ShapeError(f"Trajectory.node must be ({n},), got {np.shape(self.node)}")
