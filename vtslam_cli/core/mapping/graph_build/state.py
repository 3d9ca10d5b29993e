"""The map under construction: one pose-graph variable per segment, places with running mean poses, edges.

:class:`MapState` holds what the online builder (:mod:`vtslam_cli.core.mapping.graph_build.builder`)
decides on: the segment variables' poses and gating covariances, the places (nodes) with their
members and keyframe descriptors, the edges with their rewiring, and the GTSAM pose graph.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.spatial import cKDTree

from vtslam_cli.core.geometry import compose, pose_rotation, relative
from vtslam_cli.core.mapping.dead_reckoning import DeadReckoning, MotionNoise
from vtslam_cli.core.mapping.graph import Decision, EdgeKind, PoseFrame
from vtslam_cli.core.mapping.graph_build.edge_paths import LinkCertainty
from vtslam_cli.core.mapping.graph_build.types import Evidence, GraphConfig, GraphInputs
from vtslam_cli.core.mapping.odometry_noise import WheelDrift
from vtslam_cli.core.mapping.pose_graph import PoseGraph
from vtslam_cli.core.mapping.view_pose import ViewPose
from vtslam_cli.core.simulation.odometry import OdometryNoise, wheel_noise

#: loop-closure candidates and the "passing close" rule look at the poses of each place's most
#: recent visits, at most this many (the search then costs the same after the hundredth visit)
_GATE_MEMBERS = 8


class MapState:
    """The mutable state of one build: variables, places, edges and the pose graph."""

    def __init__(self, inputs: GraphInputs, config: GraphConfig) -> None:
        self.inp = inputs
        self.conf = config
        self.raw = np.asarray(inputs.poses, dtype=np.float64)
        self.desc = np.asarray(inputs.descriptors, dtype=np.float32)
        self.gt_mode = inputs.pose_frame is PoseFrame.GT
        measured = inputs.compass is not None or inputs.view_pose is not None
        self.frame_evidence = config.evidence.resolved(measured) is Evidence.FRAMES
        self.rep = np.asarray(inputs.seg_representative, dtype=np.int64)
        self.keyframes = [np.asarray(k, dtype=np.int64) for k in inputs.seg_keyframes]
        self.dr = None if self.gt_mode else DeadReckoning.from_odometry(self.raw, MotionNoise(config.odometry_alpha))
        step = np.linalg.norm(np.diff(self.raw[:, :2], axis=0), axis=1)
        self.path_m = np.concatenate([[0.0], np.cumsum(step)])  # (N,) distance travelled up to each frame
        # frame evidence only: (S,) int64 frame arrays, and how far (m) each reaches from its representative
        self.evidence = [self._evidence_frames(k) for k in range(len(self.rep))] if self.frame_evidence else []
        self.extent_m = np.array([float(np.linalg.norm(relative(self.raw[self.rep[k]], self.raw[ev])[:, :2],
                                                       axis=1).max()) for k, ev in enumerate(self.evidence)])
        s = len(self.rep)
        self.pg = PoseGraph(kernel=config.robust_kernel, kernel_k=config.robust_k, solver=config.solver)
        self.var_pose = np.zeros((s, 3))  # current estimate of each added segment variable
        self.var_cov = np.zeros((s, 3, 3))  # world-frame covariance used for gating
        self.var_node = np.full(s, -1, dtype=np.int64)
        self.node_poses = np.zeros((s, 3))  # mean pose of each node's member variables
        self.node_sum = np.zeros((s, 4))  # per node: sums of x, y, cos θ, sin θ over its visits
        self.node_count = np.zeros(s)  # per node: number of visits
        self.checked_xy = np.zeros((s, 2))  # where each node was when last examined for rewiring
        self.n_vars = 0
        self.node_members: list[list[int]] = []  # segments of each node
        self.node_desc: list[np.ndarray] = []  # (m, D) keyframe descriptors of each node
        self.node_desc_frame: list[np.ndarray] = []  # (m,) frames of those descriptors
        self.edges: dict[tuple[int, int], EdgeKind] = {}
        self.adjacency: dict[int, set[int]] = {}
        self.decisions: list[Decision] = []
        self.loop_count = 0
        self.closures: list[tuple[int, int, np.ndarray]] = []  # accepted: frame new, frame old, new seen from old
        self.loop_yaw_rad = float("nan")  # heading from the images of the latest loop attempt (rad)
        self.loop_agreement = float("nan")  # and how well its two images lined up at that turn
        self.loop_view: ViewPose | None = None  # the latest loop attempt's pose measured from two views
        self.loop_frame_old = -1  # the older frame that attempt ties (the view check may pick a nearer one)
        self.loop_frame_new = -1  # and the newer (the view check may pick one that passed nearer)
        # frame evidence with views: per candidate node of the latest attempt, the frame pairs (new, old,
        # sequence similarity) whose views may be checked, the best-looking first
        self.pair_options: dict[int, list[tuple[int, int, float]]] = {}
        self.max_var_xy = 0.0  # largest xy variance among the variables (bounds the search radius)
        self._tree: tuple[cKDTree, np.ndarray] | None = None
        self.edge_arr = np.zeros((64, 2), dtype=np.int64)  # rows [0, n_edges) are the edges (u < v)
        self.edge_row: dict[tuple[int, int], int] = {}
        self.n_edges = 0
        # (S,) how far (m, raw odometry) each segment's frames reach from its representative
        self.seg_extent_m = np.array([float(np.linalg.norm(self.raw[int(a):int(b) + 1, :2] - self.raw[int(r), :2],
                                                           axis=1).max())
                                      for a, b, r in zip(inputs.seg_start, inputs.seg_end, self.rep, strict=True)])
        self._certainty: tuple[int, LinkCertainty] | None = None  # (loops it knows, the certainty)

    def _evidence_frames(self, seg: int) -> np.ndarray:
        """Frames of ``seg`` compared at frame level: one per ``evidence_spacing_m`` of travel, and the keyframes."""
        frames = np.arange(int(self.inp.seg_start[seg]), int(self.inp.seg_end[seg]) + 1)
        bins = np.floor((self.path_m[frames] - self.path_m[frames[0]]) / self.conf.evidence_spacing_m)
        _, first = np.unique(bins, return_index=True)
        return np.union1d(frames[first], self.keyframes[seg])

    # -- geometry ---------------------------------------------------------------------------------
    def rel_cov(self, a: int, b: int) -> np.ndarray:
        """Covariance of the raw relative motion from frame a to frame b (frame of a)."""
        if self.dr is None:
            return self.gt_cov
        return self.dr.relative_covariance(np.array([a]), np.array([b]))[0]

    @functools.cached_property
    def gt_cov(self) -> np.ndarray:
        """The covariance (3, 3) ground-truth poses are taken to have between any two frames."""
        c = self.conf
        return np.diag([c.gt_sigma_m**2, c.gt_sigma_m**2, c.gt_sigma_rad**2])

    def drift_cov(self, a: int, b: int) -> np.ndarray:
        """Covariance of the raw odometry's relative motion from frame a to frame b (a ≤ b, frame of a) under
        the odometry's own noise (:attr:`odometry_noise`): a wheel robot's drift, systematic part included,
        or the motion model's α where the odometry is the protocol's."""
        return self.drift_covs(np.array([a]), np.array([b]))[0]

    def drift_covs(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """:meth:`drift_cov` of many frame pairs at once: (Q, 3, 3) for ``a`` ≤ ``b`` (Q,)."""
        if self.wheel_drift is not None:
            return self.wheel_drift.relative_covariances(a, b)
        if self.dr is None:
            return np.tile(self.gt_cov, (np.size(a), 1, 1))
        return self.dr.relative_covariance(a, b)

    @functools.cached_property
    def segment_mean_desc(self) -> np.ndarray:
        """(S, D) unit mean descriptor of each segment's frames: what a place looks like as a whole."""
        start = np.asarray(self.inp.seg_start, dtype=np.int64)
        stop = np.asarray(self.inp.seg_end, dtype=np.int64) + 1
        means = np.array([self.desc[a:b].astype(np.float64).mean(axis=0) for a, b in zip(start, stop, strict=True)])
        norm = np.linalg.norm(means, axis=1, keepdims=True)
        return means / np.where(norm > 0, norm, 1.0)

    def place_similarity(self, seg: int, node: int) -> float:
        """How alike segment ``seg`` and place ``node`` look as wholes: the best cosine of their segments'
        mean descriptors over the place's visits."""
        members = np.asarray(self.node_members[node], dtype=np.int64)
        return float((self.segment_mean_desc[members] @ self.segment_mean_desc[seg]).max())

    @property
    def odometry_noise(self) -> OdometryNoise:
        """The noise level of the odometry: ``view_odometry_noise``, else the recording's, else a real robot's."""
        return self.conf.view_odometry_noise or self.inp.odometry_noise or OdometryNoise.REALISTIC

    def white_drift_cov(self, a: int, b: int) -> np.ndarray:
        """The part of :meth:`drift_cov` that white noise makes, which no calibration of the wheels removes
        (the motion model's α is all white)."""
        if self.wheel_drift is None:
            return self.rel_cov(a, b)
        return self.wheel_drift.white_covariance(a, b)

    @functools.cached_property
    def wheel_drift(self) -> WheelDrift | None:
        """The wheel model of the odometry's noise level, with what a calibration left of its systematic errors;
        None where the motion model's α is that model."""
        level = self.odometry_noise
        if self.dr is None or level is OdometryNoise.PROTOCOL:
            return None
        return WheelDrift(self.raw, wheel_noise(level), self.inp.odometry_systematic_cov)

    def segment_of(self, frames: np.ndarray) -> np.ndarray:
        """The segment of each of ``frames``: the last one to start at or before it."""
        starts = np.asarray(self.inp.seg_start)
        return np.clip(np.searchsorted(starts, frames, side="right") - 1, 0, len(starts) - 1)

    def frame_in_map(self, seg: int, frames: np.ndarray) -> np.ndarray:
        """Poses (F, 3) of ``frames`` of segment ``seg`` in the map, hung off its variable's estimate."""
        local = relative(self.raw[self.rep[seg]], self.raw[frames])
        return compose(np.broadcast_to(self.var_pose[seg], local.shape), local)

    def tree(self) -> tuple[cKDTree, np.ndarray]:
        """k-d tree over the poses of each node's ``_GATE_MEMBERS`` most recent visits, and their segments."""
        if self._tree is None:
            rows = np.array([m for members in self.node_members for m in members[-_GATE_MEMBERS:]], dtype=np.int64)
            self._tree = (cKDTree(self.var_pose[rows, :2].reshape(-1, 2)), rows)
        return self._tree

    def invalidate(self) -> None:
        self._tree = None

    def node_pose(self, node: int) -> np.ndarray:
        """Mean pose (3,) of the node's member variables (circular mean heading)."""
        return self.node_poses[node]

    def _contribution(self, rows: np.ndarray) -> np.ndarray:
        p = self.var_pose[rows]
        return np.column_stack([p[:, 0], p[:, 1], np.cos(p[:, 2]), np.sin(p[:, 2])])  # (R, 4)

    def join(self, seg: int, node: int) -> None:
        """Segment ``seg`` becomes a visit of ``node``: its pose enters the node's running mean."""
        self.var_node[seg] = node
        self.node_sum[node] += self._contribution(np.array([seg]))[0]
        self.node_count[node] += 1
        self._node_mean(np.array([node]))

    def move(self, rows: np.ndarray, poses: np.ndarray) -> None:
        """Segments ``rows`` have new poses (R, 3): update them and the means of their nodes."""
        before = self._contribution(rows)
        self.var_pose[rows] = poses
        nodes = self.var_node[rows]
        np.add.at(self.node_sum, nodes, self._contribution(rows) - before)
        self._node_mean(np.unique(nodes))

    def _node_mean(self, nodes: np.ndarray) -> None:
        sums = self.node_sum[nodes]
        self.node_poses[nodes, :2] = sums[:, :2] / self.node_count[nodes, None]
        self.node_poses[nodes, 2] = np.arctan2(sums[:, 3], sums[:, 2])

    def refresh_all_nodes(self) -> None:
        """Recompute every node's running mean from scratch (after a global optimisation)."""
        k = len(self.node_members)
        var = np.arange(self.n_vars)
        self.node_sum[:] = 0.0
        np.add.at(self.node_sum, self.var_node[var], self._contribution(var))
        self.node_count[:k] = np.bincount(self.var_node[var], minlength=k)
        self._node_mean(np.arange(k))

    # -- edges and rewiring -----------------------------------------------------------------------
    def add_edge(self, u: int, v: int, kind: EdgeKind) -> bool:
        if u == v:
            return False
        key = (min(u, v), max(u, v))
        if key in self.edges:
            return False
        self.edges[key] = kind
        self.adjacency.setdefault(u, set()).add(v)
        self.adjacency.setdefault(v, set()).add(u)
        if self.n_edges == len(self.edge_arr):
            self.edge_arr = np.vstack([self.edge_arr, np.zeros_like(self.edge_arr)])
        self.edge_arr[self.n_edges] = key
        self.edge_row[key] = self.n_edges
        self.n_edges += 1
        return True

    def remove_edge(self, u: int, v: int) -> None:
        key = (min(u, v), max(u, v))
        del self.edges[key]
        self.adjacency[u].discard(v)
        self.adjacency[v].discard(u)
        row, last = self.edge_row.pop(key), self.n_edges - 1
        if row != last:  # move the last edge into the freed row
            moved = (int(self.edge_arr[last, 0]), int(self.edge_arr[last, 1]))
            self.edge_arr[row] = moved
            self.edge_row[moved] = row
        self.n_edges = last

    def neighbours(self, node: int) -> list[tuple[int, EdgeKind]]:
        """Nodes linked to ``node`` (through the adjacency index kept next to the edge set)."""
        return [(v, self.edges[(min(node, v), max(node, v))]) for v in self.adjacency.get(node, ())]

    def rewire(self, node: int, dist_m: float) -> bool:
        """Split the nearest edge that ``node`` projects onto within ``dist_m`` (strictly inside it).

        The edges are tested together in one vectorised pass; their number is bounded by the size
        of the map (places and their links), not by the length of the recording.
        """
        if dist_m <= 0 or not self.n_edges:
            return False
        keys = self.edge_arr[: self.n_edges]
        keys = keys[(keys[:, 0] != node) & (keys[:, 1] != node)]
        p = self.node_poses[node, :2]
        a, b = self.node_poses[keys[:, 0], :2], self.node_poses[keys[:, 1], :2]  # (E, 2)
        ab = b - a
        length2 = np.einsum("ij,ij->i", ab, ab)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.einsum("ij,ij->i", p - a, ab) / length2
            d = np.linalg.norm(a + t[:, None] * ab - p, axis=1)
            detour = (np.linalg.norm(p - a, axis=1) + np.linalg.norm(b - p, axis=1)) / np.sqrt(length2)
        ok = (length2 > 1e-12) & (t > 0.0) & (t < 1.0) & (d < dist_m) & (detour <= self.conf.rewire_max_detour)
        if not ok.any():
            return False
        u, v = (int(k) for k in keys[np.flatnonzero(ok)[np.argmin(d[ok])]])
        self.remove_edge(u, v)
        self.add_edge(u, node, EdgeKind.REWIRED)
        self.add_edge(node, v, EdgeKind.REWIRED)
        return True

    # -- the online step --------------------------------------------------------------------------
    def add_variable(self, seg: int) -> None:
        rep = int(self.rep[seg])
        if seg == 0:
            self.var_pose[0] = self.raw[rep]
            self.var_cov[0] = np.zeros((3, 3))
            self.pg.add_pose(0, self.raw[rep])
        else:
            prev_rep = int(self.rep[seg - 1])
            rel = relative(self.raw[prev_rep], self.raw[rep])
            cov_rel = self.rel_cov(prev_rep, rep)
            prev_pose = self.var_pose[seg - 1]
            self.var_pose[seg] = compose(prev_pose, rel)
            c, s_ = math.cos(prev_pose[2]), math.sin(prev_pose[2])
            f = np.array([[1.0, 0.0, -s_ * rel[0] - c * rel[1]], [0.0, 1.0, c * rel[0] - s_ * rel[1]],
                          [0.0, 0.0, 1.0]])
            g = pose_rotation(prev_pose[2])
            self.var_cov[seg] = f @ self.var_cov[seg - 1] @ f.T + g @ cov_rel @ g.T
            self.pg.add_pose(seg, self.var_pose[seg])
            self.pg.add_odometry(seg - 1, seg, rel, cov_rel)
        self.n_vars = seg + 1
        self.max_var_xy = max(self.max_var_xy, float(np.linalg.eigvalsh(self.var_cov[seg][:2, :2]).max()))
