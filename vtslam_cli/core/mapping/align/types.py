"""What alignment takes and gives: its configuration, inputs' views and odometry chains,
registrations and the result."""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from vtslam_cli.core.mapping.graph import Graph
from vtslam_cli.core.mapping.pose_graph import RobustKernel
from vtslam_cli.errors import ConfigError, ShapeError

__all__ = ["AlignConfig", "AlignResult", "FusionEvidence", "MatchViews", "OdometryChain", "OptimiseFrom",
           "Registration", "UndoneFusion", "Views"]


class MatchViews(str, enum.Enum):
    """What registration and the appearance factors match between recordings."""

    FRAMES = "frames"  # every frame of a recording's segments (the stage reads its descriptors.npz)
    KEYFRAMES = "keyframes"  # the nodes' keyframes only (node_descriptors.npz)


class OptimiseFrom(str, enum.Enum):
    """What the joint optimisation holds each recording's map to (see :class:`OdometryChain`)."""

    ESTIMATE = "estimate"  # its own optimised map: a between factor per edge, measured from its node poses
    ODOMETRY = "odometry"  # its raw odometry between visits, its loop closures as "same place" factors


@dataclasses.dataclass(frozen=True)
class AlignConfig:
    """Hyperparameters of ``vtslam align`` (section ``align:`` of the configuration)."""

    k_nearest: int = 5
    pose_weight: float = 0.8
    visual_weight: float = 0.2
    match_distance_m: float = 5.0
    match_min_similarity: float = 0.5
    match_max_score: float = 0.7
    match_min_views: int = 1
    fusion_view_offset_m: float = 1.5
    appearance_max_turn_rad: float | None = 0.785
    same_input_gap_m: float = 3.0
    association_rounds: int = 2
    registration_min_similarity: float = 0.6
    ransac_iterations: int = 2000
    ransac_inlier_m: float = 1.5
    registration_min_inliers: int = 10
    registration_min_baseline_m: float = 1.0
    seed: int = 0
    reroute_distance_m: float = 1.0
    reroute_cosine: float = 0.9
    reroute_min_views: int = 1
    max_keyframes_per_node: int = 24
    edge_sigma_xy_m: float = 0.05
    edge_sigma_xy_per_m: float = 0.05
    edge_sigma_theta_rad: float = 0.05
    edge_sigma_theta_per_rad: float = 0.15
    match_sigma_xy_m: float = 0.5
    match_sigma_theta_rad: float = 1.0
    appearance_min_similarity: float = 0.6
    appearance_sigma_xy_m: float = 1.0
    appearance_sigma_theta_rad: float = 0.5
    robust_kernel: RobustKernel = RobustKernel.HUBER
    robust_threshold: float = 2.0
    anchor_sigma_m: float = 100.0
    max_iterations: int = 100
    match_views: MatchViews = MatchViews.FRAMES
    optimise_from: OptimiseFrom = OptimiseFrom.ESTIMATE
    guard_quantile: float = 0.99
    guard_max_rounds: int = 10

    def __post_init__(self) -> None:
        positive = ("k_nearest", "association_rounds", "match_distance_m", "ransac_iterations", "ransac_inlier_m",
                    "edge_sigma_xy_m", "edge_sigma_theta_rad", "match_sigma_xy_m", "match_sigma_theta_rad",
                    "appearance_sigma_xy_m", "appearance_sigma_theta_rad", "robust_threshold",
                    "anchor_sigma_m",
                    "max_iterations", "max_keyframes_per_node", "fusion_view_offset_m")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"align.{name} must be positive, got {getattr(self, name)!r}")
        if self.match_min_views < 0:
            raise ConfigError(f"align.match_min_views must be at least 0, got {self.match_min_views}")
        for name in ("reroute_min_views", "guard_max_rounds", "same_input_gap_m"):
            if getattr(self, name) < 0:
                raise ConfigError(f"align.{name} must be at least 0, got {getattr(self, name)!r}")
        if not 0.0 < self.guard_quantile < 1.0:
            raise ConfigError(f"align.guard_quantile must lie in (0, 1), got {self.guard_quantile}")
        if self.registration_min_inliers < 2:
            raise ConfigError(f"align.registration_min_inliers must be at least 2, got {self.registration_min_inliers}")
        if self.pose_weight < 0 or self.visual_weight < 0 or self.pose_weight + self.visual_weight <= 0:
            raise ConfigError(
                f"align.pose_weight and align.visual_weight must be non-negative and not both zero, got "
                f"{self.pose_weight} and {self.visual_weight}"
            )
        self._check_angles()
        object.__setattr__(self, "robust_kernel", RobustKernel(self.robust_kernel))
        object.__setattr__(self, "match_views", MatchViews(self.match_views))
        object.__setattr__(self, "optimise_from", OptimiseFrom(self.optimise_from))

    def _check_angles(self) -> None:
        if self.appearance_max_turn_rad is not None and not 0.0 < self.appearance_max_turn_rad <= math.pi:
            raise ConfigError(f"align.appearance_max_turn_rad must lie in (0, pi] or be null, got "
                              f"{self.appearance_max_turn_rad!r}")
        if not -1.0 <= self.reroute_cosine <= 1.0:
            raise ConfigError(f"align.reroute_cosine must lie in [-1, 1], got {self.reroute_cosine}")


@dataclasses.dataclass(frozen=True)
class Registration:
    """SE(2) transform taking one input's pose frame into the fused (reference) frame.

    ``transform`` is (theta_rad, tx_m, ty_m): p_ref = R(theta) p + t, heading_ref = heading + theta.
    """

    transform: np.ndarray  # (3,) float64
    matches: int  # descriptor matches RANSAC saw (0 when the frames were assumed to agree)
    inliers: int
    rms_m: float  # RMS residual of the inliers after refinement (NaN when not estimated)
    estimated: bool


@dataclasses.dataclass(frozen=True)
class OdometryChain:
    """An input's visits to its places in time order, with the raw odometry at each visit.

    With a chain the joint optimisation works from odometry, as a builder does: one pose per visit,
    odometry factors between consecutive visits of a chain, robust "same place" factors between the
    visits of one node (the input's loop closures). Without one, it works from the input's own
    estimate (one pose per node, a between factor per edge, measured from the input's poses).
    """

    node: np.ndarray  # (S,) int64 node id of each visit (a segment)
    odom: np.ndarray  # (S, 3) float64 raw odometry pose at the visit (its recording's odometry frame)
    pose: np.ndarray  # (S, 3) float64 the input's estimate of the visit pose, in the input's pose frame
    start: np.ndarray  # (S,) bool: the first visit of an odometry chain (of a recording)

    def __post_init__(self) -> None:
        node = np.asarray(self.node, dtype=np.int64).reshape(-1)
        s = len(node)
        odom, pose = np.asarray(self.odom, dtype=float), np.asarray(self.pose, dtype=float)
        start = np.asarray(self.start, dtype=bool).reshape(-1)
        if odom.shape != (s, 3) or pose.shape != (s, 3) or start.shape != (s,):
            raise ShapeError(f"OdometryChain needs node (S,), odom (S, 3), pose (S, 3), start (S,); got {node.shape}, "
                             f"{odom.shape}, {pose.shape}, {start.shape}")
        if not (np.isfinite(odom).all() and np.isfinite(pose).all()):
            raise ShapeError("OdometryChain odometry and poses must be finite")
        object.__setattr__(self, "node", node)
        object.__setattr__(self, "odom", odom)
        object.__setattr__(self, "pose", pose)
        object.__setattr__(self, "start", start)


@dataclasses.dataclass(frozen=True)
class Views:
    """Frames of one input matched by appearance in place of its nodes' keyframes.

    Every frame of a recording (not only a node's three keyframes) gives registration and the appearance
    factors many more correct ties between recordings: on rendered COLD, mutual nearest frames across
    lighting conditions lie at one pose, where keyframes of two segmentations rarely do.
    """

    descriptors: np.ndarray  # (M, D) float32, L2-normalised
    node: np.ndarray  # (M,) int64 id of the node whose segment holds the frame
    pose: np.ndarray  # (M, 3) float64 camera pose at the frame, in the input's pose frame
    frame: np.ndarray  # (M,) int64 the frame itself, numbered as the graph's keyframes (unique across inputs)

    def __post_init__(self) -> None:
        desc = np.asarray(self.descriptors, dtype=np.float32)
        node = np.asarray(self.node, dtype=np.int64).reshape(-1)
        pose = np.asarray(self.pose, dtype=float)
        frame = np.asarray(self.frame, dtype=np.int64).reshape(-1)
        if (desc.ndim != 2 or node.shape != (len(desc),) or pose.shape != (len(desc), 3)
                or frame.shape != (len(desc),)):
            raise ShapeError(f"Views needs descriptors (M, D), node (M,), pose (M, 3), frame (M,); got {desc.shape}, "
                             f"{node.shape}, {pose.shape}, {frame.shape}")
        if not np.isfinite(pose).all():
            raise ShapeError("Views poses must be finite")
        object.__setattr__(self, "descriptors", desc)
        object.__setattr__(self, "node", node)
        object.__setattr__(self, "pose", pose)
        object.__setattr__(self, "frame", frame)


@dataclasses.dataclass(frozen=True)
class UndoneFusion:
    """A fusion the guard undid after the joint optimisation, with the numbers it decided on.

    ``reason`` "odometry": the fused map bent ``sequence``'s own odometry and closures further than their
    covariances allow — its χ² rose by ``value``, above ``limit`` (the ``guard_quantile`` of a χ² with three
    degrees of freedom per tie to another recording) — and this was its tie with the largest whitened
    residual (``residual``, standard deviations). "apart": the tie's two members stayed ``value`` metres
    apart, more than ``limit`` (``fusion_view_offset_m``): the recordings' odometry kept them apart. Node
    ``node`` of input ``input`` (given order) left the place whose remaining members are ``place``.
    """

    input: int
    node: int
    place: tuple[tuple[int, int], ...]  # (input, node id) of the place's remaining members
    sequence: str  # the recording whose own factors disagreed
    value: float
    limit: float
    residual: float  # whitened residual of the undone tie (standard deviations)
    reason: str  # "odometry" or "apart"


@dataclasses.dataclass(frozen=True)
class FusionEvidence:
    """What ties a fused node's member to its place: the member it hangs from in the place's tree of most alike
    shared views (``partner``) and the two views (frames, as the graphs number them) the "same place" factor says
    were taken at one spot; (−1, −1) where its part of the place shares no view with the rest and the factor ties
    its node to the place's first member's node."""

    member: tuple[int, int]  # (input, node id), given order
    partner: tuple[int, int]  # (input, node id) of the member it is tied to
    member_frame: int
    partner_frame: int


@dataclasses.dataclass(frozen=True)
class AlignResult:
    """The fused map and how it came about.

    ``members[c]`` lists the (input index, node id) pairs fused into fused node row ``c``.
    """

    graph: Graph
    registrations: tuple[Registration, ...]
    registered: tuple[Graph, ...]  # each input with its registration applied, before optimisation
    optimised: tuple[np.ndarray, ...]  # each input's node poses (K_k, 3) after the joint optimisation
    members: tuple[tuple[tuple[int, int], ...], ...]
    fused_nodes: int  # fused nodes with members from at least two inputs
    merged_input_nodes: int  # input nodes beyond the first of each fused node
    rerouted_edges: int
    undone: tuple[UndoneFusion, ...] = ()  # fusions the guard undid, in the order it undid them
    evidence: tuple[FusionEvidence, ...] = ()  # one per member beyond the first of each fused node
