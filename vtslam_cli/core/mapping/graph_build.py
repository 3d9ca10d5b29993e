"""Online topological-map building: segments → places, loop closures, a pose graph, rewiring.

Segments arrive in time order. Each segment's representative frame is a candidate place. Existing
places that are geometrically compatible (Mahalanobis distance under the propagated covariance
with odometry poses; the node-fusion distance with ground-truth poses) are found through a k-d tree
of the visited place poses, ranked by the thesis's combined score (heading difference Δθ, visual
weight w = 0.5 (1 − Δθ/π), score = (1 − w)·distance + w·visual distance) and the best one is
accepted only with visual confirmation: the keyframes of both places must look alike, by a margin
over every other candidate. An accepted closure fuses the places (both keyframe sets kept), adds a
loop edge and a robust loop factor, and the GTSAM pose graph is re-optimised. Otherwise a new node
is linked to the previous one. The "passing close" rule links the current place to an existing one
the trajectory passes within ``passing_close_m`` of; rewiring splits an edge that a new place lies
close to. Every decision is logged with the numbers it was taken on.

What places are compared on (``evidence``): the keyframes of the places whose visits lie within the
gate (``segments``), or frame-level evidence (``frames``): frames every ``evidence_spacing_m`` of
travel of the new segment against those of every older segment nearby, previous place included,
only pairs facing the same way (a camera sees a place again only so), scored by a SeqSLAM-style
sequence similarity. On rendered COLD frames close same-facing revisits with ground-truth poses
that segments miss, but with odometry a gate wide enough for the drift lets frames of look-alike
places through (lower precision), and on the synthetic worlds, whose descriptors ignore heading,
they find fewer closures than segments: ``segments`` is the default.

The loop factor ties the matched pair of frames as taken from one spot. With a forward camera the pair
also faced the same way; a rotation-invariant panorama descriptor matches a revisit facing any way (on
rendered COLD 80–90 % of true panoramic revisit pairs face the opposite way), so then the inputs carry
``compass``: the pair's heading difference measured from the images (the visual compass of
:mod:`vtslam_cli.core.mapping.panorama`), which the factor is composed with, and how well the two images line up
at that turn — a closure whose pair lines up worse than ``min_compass_agreement`` is refused (the views
were not taken at one spot).

The pose graph has one variable per segment (the pose at its representative frame): a node that
fused several segments owns several variables, tied by loop factors, and its pose is their mean.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy.spatial import cKDTree

from vtslam_cli.core.geometry import compose, pose_rotation, relative, wrap_angle
from vtslam_cli.core.mapping.dead_reckoning import DeadReckoning, MotionNoise
from vtslam_cli.core.mapping.graph import Decision, DecisionKind, EdgeKind, Graph, PoseFrame, Trajectory
from vtslam_cli.core.mapping.pose_graph import LoopResidual, PoseGraph, RobustKernel, Solver
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.errors import ConfigError, ShapeError

__all__ = [
    "BuildResult",
    "Evidence",
    "GraphConfig",
    "GraphInputs",
    "LoopHeading",
    "PoseSource",
    "build_graph",
    "combined_score",
    "visual_similarity",
]


class Evidence(str, enum.Enum):
    """What a new place is compared on for a loop closure."""

    FRAMES = "frames"  # evidence frames of every older segment nearby, same-facing, sequence similarity
    SEGMENTS = "segments"  # keyframes of the places whose visits lie within the gate


class LoopHeading(str, enum.Enum):
    """Where a loop factor's heading difference between the matched frames comes from."""

    AUTO = "auto"  # panorama when the recording's images are 360° panoramas, else odometry
    ODOMETRY = "odometry"  # the matched frames faced the same way (a forward camera sees a place again so)
    PANORAMA = "panorama"  # measured from the two panoramas (visual compass)


class PoseSource(str, enum.Enum):
    """Which poses the map is built from."""

    AUTO = "auto"  # odometry when the recording has it, else ground truth
    ODOMETRY = "odometry"
    GT = "gt"


@dataclasses.dataclass(frozen=True)
class GraphConfig:
    """Hyperparameters of ``vtslam build-graph`` (section ``graph`` of configs/default.yaml)."""

    fusion_distance_m: float = 3.5
    rewire_distance_loop_m: float = 3.0
    rewire_distance_m: float = 2.5
    passing_close_m: float = 0.7
    rewire_max_detour: float = 1.2
    poses: PoseSource = PoseSource.AUTO
    odometry_alpha: tuple[float, float, float, float] = (0.025, 0.005, 0.01, 0.0025)
    gate_chi2: float = 9.21
    place_sigma_m: float = 1.0
    max_gate_radius_m: float = 10.0
    min_similarity: float = 0.92
    min_margin: float = 0.02
    rival_distance_m: float = 2.0
    min_revisit_path_m: float = 3.0
    position_scale_m: float = 1.0
    loop_sigma_m: float = 0.7
    loop_sigma_rad: float = 0.35
    robust_kernel: RobustKernel = RobustKernel.CAUCHY
    robust_k: float = 1.0
    min_loop_weight: float = 0.3
    gt_sigma_m: float = 0.05
    gt_sigma_rad: float = 0.02
    solver: Solver = Solver.WINDOW
    window_segments: int = 60
    evidence: Evidence = Evidence.SEGMENTS
    evidence_gate_m: float = 1.5
    evidence_spacing_m: float = 0.3
    evidence_max_dtheta_rad: float = 0.8
    sequence_frames: int = 11
    sequence_stride_frames: int = 2
    frame_min_similarity: float = 0.75
    loop_heading: LoopHeading = LoopHeading.AUTO
    min_compass_agreement: float = 0.36

    # complexity: one independent range check per field, read top to bottom like the YAML section
    def __post_init__(self) -> None:  # noqa: C901
        positive = ("fusion_distance_m", "gate_chi2", "place_sigma_m", "max_gate_radius_m", "position_scale_m",
                    "loop_sigma_m", "loop_sigma_rad", "robust_k", "gt_sigma_m", "gt_sigma_rad")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"graph.{name} must be > 0, got {getattr(self, name)}")
        for name in ("rewire_distance_loop_m", "rewire_distance_m", "passing_close_m", "rival_distance_m",
                     "min_revisit_path_m"):
            if getattr(self, name) < 0:
                raise ConfigError(f"graph.{name} must be >= 0, got {getattr(self, name)}")
        if self.evidence_gate_m <= 0 or self.evidence_spacing_m <= 0 or not 0 < self.evidence_max_dtheta_rad <= math.pi:
            raise ConfigError(f"graph.evidence_gate_m and evidence_spacing_m must be > 0, evidence_max_dtheta_rad in "
                             f"(0, π], got {self.evidence_gate_m}, {self.evidence_spacing_m}, "
                             f"{self.evidence_max_dtheta_rad}")
        if self.sequence_frames < 1 or self.sequence_frames % 2 == 0 or self.sequence_stride_frames < 1:
            raise ConfigError(f"graph.sequence_frames must be odd and >= 1, sequence_stride_frames >= 1, got "
                             f"{self.sequence_frames}, {self.sequence_stride_frames}")
        if not -1.0 <= self.min_compass_agreement <= 1.0:
            raise ConfigError(f"graph.min_compass_agreement must be within [-1, 1], got {self.min_compass_agreement}")
        if self.window_segments < 2:
            raise ConfigError(f"graph.window_segments must be >= 2, got {self.window_segments}")
        if self.rewire_max_detour < 1.0:
            raise ConfigError(f"graph.rewire_max_detour must be >= 1, got {self.rewire_max_detour}")
        if len(self.odometry_alpha) != 4 or any(a < 0 for a in self.odometry_alpha):
            raise ConfigError(f"graph.odometry_alpha must be four numbers >= 0, got {self.odometry_alpha}")


@dataclasses.dataclass(frozen=True)
class GraphInputs:
    """What the builder needs, as arrays over the N frames and S segments of one recording."""

    poses: np.ndarray  # (N, 3) raw poses (odometry or ground truth), x_m, y_m, theta_rad
    pose_frame: PoseFrame  # ODOMETRY or GT: which poses ``poses`` are
    descriptors: np.ndarray  # (N, D) float32 L2-normalised, one per frame
    seg_start: np.ndarray  # (S,) int64 first frame of each segment
    seg_end: np.ndarray  # (S,) int64 last frame (inclusive)
    seg_representative: np.ndarray  # (S,) int64
    seg_keyframes: tuple[np.ndarray, ...]  # (S,) int64 arrays of keyframes
    image_name: Sequence[str] = ()  # (N,) or empty
    gt: np.ndarray | None = None  # (N, 3) ground truth in the trajectory frame, NaN if unknown
    room: Sequence[str | None] = ()  # (N,) or empty
    category: Sequence[str | None] = ()  # (N,) or empty
    sequence: str = ""
    #: compass(a, b) of frames a, b: (heading of a's view minus b's in rad, agreement in [−1, 1] of the two
    #: images at that turn), measured from the images; None: the frames a loop factor ties faced the
    #: same way. Asked once per loop-closure attempt.
    compass: Callable[[int, int], tuple[float, float]] | None = None

    # complexity: one independent shape check per input array, each with its own message
    def __post_init__(self) -> None:  # noqa: C901
        n = len(self.poses)
        if np.shape(self.poses) != (n, 3) or not np.all(np.isfinite(self.poses)):
            raise ShapeError(f"poses must be finite (N, 3), got {np.shape(self.poses)}")
        if np.ndim(self.descriptors) != 2 or len(self.descriptors) != n:
            raise ShapeError(f"descriptors must be ({n}, D), got {np.shape(self.descriptors)}")
        s = len(self.seg_start)
        for name in ("seg_end", "seg_representative", "seg_keyframes"):
            if len(getattr(self, name)) != s:
                raise ShapeError(f"{name} has {len(getattr(self, name))} entries, expected {s} segments")
        if s == 0:
            raise ShapeError("there are no segments to build a graph from")
        start, end, rep = (np.asarray(a, dtype=np.int64) for a in (self.seg_start, self.seg_end,
                                                                     self.seg_representative))
        if np.any(start > end) or np.any(rep < start) or np.any(rep > end) or start.min() < 0 or end.max() >= n:
            raise ShapeError(f"segments must satisfy 0 <= start <= representative <= end < {n}")
        if s > 1 and np.any(np.diff(start) <= 0):
            raise ShapeError("segments must be in time order")
        for k, kf in enumerate(self.seg_keyframes):
            kf = np.asarray(kf)
            if len(kf) == 0 or kf.min() < start[k] or kf.max() > end[k]:
                raise ShapeError(f"segment {k}: keyframes must be non-empty and inside [{start[k]}, {end[k]}]")
        for name in ("image_name", "room", "category"):
            if len(getattr(self, name)) not in (0, n):
                raise ShapeError(f"{name} has {len(getattr(self, name))} entries, expected 0 or {n}")
        if self.gt is not None and np.shape(self.gt) != (n, 3):
            raise ShapeError(f"gt must be ({n}, 3), got {np.shape(self.gt)}")


@dataclasses.dataclass(frozen=True)
class BuildResult:
    """The map, the decision log and the per-frame trajectory, plus headline counts."""

    graph: Graph
    decisions: list[Decision]
    trajectory: Trajectory
    segment_node: np.ndarray  # (S,) node id of each segment
    segment_pose_raw: np.ndarray  # (S, 3) representative poses before optimisation
    segment_pose_opt: np.ndarray  # (S, 3) after optimisation
    loop_weights: np.ndarray  # (L,) robust weight of each loop factor at the solution
    loop_closures: int


def visual_similarity(query: np.ndarray, place: np.ndarray) -> tuple[float, int, int]:
    """How alike two places look: mean over the query keyframes of their best cosine match.

    Args:
        query: (k, D) L2-normalised keyframe descriptors of the new place.
        place: (m, D) L2-normalised keyframe descriptors of an existing place.
    Returns:
        (similarity in [−1, 1], row of the best-matching query keyframe, row of its match in ``place``).
    """
    sims = query @ place.T  # (k, m)
    best_per_query = sims.max(axis=1)
    i, j = np.unravel_index(int(np.argmax(sims)), sims.shape)
    return float(best_per_query.mean()), int(i), int(j)


def combined_score(dist: np.ndarray | float, similarity: np.ndarray | float, dtheta_rad: np.ndarray | float,
                   position_scale_m: float = 1.0) -> np.ndarray | float:
    """The thesis's ranking (eq. 3–5): w = 0.5 (1 − Δθ/π), score = (1 − w)·distance + w·(1 − similarity).

    ``dtheta_rad`` is wrapped into [0, π] first, so headings of 179° and −179° differ by 2°.
    """
    dtheta = np.abs(wrap_angle(np.asarray(dtheta_rad, dtype=float)))  # in [0, π]
    w = 0.5 * (1.0 - dtheta / np.pi)
    score = (1.0 - w) * (np.asarray(dist, float) / position_scale_m) + w * (1.0 - np.asarray(similarity, float))
    return float(score) if np.ndim(score) == 0 else score


#: a candidate place is compared on this many of its most recent keyframes (all are kept in the
#: map); bounds the cost of a comparison for places visited very often.
_MATCH_KEYFRAMES = 30

#: loop-closure candidates and the "passing close" rule look at the poses of each place's most
#: recent visits, at most this many (the search then costs the same after the hundredth visit)
_GATE_MEMBERS = 8

#: after a closure a node of the loop is examined for rewiring again once the optimisation has
#: moved it this far (m) since it was last examined; unmoved nodes would give the same answer.
_REWIRE_MOVE_M = 0.2


class _Builder:
    """The mutable state of one build; :func:`build_graph` is its only user."""

    def __init__(self, inputs: GraphInputs, config: GraphConfig) -> None:
        self.inp = inputs
        self.conf = config
        self.raw = np.asarray(inputs.poses, dtype=np.float64)
        self.desc = np.asarray(inputs.descriptors, dtype=np.float32)
        self.gt_mode = inputs.pose_frame is PoseFrame.GT
        self.frame_evidence = config.evidence is Evidence.FRAMES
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
        self.loop_yaw_rad = float("nan")  # heading from the images of the latest loop attempt (rad)
        self.loop_agreement = float("nan")  # and how well its two images lined up at that turn
        self.max_var_xy = 0.0  # largest xy variance among the variables (bounds the search radius)
        self._tree: tuple[cKDTree, np.ndarray] | None = None
        self.edge_arr = np.zeros((64, 2), dtype=np.int64)  # rows [0, n_edges) are the edges (u < v)
        self.edge_row: dict[tuple[int, int], int] = {}
        self.n_edges = 0

    def _evidence_frames(self, seg: int) -> np.ndarray:
        """Frames of ``seg`` compared at frame level: one per ``evidence_spacing_m`` of travel, and the keyframes."""
        frames = np.arange(int(self.inp.seg_start[seg]), int(self.inp.seg_end[seg]) + 1)
        bins = np.floor((self.path_m[frames] - self.path_m[frames[0]]) / self.conf.evidence_spacing_m)
        _, first = np.unique(bins, return_index=True)
        return np.union1d(frames[first], self.keyframes[seg])

    def sequence_similarity(self, query: np.ndarray, other: np.ndarray) -> np.ndarray:
        """SeqSLAM-style similarity (Q, E): mean cosine of the frames around each pair, stepped together.

        Frames ``query[i] + k·stride`` and ``other[j] + k·stride`` are compared for the
        ``sequence_frames`` offsets k centred on 0 (clipped to the recording), so a pair scores high
        only when the views before and after it agree as well.
        """
        conf = self.conf
        half = conf.sequence_frames // 2
        n = len(self.desc)
        total = np.zeros((len(query), len(other)))
        for k in range(-half, half + 1):
            qa = np.clip(query + k * conf.sequence_stride_frames, 0, n - 1)
            ob = np.clip(other + k * conf.sequence_stride_frames, 0, n - 1)
            total += self.desc[qa] @ self.desc[ob].T
        return total / (2 * half + 1)

    # -- geometry ---------------------------------------------------------------------------------
    def rel_cov(self, a: int, b: int) -> np.ndarray:
        """Covariance of the raw relative motion from frame a to frame b (frame of a)."""
        if self.dr is None:
            c = self.conf
            return np.diag([c.gt_sigma_m**2, c.gt_sigma_m**2, c.gt_sigma_rad**2])
        return self.dr.relative_covariance(np.array([a]), np.array([b]))[0]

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

    def gate_radius_m(self, seg: int, gt_radius_m: float) -> float:
        """Search radius (m) around ``seg``: ``gt_radius_m`` with ground-truth poses, else the chi-square
        gate on its own and the largest node position variance plus the place spread, capped."""
        conf = self.conf
        if self.gt_mode:
            return gt_radius_m
        own = float(np.linalg.eigvalsh(self.var_cov[seg][:2, :2]).max())
        return min(conf.max_gate_radius_m,
                   math.sqrt(conf.gate_chi2 * (own + self.max_var_xy + conf.place_sigma_m**2)))

    def candidates(self, seg: int, exclude: set[int]) -> list[tuple[int, int, float, float]]:
        """Gated candidates: (node, best member variable, Mahalanobis distance or NaN, distance_m)."""
        conf = self.conf
        p = self.var_pose[seg]
        radius = self.gate_radius_m(seg, conf.fusion_distance_m)
        tree, indexed = self.tree()
        rows = indexed[np.asarray(tree.query_ball_point(p[:2], radius), dtype=np.int64)]
        nodes = self.var_node[rows]
        away_m = self.path_m[self.inp.seg_start[seg]] - self.path_m[np.asarray(self.inp.seg_end)[rows]]
        keep = (rows != seg) & (nodes >= 0) & ~np.isin(nodes, list(exclude)) & (away_m >= conf.min_revisit_path_m)
        rows, nodes = rows[keep], nodes[keep]
        e = self.var_pose[rows, :2] - p[:2]  # (M, 2)
        dist = np.hypot(e[:, 0], e[:, 1])
        if self.gt_mode:
            keep = dist <= conf.fusion_distance_m
            key, maha = dist, np.full(len(rows), np.nan)
        else:
            cov = self.gate_covariance(seg, rows)
            det = cov[:, 0, 0] * cov[:, 1, 1] - cov[:, 0, 1] * cov[:, 1, 0]
            ex, ey = e[:, 0], e[:, 1]
            d2 = (cov[:, 1, 1] * ex**2 - 2 * cov[:, 0, 1] * ex * ey + cov[:, 0, 0] * ey**2) / det
            keep = d2 <= conf.gate_chi2
            key, maha = d2, np.sqrt(np.maximum(d2, 0.0))
        rows, nodes, key, maha, dist = rows[keep], nodes[keep], key[keep], maha[keep], dist[keep]
        order = np.lexsort((key, nodes))  # per node, the closest member variable first
        first = np.ones(len(order), dtype=bool)
        first[1:] = nodes[order][1:] != nodes[order][:-1]
        pick = order[first]
        return [(int(nodes[i]), int(rows[i]), float(maha[i]), float(dist[i])) for i in pick]

    def gate_covariance(self, seg: int, rows: np.ndarray) -> np.ndarray:
        """Covariance (M, 2, 2) of the position difference between segment ``seg`` and variables ``rows``.

        Two upper bounds on the true relative covariance, whichever is tighter: the sum of both
        marginals (ignores that they are positively correlated — loose for a place seen shortly
        before), and the odometry chain between the two visits (ignores the closures in between —
        loose for a place seen long ago). The spread of one place's visits is added to both.
        """
        spread = self.conf.place_sigma_m**2 * np.eye(2)
        summed = self.var_cov[seg][None, :2, :2] + self.var_cov[rows, :2, :2]
        if self.dr is None or not len(rows):
            return summed + spread
        chain = self.dr.relative_covariance(self.rep[rows], np.full(len(rows), self.rep[seg]))[:, :2, :2]
        c, s_ = np.cos(self.var_pose[rows, 2]), np.sin(self.var_pose[rows, 2])
        rot = np.stack([np.stack([c, -s_], axis=1), np.stack([s_, c], axis=1)], axis=1)  # (M, 2, 2) map ← frame
        chain = rot @ chain @ np.transpose(rot, (0, 2, 1))
        tighter = np.trace(chain, axis1=1, axis2=2) < np.trace(summed, axis1=1, axis2=2)
        return np.where(tighter[:, None, None], chain, summed) + spread

    def score(self, seg: int, query: np.ndarray, found: list[tuple[int, int, float, float]]
              ) -> list[tuple[float, int, int, float, float, float, int, int]]:
        """Visual similarity and combined score of each gated candidate, best score first.

        Rows: (score, node, member variable, Mahalanobis, distance_m, similarity, best-matching
        frame of the new place, its match in the candidate). All candidates are compared in one
        matrix product, each on its ``_MATCH_KEYFRAMES`` most recent keyframes.
        """
        if not found:
            return []
        desc = [self.node_desc[node][-_MATCH_KEYFRAMES:] for node, *_ in found]
        frames = [self.node_desc_frame[node][-_MATCH_KEYFRAMES:] for node, *_ in found]
        starts = np.cumsum([0] + [len(d) for d in desc[:-1]])
        sims = query @ np.vstack(desc).T  # (k, M) over every candidate's keyframes
        best_per_query = np.maximum.reduceat(sims, starts, axis=1)  # (k, C)
        similarity = best_per_query.mean(axis=0)  # (C,)
        rows_var = np.array([var for _, var, _, _ in found])
        dist = np.array([d for *_, d in found])
        score = combined_score(dist, similarity, self.var_pose[seg, 2] - self.var_pose[rows_var, 2],
                               self.conf.position_scale_m)
        kf = self.keyframes[seg]
        out = []
        for c, (node, var, maha, d) in enumerate(found):
            block = sims[:, starts[c]: starts[c] + len(desc[c])]
            i, j = np.unravel_index(int(np.argmax(block)), block.shape)
            out.append((float(score[c]), node, var, maha, d, float(similarity[c]), int(kf[i]), int(frames[c][j])))
        out.sort(key=lambda row: (row[0], row[1]))
        return out

    def frame_candidates(self, seg: int) -> list[tuple[float, int, int, float, float, float, int, int]]:
        """Candidates from frame-level evidence, one row per node, in the rows of :meth:`score`.

        Every evidence frame of the new segment is compared with the evidence frames of older
        segments nearby: a pair counts when the robot travelled ``min_revisit_path_m`` between the
        two frames (the previous place too, when the robot left it and came back), the frames'
        positions pass the gate (Mahalanobis under the segments' gate covariance;
        ``evidence_gate_m`` with ground-truth poses) and their headings differ by at most
        ``evidence_max_dtheta_rad`` (a camera sees a place again only facing the same way). Each
        node keeps its pair of highest sequence similarity.
        """
        conf = self.conf
        query = self.evidence[seg]
        q_pose = self.frame_in_map(seg, query)  # (Q, 3)
        radius = self.gate_radius_m(seg, conf.evidence_gate_m)
        tree, indexed = self.tree()
        reach = radius + self.extent_m[seg] + float(self.extent_m[:seg].max(initial=0.0))
        rows = np.unique(indexed[np.asarray(tree.query_ball_point(self.var_pose[seg, :2], reach), dtype=np.int64)])
        rows = rows[(rows < seg) & (self.var_node[rows] >= 0)]
        if not len(rows):
            return []
        other = np.concatenate([self.evidence[t] for t in rows])  # (E,)
        other_row = np.concatenate([np.full(len(self.evidence[t]), i) for i, t in enumerate(rows)])
        o_pose = np.vstack([self.frame_in_map(int(t), self.evidence[t]) for t in rows])  # (E, 3)
        e = o_pose[None, :, :2] - q_pose[:, None, :2]  # (Q, E, 2)
        dist = np.hypot(e[..., 0], e[..., 1])
        dtheta = np.abs(wrap_angle(q_pose[:, None, 2] - o_pose[None, :, 2]))
        away = self.path_m[query][:, None] - self.path_m[other][None, :]
        ok = (away >= conf.min_revisit_path_m) & (dtheta <= conf.evidence_max_dtheta_rad)
        if self.gt_mode:
            maha = np.full(dist.shape, np.nan)
            ok &= dist <= conf.evidence_gate_m
        else:
            cov = self.gate_covariance(seg, rows)[other_row]  # (E, 2, 2)
            det = cov[:, 0, 0] * cov[:, 1, 1] - cov[:, 0, 1] * cov[:, 1, 0]
            d2 = (cov[None, :, 1, 1] * e[..., 0] ** 2 - 2 * cov[None, :, 0, 1] * e[..., 0] * e[..., 1]
                  + cov[None, :, 0, 0] * e[..., 1] ** 2) / det[None]
            ok &= d2 <= conf.gate_chi2
            maha = np.sqrt(np.maximum(d2, 0.0))
        qi, ei = np.nonzero(ok)
        if not len(qi):
            return []
        cols = np.unique(ei)
        sims = np.full(dist.shape, -np.inf)
        sims[:, cols] = self.sequence_similarity(query, other[cols])
        sim = sims[qi, ei]
        nodes = self.var_node[rows[other_row[ei]]]
        order = np.lexsort((-sim, nodes))  # per node, the most similar pair first
        first = np.ones(len(order), dtype=bool)
        first[1:] = nodes[order][1:] != nodes[order][:-1]
        out = []
        for i in order[first].tolist():
            q, o = int(qi[i]), int(ei[i])
            score = float(combined_score(dist[q, o], sim[i], dtheta[q, o], conf.position_scale_m))
            out.append((score, int(nodes[i]), int(rows[other_row[o]]), float(maha[q, o]), float(dist[q, o]),
                        float(sim[i]), int(query[q]), int(other[o])))
        out.sort(key=lambda row: (row[0], row[1]))
        return out

    def step(self, seg: int) -> None:
        conf = self.conf
        self.add_variable(seg)
        kf = self.keyframes[seg]
        query = self.desc[kf]  # (k, D)
        if seg == 0:
            self.new_node(seg)
            self.decisions.append(Decision(seg, 0, (), -1, float("nan"), float("nan"), float("nan"), False,
                                           DecisionKind.FIRST, "first place of the map"))
            self.passing_close(seg)
            return
        prev_node = int(self.var_node[seg - 1])
        if self.frame_evidence:
            scored = self.frame_candidates(seg)
            min_similarity = conf.frame_min_similarity
        else:
            scored = self.score(seg, query, self.candidates(seg, exclude={prev_node}))
            min_similarity = conf.min_similarity
        if not scored:
            node = self.new_node(seg)
            self.add_edge(prev_node, node, EdgeKind.SEQUENTIAL)
            self.rewire(node, conf.rewire_distance_m)
            gate_m = conf.evidence_gate_m if self.frame_evidence else conf.fusion_distance_m
            gate = f"{gate_m:.2f} m" if self.gt_mode else f"χ² {conf.gate_chi2:.2f}"
            what = "no same-facing frame" if self.frame_evidence else "no place"
            self.decisions.append(Decision(seg, node, (), -1, float("nan"), float("nan"), float("nan"), False,
                                           DecisionKind.NEW, f"{what} within the gate ({gate}); new place"))
            self.passing_close(seg)
            return
        passing = [row for row in scored if row[5] >= min_similarity]
        chosen = passing[0] if passing else max(scored, key=lambda row: row[5])
        _, best, var, maha, dist, sim, frame_new, frame_old = chosen
        near = {best} | {v for v, _ in self.neighbours(best)}
        best_xy = self.node_pose(best)[:2]
        rivals = [row for row in scored if row[1] not in near
                  and float(np.linalg.norm(self.node_pose(row[1])[:2] - best_xy)) > conf.rival_distance_m]
        rival_sim = max((row[5] for row in rivals), default=float("nan"))
        margin = sim - rival_sim if rivals else float("nan")  # NaN: no rival to be confused with
        cand = tuple(row[1] for row in scored)
        numbers = dict(
            distance_m=dist,
            candidate_mahalanobis=tuple(row[3] for row in scored),
            candidate_similarity=tuple(row[5] for row in scored),
            candidate_score=tuple(row[0] for row in scored),
            frame_new=int(frame_new), frame_old=int(frame_old),
        )
        if not passing:
            reason = (f"no candidate looks alike: best similarity {sim:.3f} (node {best}) < "
                      f"{min_similarity:.3f}")
        elif rivals and margin < conf.min_margin:
            rival = max(rivals, key=lambda row: row[5])[1]
            reason = (f"ambiguous: similarity {sim:.3f} to node {best} is only {margin:.3f} above node {rival} "
                      f"(< margin {conf.min_margin:.3f})")
        elif (agreement := self.compass_check(frame_new, frame_old)) < conf.min_compass_agreement:
            reason = (f"frames {frame_new} and {frame_old} (similarity {sim:.3f} to node {best}) were not taken at "
                      f"one spot: their panoramas line up at no turn (compass agreement {agreement:.2f} < "
                      f"{conf.min_compass_agreement:.2f})")
        elif (rejected := self.close_loop(seg, best, var, frame_new, frame_old, prev_node)) is not None:
            reason = (f"loop with node {best} (similarity {sim:.3f}) rejected by the pose graph: its factor keeps "
                      f"robust weight {rejected.weight:.2f} < {conf.min_loop_weight:.2f} (residual "
                      f"{rejected.residual:.1f} σ){self.heading_note()}")
        else:
            over = (f"margin {margin:.3f} >= {conf.min_margin:.3f} over node {max(rivals, key=lambda r: r[5])[1]}"
                    if rivals else "no rival")
            why = (f"loop closed with node {best}: similarity {sim:.3f} >= {min_similarity:.3f}, {over}, "
                   f"distance {dist:.2f} m")
            if not self.gt_mode:
                why += f", Mahalanobis {maha:.2f}"
            why += self.heading_note()
            self.decisions.append(Decision(seg, best, cand, best, maha, sim, margin, True, DecisionKind.LOOP, why,
                                           **numbers))
            self.passing_close(seg)
            return
        node = self.new_node(seg)
        self.add_edge(prev_node, node, EdgeKind.SEQUENTIAL)
        self.rewire(node, conf.rewire_distance_m)
        self.decisions.append(Decision(seg, node, cand, best, maha, sim, margin, False, DecisionKind.NEW,
                                       reason + "; new place", **numbers))
        self.passing_close(seg)

    def new_node(self, seg: int) -> int:
        node = len(self.node_members)
        self.node_members.append([seg])
        self.node_desc.append(self.desc[self.keyframes[seg]])
        self.node_desc_frame.append(self.keyframes[seg])
        self.join(seg, node)
        self.checked_xy[node] = self.var_pose[seg, :2]
        self.invalidate()
        return node

    def compass_check(self, frame_new: int, frame_old: int) -> float:
        """Ask the inputs' compass about the pair: keeps the turn for the loop factor, returns the agreement.

        NaN without a compass (a NaN agreement passes every threshold check).
        """
        self.loop_yaw_rad = self.loop_agreement = float("nan")
        if self.inp.compass is None:
            return float("nan")
        yaw_rad, agreement = (float(v) for v in self.inp.compass(int(frame_new), int(frame_old)))
        if not (math.isfinite(yaw_rad) and math.isfinite(agreement)):
            raise ShapeError(f"compass({frame_new}, {frame_old}) must give a finite turn (rad) and agreement, got "
                             f"{yaw_rad}, {agreement}")
        self.loop_yaw_rad, self.loop_agreement = yaw_rad, agreement
        return agreement

    def heading_note(self) -> str:
        """The latest loop attempt's heading from the images, for its decision's reason ("" without one)."""
        if math.isnan(self.loop_yaw_rad):
            return ""
        return (f", heading from the images {math.degrees(self.loop_yaw_rad):+.0f}° (compass agreement "
                f"{self.loop_agreement:.2f})")

    def loop_measurement(self, seg: int, member: int, frame_new: int, frame_old: int) -> np.ndarray:
        """Pose (3,) of ``seg``'s variable seen from ``member``'s, if the best-matching keyframes
        ``frame_new`` and ``frame_old`` were taken from one spot (raw poses within each segment).

        The two frames faced the same way, unless the inputs carry a ``compass``: then ``frame_new``'s
        view is turned from ``frame_old``'s by what :meth:`compass_check` measured.
        """
        offset_old = relative(self.raw[self.rep[member]], self.raw[frame_old])
        offset_new = relative(self.raw[self.rep[seg]], self.raw[frame_new])
        turned = (offset_old if self.inp.compass is None  # frame_new's pose seen from member's
                  else compose(offset_old, np.array([0.0, 0.0, self.loop_yaw_rad])))
        return compose(turned, relative(offset_new, np.zeros(3)))

    def close_loop(self, seg: int, node: int, var: int, frame_new: int, frame_old: int,
                   prev_node: int) -> LoopResidual | None:
        """Fuse segment ``seg`` into ``node`` and constrain it to the visit seen in ``frame_old``.

        The loop factor is added and the graph optimised first; if the optimised graph still
        gives the factor less robust weight than ``min_loop_weight`` (odometry and the other loops
        disagree with it), the factor is taken out again, the poses are put back and nothing is
        fused — the rejected factor's residual is returned. ``None`` means the closure stands.
        """
        conf = self.conf
        member = next(m for m in self.node_members[node]
                      if self.inp.seg_start[m] <= frame_old <= self.inp.seg_end[m])
        if self.gt_mode and self.frame_evidence:  # the frame gate placed the pair; ground truth says where
            rel = relative(self.raw[self.rep[member]], self.raw[self.rep[seg]])
        else:
            rel = self.loop_measurement(seg, member, frame_new, frame_old)
        cov = (np.diag([conf.loop_sigma_m**2, conf.loop_sigma_m**2, conf.loop_sigma_rad**2])
               + self.rel_cov(min(self.rep[member], frame_old), max(self.rep[member], frame_old))
               + self.rel_cov(min(self.rep[seg], frame_new), max(self.rep[seg], frame_new)))
        window = np.arange(max(0, seg - conf.window_segments + 1), seg + 1)
        moved_rows = window if conf.solver is Solver.WINDOW else np.arange(self.n_vars)
        self.pg.update()  # the new segment's variable joins the graph at its predicted pose
        saved = {int(k): self.pg.pose(int(k)) for k in moved_rows}
        fid = self.pg.add_loop(member, seg, rel, cov)
        self.pg.update(free=window)
        check = self.pg.loop_weight(fid)
        if check.weight < conf.min_loop_weight:
            self.pg.remove_loop(fid, restore=saved)
            return check
        self.node_members[node].append(seg)
        self.node_desc[node] = np.vstack([self.node_desc[node], self.desc[self.keyframes[seg]]])
        self.node_desc_frame[node] = np.concatenate([self.node_desc_frame[node], self.keyframes[seg]])
        self.join(seg, node)
        self.loop_count += 1
        self.add_edge(prev_node, node, EdgeKind.LOOP)
        self.move(moved_rows, np.array([self.pg.pose(int(k)) for k in moved_rows]))
        if not self.gt_mode:  # now known through the visit it matched, as well as through odometry
            rot = pose_rotation(float(self.var_pose[member, 2]))
            via_loop = self.var_cov[member] + rot @ cov @ rot.T
            if np.trace(via_loop) < np.trace(self.var_cov[seg]):
                self.var_cov[seg] = via_loop
        self.invalidate()
        loop_nodes = np.unique(self.var_node[moved_rows[moved_rows >= min(var, member)]])
        moved = np.linalg.norm(self.node_poses[loop_nodes, :2] - self.checked_xy[loop_nodes], axis=1)
        for other in loop_nodes[(moved > _REWIRE_MOVE_M) & (loop_nodes != node)].tolist():
            self.checked_xy[other] = self.node_poses[other, :2]
            self.rewire(other, conf.rewire_distance_loop_m)
        return None

    def passing_close(self, seg: int) -> None:
        """Link the segment's place to existing places its frames pass within ``passing_close_m`` of."""
        conf = self.conf
        if conf.passing_close_m <= 0 or self.n_vars < 2:
            return
        frames = np.arange(int(self.inp.seg_start[seg]), int(self.inp.seg_end[seg]) + 1)
        xy = self.frame_in_map(seg, frames)[:, :2]
        here = int(self.var_node[seg])
        previous = int(self.var_node[seg - 1]) if seg > 0 else -1
        tree, indexed = self.tree()
        near = tree.query_ball_point(xy, conf.passing_close_m)
        found = [np.asarray(r, dtype=np.int64) for r in near if len(r)]
        if not found:
            return
        nodes = np.unique(self.var_node[indexed[np.unique(np.concatenate(found))]])
        for node in nodes[(nodes != here) & (nodes != previous) & (nodes >= 0)].tolist():
            self.add_edge(here, node, EdgeKind.PROXIMITY)

    # -- the result -------------------------------------------------------------------------------
    def finish(self) -> BuildResult:
        inp = self.inp
        raw_seg = self.raw[self.rep].copy()
        self.pg.optimise()
        keys = list(range(self.n_vars))
        self.var_pose[: self.n_vars] = self.pg.poses(keys)
        self.refresh_all_nodes()
        k = len(self.node_members)
        pose = self.node_poses[:k].copy()
        cov = self.pg.joint_world_covariances([members[-1] for members in self.node_members]).reshape(k, 3, 3)
        n_frames = len(self.raw)
        gt = np.full((n_frames, 3), np.nan) if inp.gt is None else np.asarray(inp.gt, dtype=np.float64)
        gt_xy = np.array([np.nanmean(gt[self.rep[m], :2], axis=0) if np.isfinite(gt[self.rep[m], :2]).any()
                          else np.full(2, np.nan) for m in self.node_members]).reshape(k, 2)
        frame_seg = _frame_segments(np.asarray(inp.seg_start), np.asarray(inp.seg_end), n_frames)
        frame_node = np.where(frame_seg >= 0, self.var_node[np.maximum(frame_seg, 0)], -1)
        room, category = _majority_labels(frame_node, k, inp.room, inp.category)
        keyframes = tuple(tuple(int(f) for f in np.sort(self.node_desc_frame[n])) for n in range(k))
        names = list(inp.image_name)
        images = tuple(tuple(names[f] for f in kf) if names else () for kf in keyframes)
        if not names:
            images = tuple(("",) * len(kf) for kf in keyframes)
        desc_frame = np.concatenate(self.node_desc_frame) if k else np.zeros(0, np.int64)
        desc_node = np.concatenate([np.full(len(f), n) for n, f in enumerate(self.node_desc_frame)])
        edge_keys = sorted(self.edges, key=lambda e: (e[1], e[0]))
        eu = np.array([e[0] for e in edge_keys], dtype=np.int64)
        ev = np.array([e[1] for e in edge_keys], dtype=np.int64)
        length = np.linalg.norm(pose[eu, :2] - pose[ev, :2], axis=1) if len(eu) else np.zeros(0)
        graph = Graph(
            node_id=np.arange(k), pose=pose, cov=cov, keyframes=keyframes, keyframe_images=images,
            segments=tuple(tuple(m) for m in self.node_members), gt_xy=gt_xy, room=room, category=category,
            edge_u=eu, edge_v=ev, edge_kind=tuple(self.edges[e] for e in edge_keys), edge_length_m=length,
            descriptors=self.desc[desc_frame], descriptor_node=desc_node, descriptor_frame=desc_frame,
            pose_frame=inp.pose_frame, sequence=inp.sequence,
        )
        opt = _hang_frames(self.raw, self.rep, self.var_pose[: self.n_vars])
        trajectory = Trajectory(np.arange(n_frames), self.raw.copy(), opt, gt, frame_node)
        weights = np.array([r.weight for r in self.pg.loop_residuals()])
        return BuildResult(graph, self.decisions, trajectory, self.var_node.copy(), raw_seg,
                           self.var_pose.copy(), weights, self.loop_count)


def _frame_segments(start: np.ndarray, end: np.ndarray, n: int) -> np.ndarray:
    """Segment of each frame (N,), -1 for frames no segment covers."""
    frames = np.arange(n)
    idx = np.searchsorted(start, frames, side="right") - 1
    inside = (idx >= 0) & (frames <= end[np.maximum(idx, 0)])
    return np.where(inside, idx, -1)


def _majority_labels(frame_node: np.ndarray, k: int, room: Sequence[str | None],
                     category: Sequence[str | None]) -> tuple[tuple[str | None, ...], tuple[str | None, ...]]:
    """Majority ground-truth room instance over each node's frames, and that room's category."""
    if not len(room):
        return (None,) * k, (None,) * k
    counts: list[dict[str, int]] = [{} for _ in range(k)]
    cat_of: dict[str, str | None] = {}
    for node, r, c in zip(frame_node.tolist(), room, category if len(category) else [None] * len(room),
                          strict=True):
        if node < 0 or r is None:
            continue
        counts[node][r] = counts[node].get(r, 0) + 1
        cat_of.setdefault(r, c)
    rooms = tuple(max(sorted(c), key=c.__getitem__) if c else None for c in counts)
    return rooms, tuple(cat_of.get(r) if r is not None else None for r in rooms)


def _hang_frames(raw: np.ndarray, rep: np.ndarray, var_pose: np.ndarray) -> np.ndarray:
    """Per-frame optimised poses (N, 3): raw poses moved by a correction interpolated between representatives.

    Each segment variable defines the rigid correction C_s = opt_s ∘ raw_s⁻¹ (rotation dθ, translation t)
    that moves its representative from the raw to the optimised pose; frames between two
    representatives take the linear blend of the two corrections, frames outside take the nearest.
    """
    dtheta = np.unwrap(wrap_angle(var_pose[:, 2] - raw[rep, 2]))  # (S,)
    c, s = np.cos(dtheta), np.sin(dtheta)
    rx, ry = raw[rep, 0], raw[rep, 1]
    tx = var_pose[:, 0] - (c * rx - s * ry)
    ty = var_pose[:, 1] - (s * rx + c * ry)
    frames = np.arange(len(raw))
    order = np.argsort(rep, kind="stable")
    rep_sorted = rep[order].astype(float)
    th = np.interp(frames, rep_sorted, dtheta[order])
    tx_f, ty_f = np.interp(frames, rep_sorted, tx[order]), np.interp(frames, rep_sorted, ty[order])
    cf, sf = np.cos(th), np.sin(th)
    x = cf * raw[:, 0] - sf * raw[:, 1] + tx_f
    y = sf * raw[:, 0] + cf * raw[:, 1] + ty_f
    return np.column_stack([x, y, np.asarray(wrap_angle(raw[:, 2] + th))])


def build_graph(inputs: GraphInputs, config: GraphConfig, progress: ProgressFn | None = None) -> BuildResult:
    """Build the topological map of one recording online over its segments.

    Args:
        inputs: poses, descriptors and segments of the recording (see :class:`GraphInputs`).
        config: the ``graph`` configuration.
        progress: called as ``progress(done_segments, total_segments)``.
    Returns:
        The graph (poses in ``inputs.pose_frame``), one decision per segment and the trajectory.
    """
    if inputs.pose_frame not in (PoseFrame.ODOMETRY, PoseFrame.GT):
        raise ShapeError(f"build_graph needs odometry or gt poses, got {inputs.pose_frame.value}")
    report = progress or no_progress
    builder = _Builder(inputs, config)
    total = len(inputs.seg_start)
    every = max(1, total // 200)
    for seg in range(total):
        builder.step(seg)
        if (seg + 1) % every == 0 or seg + 1 == total:
            report(seg + 1, total, f"{len(builder.node_members)} places, {builder.loop_count} loops")
    return builder.finish()
