"""Fuse the topological maps of several recordings of one environment into one map.

The steps, for inputs ``G_0, G_1, …`` taken in :func:`processing_order` (fixed by their content, not
by the order given, so that the result does not depend on it; the first *given* input's pose frame
becomes the fused map's ``aligned`` frame, by a rigid fit of its optimised nodes onto its own poses):

1. **Registration** (skipped with ``assume_same_frame``): keyframes (or every frame, :class:`Views`)
   of ``G_k`` are matched to those of ``G_0 … G_{k−1}`` by descriptor (mutual nearest neighbours per
   pair of inputs); an SE(2) transform is estimated by RANSAC on the matched positions (two-point
   minimal samples) and refined by least squares on the inliers.
2. **Association**: every node looks up its ``k`` nearest counterparts in the other maps by a k-d
   tree and scores them as the thesis does, ``pose_weight · d / match_distance + visual_weight ·
   (1 − sim)``. The best passing counterpart of each node (in both directions, so the result does
   not depend on which map is "new") links the two; linked nodes fuse (complete linkage: a fused
   place never spans more than ``match_distance_m``), the others are inserted. A counterpart is a
   candidate only when the two places share at least ``match_min_views`` views (mutual
   nearest-neighbour frame matches that look alike): the maps still disagree by a metre or two
   after the joint optimisation, and by position alone 6 of 10 fusions tied frames more than
   1.5 m apart or in different rooms.
3. **Joint optimisation** (GTSAM, Levenberg–Marquardt, robust factors, Huber by default): with an
   input's odometry chain (:class:`OdometryChain`), one ``Pose2`` per visit, raw-odometry factors
   between consecutive visits and the input's loop closures as robust "same place" factors between
   the visits of one node; without, one pose per node and a factor per input edge measured from the
   input's estimate. Across inputs: a robust "same place" factor between the members of each fused
   node (zero translation, loose heading: a place may be passed either way) and an appearance factor
   between keyframes of two recordings that look alike (their cameras stood at one pose), which pull
   together maps that a rigid registration could only align roughly. Association (2) and
   optimisation (3) alternate ``association_rounds`` times, associating at the optimised positions.
4. **Fusion**: a fused node's position is the mean of its members', its heading their circular mean
   (the thesis averaged headings without wrap-around), its keyframes theirs (capped, so a node's
   images do not grow without bound). Every input edge is kept between the fused nodes of its ends.
5. **Re-routing** (the thesis's): an edge of one recording that passes by a node only another
   recording inserted is split through that node when the directions agree (cosine of the angle
   between u→n and n→v above ``reroute_cosine``).
"""
from __future__ import annotations

import contextlib
import dataclasses
import enum
from collections.abc import Callable, Sequence

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from vtslam_cli.core.geometry import (
    apply_se2,
    circular_mean,
    compose,
    compose_se2,
    fit_se2,
    inverse_se2,
    pose_rotation,
    relative,
    wrap_angle,
)
from vtslam_cli.core.mapping.graph import EdgeKind, Graph, PoseFrame
from vtslam_cli.core.mapping.pose_graph import PoseGraph, RobustKernel, Solver
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.errors import ConfigError, NoMatchError, ShapeError

__all__ = [
    "AlignConfig",
    "AlignResult",
    "MatchViews",
    "OdometryChain",
    "Registration",
    "Views",
    "align_graphs",
    "mutual_descriptor_matches",
    "mutual_matches",
    "node_similarity",
    "offset_frames",
    "processing_order",
    "ransac_se2",
    "register",
    "register_matches",
    "shared_views",
    "transform_graph",
]


class MatchViews(str, enum.Enum):
    """What registration and the appearance factors match between recordings."""

    FRAMES = "frames"  # every frame of a recording's segments (the stage reads its descriptors.npz)
    KEYFRAMES = "keyframes"  # the nodes' keyframes only (node_descriptors.npz)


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
    association_rounds: int = 2
    registration_min_similarity: float = 0.6
    ransac_iterations: int = 2000
    ransac_inlier_m: float = 1.5
    registration_min_inliers: int = 4
    registration_min_baseline_m: float = 1.0
    seed: int = 0
    reroute_distance_m: float = 1.0
    reroute_cosine: float = 0.9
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

    def __post_init__(self) -> None:
        positive = ("k_nearest", "association_rounds", "match_distance_m", "ransac_iterations", "ransac_inlier_m",
                    "edge_sigma_xy_m", "edge_sigma_theta_rad", "match_sigma_xy_m", "match_sigma_theta_rad",
                    "appearance_sigma_xy_m", "appearance_sigma_theta_rad", "robust_threshold",
                    "anchor_sigma_m",
                    "max_iterations", "max_keyframes_per_node")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"align.{name} must be positive, got {getattr(self, name)!r}")
        if self.match_min_views < 0:
            raise ConfigError(f"align.match_min_views must be at least 0, got {self.match_min_views}")
        if self.registration_min_inliers < 2:
            raise ConfigError(f"align.registration_min_inliers must be at least 2, got {self.registration_min_inliers}")
        if self.pose_weight < 0 or self.visual_weight < 0 or self.pose_weight + self.visual_weight <= 0:
            raise ConfigError(
                f"align.pose_weight and align.visual_weight must be non-negative and not both zero, got "
                f"{self.pose_weight} and {self.visual_weight}"
            )
        if not -1.0 <= self.reroute_cosine <= 1.0:
            raise ConfigError(f"align.reroute_cosine must lie in [-1, 1], got {self.reroute_cosine}")
        object.__setattr__(self, "robust_kernel", RobustKernel(self.robust_kernel))
        object.__setattr__(self, "match_views", MatchViews(self.match_views))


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

    def __post_init__(self) -> None:
        desc = np.asarray(self.descriptors, dtype=np.float32)
        node = np.asarray(self.node, dtype=np.int64).reshape(-1)
        pose = np.asarray(self.pose, dtype=float)
        if desc.ndim != 2 or node.shape != (len(desc),) or pose.shape != (len(desc), 3):
            raise ShapeError(f"Views needs descriptors (M, D), node (M,), pose (M, 3); got {desc.shape}, "
                             f"{node.shape}, {pose.shape}")
        if not np.isfinite(pose).all():
            raise ShapeError("Views poses must be finite")
        object.__setattr__(self, "descriptors", desc)
        object.__setattr__(self, "node", node)
        object.__setattr__(self, "pose", pose)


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


# ---------------------------------------------------------------- geometry


def ransac_se2(
    src_xy: np.ndarray,
    dst_xy: np.ndarray,
    *,
    iterations: int,
    inlier_m: float,
    min_baseline_m: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Robust SE(2) with dst ≈ R src + t from putative matches (N, 2) ↔ (N, 2).

    Two-point hypotheses (pairs closer than ``min_baseline_m`` or whose lengths disagree by more
    than ``2 · inlier_m`` are skipped), scored by inlier count then residual, then refined by least
    squares on the inliers until the inlier set stops changing. Returns (transform (3,), inliers
    (N,) bool); all-false inliers when no hypothesis was possible.
    """
    src, dst = np.asarray(src_xy, dtype=float), np.asarray(dst_xy, dtype=float)
    if src.ndim != 2 or src.shape[1] != 2 or src.shape != dst.shape:
        raise ShapeError(f"ransac_se2 needs two (N, 2) point sets, got {src.shape} and {dst.shape}")
    n = len(src)
    if n < 2:
        return np.zeros(3), np.zeros(n, dtype=bool)
    pairs = rng.integers(0, n, size=(iterations, 2))  # (I, 2)
    i, j = pairs[:, 0], pairs[:, 1]
    d_src, d_dst = src[j] - src[i], dst[j] - dst[i]  # (I, 2)
    len_src, len_dst = np.linalg.norm(d_src, axis=1), np.linalg.norm(d_dst, axis=1)
    ok = (i != j) & (len_src >= min_baseline_m) & (np.abs(len_src - len_dst) <= 2 * inlier_m)
    if not np.any(ok):
        return np.zeros(3), np.zeros(n, dtype=bool)
    i, j, d_src, d_dst = i[ok], j[ok], d_src[ok], d_dst[ok]
    theta = np.arctan2(d_src[:, 0] * d_dst[:, 1] - d_src[:, 1] * d_dst[:, 0],
                       d_src[:, 0] * d_dst[:, 0] + d_src[:, 1] * d_dst[:, 1])  # (I,)
    c, s = np.cos(theta), np.sin(theta)
    mid_src, mid_dst = 0.5 * (src[i] + src[j]), 0.5 * (dst[i] + dst[j])
    tx = mid_dst[:, 0] - (c * mid_src[:, 0] - s * mid_src[:, 1])
    ty = mid_dst[:, 1] - (s * mid_src[:, 0] + c * mid_src[:, 1])
    px = c[:, None] * src[None, :, 0] - s[:, None] * src[None, :, 1] + tx[:, None]  # (I, N)
    py = s[:, None] * src[None, :, 0] + c[:, None] * src[None, :, 1] + ty[:, None]
    residual = np.hypot(px - dst[None, :, 0], py - dst[None, :, 1])  # (I, N)
    inlier = residual <= inlier_m
    count = inlier.sum(axis=1)
    cost = np.where(inlier, residual, inlier_m).sum(axis=1)
    best = int(np.lexsort((cost, -count))[0])
    mask = inlier[best]
    transform = np.array([theta[best], tx[best], ty[best]])
    for _ in range(10):
        if mask.sum() < 2:
            break
        transform = fit_se2(src[mask], dst[mask])
        new_mask = np.linalg.norm(apply_se2(transform, src) - dst, axis=1) <= inlier_m
        if np.array_equal(new_mask, mask):
            break
        mask = new_mask
    return transform, mask


# ---------------------------------------------------------------- descriptors


def node_similarity(
    desc_a: np.ndarray, owner_a: np.ndarray, n_a: int, desc_b: np.ndarray, owner_b: np.ndarray, n_b: int
) -> np.ndarray:
    """Place similarity (n_a, n_b): the best cosine between any keyframe of place a and of place b.

    ``desc_*`` are (K, D) float32 L2-normalised keyframe descriptors, ``owner_*`` (K,) the row of
    the place each belongs to. Places without descriptors get −1 everywhere.
    """
    desc_a, desc_b = np.asarray(desc_a, dtype=np.float32), np.asarray(desc_b, dtype=np.float32)
    owner_a, owner_b = np.asarray(owner_a, dtype=np.int64), np.asarray(owner_b, dtype=np.int64)
    if desc_a.ndim != 2 or desc_b.ndim != 2 or desc_a.shape[1] != desc_b.shape[1]:
        raise ShapeError(f"descriptor sets must be (K, D) of one D, got {desc_a.shape} and {desc_b.shape}")
    if len(owner_a) != len(desc_a) or len(owner_b) != len(desc_b):
        raise ShapeError("every descriptor needs an owner row")
    out = np.full((n_a, n_b), -1.0, dtype=np.float32)
    if len(desc_a) == 0 or len(desc_b) == 0:
        return out
    order_a, order_b = np.argsort(owner_a, kind="stable"), np.argsort(owner_b, kind="stable")
    own_a, own_b = owner_a[order_a], owner_b[order_b]
    rows_a, start_a = np.unique(own_a, return_index=True)
    rows_b, start_b = np.unique(own_b, return_index=True)
    db = desc_b[order_b]
    chunk = 4096
    reduced = np.empty((len(rows_a), len(rows_b)), dtype=np.float32)
    for lo in range(0, len(rows_a), chunk):
        hi = min(lo + chunk, len(rows_a))
        k_lo = start_a[lo]
        k_hi = start_a[hi] if hi < len(rows_a) else len(own_a)
        sim = desc_a[order_a[k_lo:k_hi]] @ db.T  # (k, Kb)
        sim = np.maximum.reduceat(sim, start_a[lo:hi] - k_lo, axis=0)
        reduced[lo:hi] = np.maximum.reduceat(sim, start_b, axis=1)
    out[np.ix_(rows_a, rows_b)] = reduced
    return out


def mutual_matches(similarity: np.ndarray, min_similarity: float) -> np.ndarray:
    """Pairs (P, 2) of rows (a, b) that are each other's most similar place, with similarity ≥ threshold."""
    sim = np.asarray(similarity)
    if sim.ndim != 2:
        raise ShapeError(f"similarity must be (A, B), got {sim.shape}")
    if sim.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    best_b = np.argmax(sim, axis=1)
    best_a = np.argmax(sim, axis=0)
    a = np.arange(sim.shape[0])
    keep = (best_a[best_b] == a) & (sim[a, best_b] >= min_similarity)
    return np.column_stack([a[keep], best_b[keep]]).astype(np.int64)


def mutual_descriptor_matches(desc_a: np.ndarray, desc_b: np.ndarray, min_similarity: float,
                              chunk: int = 4096) -> np.ndarray:
    """Pairs (P, 2) of rows (a, b) of two descriptor sets (A, D), (B, D) that are mutual nearest neighbours.

    Same result as :func:`mutual_matches` on ``desc_a @ desc_b.T``, computed in row chunks so that
    the (A, B) similarity is never held at once.
    """
    desc_a, desc_b = np.asarray(desc_a, np.float32), np.asarray(desc_b, np.float32)
    if desc_a.ndim != 2 or desc_b.ndim != 2 or desc_a.shape[1] != desc_b.shape[1]:
        raise ShapeError(f"descriptor sets must be (K, D) of one D, got {desc_a.shape} and {desc_b.shape}")
    if len(desc_a) == 0 or len(desc_b) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    best_b = np.empty(len(desc_a), dtype=np.int64)
    best_ab = np.empty(len(desc_a), dtype=np.float32)
    col_best = np.full(len(desc_b), -np.inf, dtype=np.float32)
    col_arg = np.zeros(len(desc_b), dtype=np.int64)
    for lo in range(0, len(desc_a), chunk):
        sim = desc_a[lo:lo + chunk] @ desc_b.T  # (c, B)
        best_b[lo:lo + chunk] = np.argmax(sim, axis=1)
        best_ab[lo:lo + chunk] = sim[np.arange(len(sim)), best_b[lo:lo + chunk]]
        arg = np.argmax(sim, axis=0)
        val = sim[arg, np.arange(sim.shape[1])]
        better = val > col_best
        col_best[better] = val[better]
        col_arg[better] = arg[better] + lo
    a = np.arange(len(desc_a))
    keep = (col_arg[best_b] == a) & (best_ab >= min_similarity)
    return np.column_stack([a[keep], best_b[keep]]).astype(np.int64)


@dataclasses.dataclass(frozen=True)
class _PairMatch:
    """Two inputs compared once: place similarity (K_a, K_b) and mutual keyframe matches with cosines."""

    node_sim: np.ndarray  # (K_a, K_b) float32, as node_similarity
    pairs: np.ndarray  # (P, 2) descriptor rows (a, b), mutual nearest neighbours
    cosine: np.ndarray  # (P,) float32


def _pair_match(desc_a: np.ndarray, owner_a: np.ndarray, n_a: int, desc_b: np.ndarray, owner_b: np.ndarray,
                n_b: int, chunk: int = 4096) -> _PairMatch:
    """:func:`node_similarity` and :func:`mutual_descriptor_matches` (no threshold) in one pass over A·Bᵀ."""
    node_sim = np.full((n_a, n_b), -1.0, dtype=np.float32)
    if len(desc_a) == 0 or len(desc_b) == 0:
        return _PairMatch(node_sim, np.zeros((0, 2), np.int64), np.zeros(0, np.float32))
    order_a, order_b = np.argsort(owner_a, kind="stable"), np.argsort(owner_b, kind="stable")
    a, b = np.asarray(desc_a, np.float32)[order_a], np.asarray(desc_b, np.float32)[order_b]
    rows_a, start_a = np.unique(owner_a[order_a], return_index=True)
    rows_b, start_b = np.unique(owner_b[order_b], return_index=True)
    best_b = np.empty(len(a), dtype=np.int64)
    best_val = np.empty(len(a), dtype=np.float32)
    col_best = np.full(len(b), -np.inf, dtype=np.float32)
    col_arg = np.zeros(len(b), dtype=np.int64)
    g_lo = 0
    while g_lo < len(rows_a):  # blocks of whole places, about ``chunk`` keyframes each
        g_hi = int(np.searchsorted(start_a, start_a[g_lo] + chunk, side="left"))
        g_hi = max(g_hi, g_lo + 1)
        k_lo = start_a[g_lo]
        k_hi = start_a[g_hi] if g_hi < len(rows_a) else len(a)
        sim = a[k_lo:k_hi] @ b.T  # (k, B)
        best_b[k_lo:k_hi] = np.argmax(sim, axis=1)
        best_val[k_lo:k_hi] = sim[np.arange(len(sim)), best_b[k_lo:k_hi]]
        arg = np.argmax(sim, axis=0)
        val = sim[arg, np.arange(sim.shape[1])]
        better = val > col_best
        col_best[better], col_arg[better] = val[better], arg[better] + k_lo
        reduced = np.maximum.reduceat(np.maximum.reduceat(sim, start_a[g_lo:g_hi] - k_lo, axis=0), start_b, axis=1)
        node_sim[np.ix_(rows_a[g_lo:g_hi], rows_b)] = reduced
        g_lo = g_hi
    rows = np.flatnonzero(col_arg[best_b] == np.arange(len(a)))
    pairs = np.column_stack([order_a[rows], order_b[best_b[rows]]]).astype(np.int64)
    return _PairMatch(node_sim, pairs, best_val[rows])


def _grouped_pair_match(desc_a: np.ndarray, owner_a: np.ndarray, n_a: int, group_a: np.ndarray | None,
                        desc_b: np.ndarray, owner_b: np.ndarray, n_b: int, group_b: np.ndarray | None) -> _PairMatch:
    """:func:`_pair_match`, with mutual keyframe matches taken per pair of groups (recordings) when given.

    An input that fuses several recordings holds several views of each place; mutual nearest
    neighbours over all of them would keep one recording's match per view and drop the others', so
    each recording inside it is matched on its own, as when the recordings are aligned separately.
    """
    full = _pair_match(desc_a, owner_a, n_a, desc_b, owner_b, n_b)
    labels_a = np.zeros(len(desc_a), np.int64) if group_a is None else np.asarray(group_a, np.int64)
    labels_b = np.zeros(len(desc_b), np.int64) if group_b is None else np.asarray(group_b, np.int64)
    if len(np.unique(labels_a)) <= 1 and len(np.unique(labels_b)) <= 1:
        return full
    group_pairs = [(ga, gb) for ga in np.unique(labels_a) for gb in np.unique(labels_b)]
    pairs, cosine = _matches_by_group(desc_a, owner_a, n_a, labels_a, desc_b, owner_b, n_b, labels_b, group_pairs)
    return _PairMatch(full.node_sim, pairs, cosine)


def _within_match(desc: np.ndarray, owner: np.ndarray, n: int, group: np.ndarray) -> _PairMatch:
    """Mutual keyframe matches between the recordings (groups) of one fused input, for appearance factors."""
    labels = np.asarray(group, np.int64)
    groups = np.unique(labels)
    group_pairs = [(ga, gb) for ga in groups for gb in groups if gb > ga]
    pairs, cosine = _matches_by_group(desc, owner, n, labels, desc, owner, n, labels, group_pairs)
    return _PairMatch(np.full((n, n), -1.0, np.float32), pairs, cosine)


def _matches_by_group(desc_a: np.ndarray, owner_a: np.ndarray, n_a: int, labels_a: np.ndarray,
                      desc_b: np.ndarray, owner_b: np.ndarray, n_b: int, labels_b: np.ndarray,
                      group_pairs: Sequence[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Mutual keyframe matches (P, 2) rows of a ↔ rows of b, taken within each (group of a, group of b)
    pair, and their cosines (P,) float32."""
    pairs = []
    for ga, gb in group_pairs:
        rows_a, rows_b = np.flatnonzero(labels_a == ga), np.flatnonzero(labels_b == gb)
        sub = _pair_match(desc_a[rows_a], owner_a[rows_a], n_a, desc_b[rows_b], owner_b[rows_b], n_b)
        pairs.append(np.column_stack([rows_a[sub.pairs[:, 0]], rows_b[sub.pairs[:, 1]]]))
    merged = np.concatenate(pairs, axis=0).reshape(-1, 2).astype(np.int64) if pairs else np.zeros((0, 2), np.int64)
    cosine = np.einsum("pd,pd->p", np.asarray(desc_a, np.float32)[merged[:, 0]],
                       np.asarray(desc_b, np.float32)[merged[:, 1]]).astype(np.float32)
    return merged, cosine


def register_matches(ref_xy: np.ndarray, new_xy: np.ndarray, config: AlignConfig,
                     rng: np.random.Generator) -> Registration:
    """The SE(2) taking the new map's frame into the reference's from putative matches (P, 2) ↔ (P, 2).

    RANSAC finds the transform that brings most matched positions together, refined on its inliers.
    Raises :class:`NoMatchError` when too few agree (the recordings share too little, or their
    descriptors differ).
    """
    if len(ref_xy) < config.registration_min_inliers:
        raise NoMatchError(
            f"only {len(ref_xy)} keyframes match by appearance (need {config.registration_min_inliers}); "
            "the recordings share too little to be registered (use --assume-same-frame if their frames agree)"
        )
    transform, inliers = ransac_se2(
        new_xy, ref_xy, iterations=config.ransac_iterations, inlier_m=config.ransac_inlier_m,
        min_baseline_m=config.registration_min_baseline_m, rng=rng,
    )
    count = int(inliers.sum())
    if count < config.registration_min_inliers:
        raise NoMatchError(
            f"only {count} of {len(ref_xy)} appearance matches agree on one rigid transform "
            f"(need {config.registration_min_inliers}); cannot register the recordings"
        )
    residual = np.linalg.norm(apply_se2(transform, new_xy[inliers]) - ref_xy[inliers], axis=1)
    return Registration(transform, len(ref_xy), count, float(np.sqrt(np.mean(residual**2))), estimated=True)


def register(
    ref_desc: np.ndarray, ref_xy: np.ndarray, new_desc: np.ndarray, new_xy: np.ndarray, config: AlignConfig,
    rng: np.random.Generator,
) -> Registration:
    """Register a map given its keyframes' descriptors (K, D) and positions (K, 2) onto a reference's.

    Keyframes are matched by appearance (mutual nearest neighbours, cosine ≥
    ``registration_min_similarity``), then :func:`register_matches`.
    """
    pairs = mutual_descriptor_matches(ref_desc, new_desc, config.registration_min_similarity)
    return register_matches(ref_xy[pairs[:, 0]], new_xy[pairs[:, 1]], config, rng)


def transform_graph(graph: Graph, transform: np.ndarray, pose_frame: PoseFrame | None = None) -> Graph:
    """A copy of ``graph`` with poses and covariances moved by (theta_rad, tx_m, ty_m)."""
    rot = pose_rotation(float(np.asarray(transform, dtype=float).reshape(3)[0]))
    cov = rot[None] @ graph.cov @ rot.T[None]
    pose = apply_se2(transform, graph.pose) if graph.num_nodes else graph.pose.copy()
    return graph.with_poses(pose, cov, pose_frame)


def offset_frames(graph: Graph, offset: int, segment_offset: int = 0) -> Graph:
    """A copy of ``graph`` with keyframe and segment indices shifted (unique across recordings)."""
    return dataclasses.replace(
        graph,
        keyframes=tuple(tuple(f + offset for f in row) for row in graph.keyframes),
        segments=tuple(tuple(s + segment_offset for s in row) for row in graph.segments),
        descriptor_frame=graph.descriptor_frame + offset,
    )


# ---------------------------------------------------------------- association


class _Clusters:
    """Union-find over fused places with complete linkage on their members' positions."""

    def __init__(self) -> None:
        self.parent: list[int] = []
        self.xy: list[list[np.ndarray]] = []

    def add(self, xy: np.ndarray) -> int:
        self.parent.append(len(self.parent))
        self.xy.append([np.asarray(xy, dtype=float)])
        return len(self.parent) - 1

    def find(self, i: int) -> int:
        root = i
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[i] != root:
            self.parent[i], i = root, self.parent[i]
        return root

    def union(self, i: int, j: int, max_extent_m: float) -> bool:
        ri, rj = self.find(i), self.find(j)
        if ri == rj:
            return True
        a, b = np.array(self.xy[ri]), np.array(self.xy[rj])
        if np.max(np.linalg.norm(a[:, None] - b[None], axis=2)) > max_extent_m:
            return False
        keep, drop = min(ri, rj), max(ri, rj)
        self.parent[drop] = keep
        self.xy[keep].extend(self.xy[drop])
        self.xy[drop] = []
        return True


def _best_links(
    query_xy: np.ndarray, target_xy: np.ndarray, sim: np.ndarray, config: AlignConfig
) -> list[tuple[float, int, int]]:
    """For each query row, its best-scoring target within the gates: (score, query, target)."""
    if len(query_xy) == 0 or len(target_xy) == 0:
        return []
    k = min(config.k_nearest, len(target_xy))
    dist, idx = cKDTree(target_xy).query(query_xy, k=k, distance_upper_bound=config.match_distance_m)
    dist, idx = dist.reshape(len(query_xy), k), idx.reshape(len(query_xy), k)
    valid = np.isfinite(dist)
    safe = np.where(valid, idx, 0)
    s = sim[np.arange(len(query_xy))[:, None], safe]  # (Q, k)
    total = config.pose_weight + config.visual_weight
    score = (config.pose_weight * dist / config.match_distance_m + config.visual_weight * (1.0 - s)) / total
    ok = valid & (s >= config.match_min_similarity) & (score <= config.match_max_score)
    score = np.where(ok, score, np.inf)
    best = np.argmin(score, axis=1)
    rows = np.flatnonzero(np.isfinite(score[np.arange(len(query_xy)), best]))
    return [(float(score[q, best[q]]), int(q), int(safe[q, best[q]])) for q in rows]


# ---------------------------------------------------------------- optimisation


@dataclasses.dataclass(frozen=True)
class _Between:
    """A between factor: pose j seen from pose i is ``measured`` (x_m, y_m, theta_rad)."""

    i: int
    j: int
    measured: np.ndarray  # (3,)
    sigma_xy_m: float
    sigma_theta_rad: float
    robust: bool


def _optimise(poses: np.ndarray, factors: list[_Between], config: AlignConfig,
              covariances: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Optimise poses (V, 3) under between factors with :class:`PoseGraph` (prior on variable 0).

    A component of the factor graph that does not reach variable 0 is tied to it by one weak factor
    (``anchor_sigma_m``) holding their initial relative pose, so the problem stays well posed.
    Returns (optimised poses (V, 3), marginal covariances (V, 3, 3) in the common frame; NaN when
    ``covariances`` is false).
    """
    n = len(poses)
    i = np.array([f.i for f in factors], dtype=np.int64)
    j = np.array([f.j for f in factors], dtype=np.int64)
    labels = _components(n, i, j)
    graph = PoseGraph(kernel=config.robust_kernel, kernel_k=config.robust_threshold, solver=Solver.LM,
                      max_iterations=config.max_iterations)
    for v in range(n):
        graph.add_pose(v, poses[v])
    for f in factors:
        cov = np.diag([f.sigma_xy_m**2, f.sigma_xy_m**2, f.sigma_theta_rad**2])
        if f.robust:
            graph.add_loop(f.i, f.j, f.measured, cov)
        else:
            graph.add_odometry(f.i, f.j, f.measured, cov)
    anchor = np.diag([config.anchor_sigma_m**2, config.anchor_sigma_m**2, np.pi**2])
    for v in np.unique(labels, return_index=True)[1]:
        if labels[v] != labels[0]:
            graph.add_odometry(0, int(v), relative(poses[0], poses[v]), anchor)
    graph.optimise()
    keys = list(range(n))
    out = graph.poses(keys)
    cov = np.full((n, 3, 3), np.nan)
    if covariances:  # singular at the estimate: NaN, and callers fall back to the inputs' covariances
        with contextlib.suppress(RuntimeError):
            cov = graph.world_covariances(keys)
    return out, cov


# ---------------------------------------------------------------- fusion


def _select_keyframes(desc: np.ndarray, cap: int) -> np.ndarray:
    """Rows (≤ cap) of descriptors (K, D) spread over appearance: farthest-point sampling from the medoid."""
    if len(desc) <= cap:
        return np.arange(len(desc))
    sim = desc @ desc.T  # (K, K)
    chosen = [int(np.argmax(sim.sum(axis=1)))]
    best = sim[chosen[0]].copy()
    while len(chosen) < cap:
        nxt = int(np.argmin(best))
        chosen.append(nxt)
        best = np.maximum(best, sim[nxt])
    return np.sort(np.array(chosen))


def _majority(values: list[str | None], weights: list[int]) -> int | None:
    """Index of the first value with the largest total weight among non-null values."""
    totals: dict[str, int] = {}
    first: dict[str, int] = {}
    for i, (value, w) in enumerate(zip(values, weights, strict=True)):
        if value is None:
            continue
        totals[value] = totals.get(value, 0) + max(w, 1)
        first.setdefault(value, i)
    if not totals:
        return None
    top = max(totals.values())
    return min(first[v] for v, t in totals.items() if t == top)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Projection parameter t (E,) and distance (E,) of point p (2,) to segments a→b (E, 2)."""
    ab = b - a
    length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    t = np.sum((p[None] - a) * ab, axis=1) / length2
    proj = a + np.clip(t, 0.0, 1.0)[:, None] * ab
    return t, np.linalg.norm(proj - p[None], axis=1)


def _reroute(
    xy: np.ndarray,
    edges: list[tuple[int, int, EdgeKind, int]],
    inserted: dict[int, int],
    config: AlignConfig,
) -> tuple[list[tuple[int, int, EdgeKind, int]], int]:
    """Split edges (u, v, kind, origin input) through nodes only one input inserted (node → its input).

    Candidate edges come from a k-d tree on the edges' midpoints (an edge within
    ``reroute_distance_m`` of a node has its midpoint within half the longest edge plus that); an
    edge split earlier is replaced by its two halves.
    """
    edges = list(edges)
    if not edges or not inserted:
        return edges, 0
    alive = [True] * len(edges)
    children: dict[int, tuple[int, int]] = {}
    u0 = np.array([e[0] for e in edges])
    v0 = np.array([e[1] for e in edges])
    half = 0.5 * np.linalg.norm(xy[u0] - xy[v0], axis=1)
    tree = cKDTree(0.5 * (xy[u0] + xy[v0]))
    radius = float(half.max()) + config.reroute_distance_m
    splits = 0
    for node in sorted(inserted):
        stack = list(tree.query_ball_point(xy[node], radius))
        cand: list[int] = []
        while stack:
            e = stack.pop()
            if alive[e]:
                cand.append(e)
            else:
                stack.extend(children.get(e, ()))
        cand = sorted(e for e in cand if edges[e][3] != inserted[node] and node not in edges[e][:2])
        if not cand:
            continue
        u = np.array([edges[e][0] for e in cand])
        v = np.array([edges[e][1] for e in cand])
        p = xy[node]
        t, dist = _segment_distance(p, xy[u], xy[v])
        d_in, d_out = p[None] - xy[u], xy[v] - p[None]
        n_in, n_out = np.linalg.norm(d_in, axis=1), np.linalg.norm(d_out, axis=1)
        cosine = np.sum(d_in * d_out, axis=1) / np.maximum(n_in * n_out, 1e-12)
        ok = ((t > 0) & (t < 1) & (dist <= config.reroute_distance_m) & (cosine > config.reroute_cosine)
              & (n_in > 1e-6) & (n_out > 1e-6))
        if not np.any(ok):
            continue
        e = cand[int(np.flatnonzero(ok)[np.argmin(dist[ok])])]
        alive[e] = False
        eu, ev, _, eo = edges[e]
        edges.extend([(eu, node, EdgeKind.REWIRED, eo), (node, ev, EdgeKind.REWIRED, eo)])
        alive.extend([True, True])
        children[e] = (len(edges) - 2, len(edges) - 1)
        splits += 1
    return [e for e, keep in zip(edges, alive, strict=True) if keep], splits


def _components(n: int, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Connected-component label (n,) of each node row."""
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    adjacency = coo_matrix((np.ones(len(u)), (u, v)), shape=(n, n))
    return connected_components(adjacency, directed=False)[1]


@dataclasses.dataclass(frozen=True)
class _Variables:
    """One input's optimisation variables: which node each belongs to, initial poses, own factors."""

    node_row: np.ndarray  # (V,) node row of each variable
    init: np.ndarray  # (V, 3) initial poses, common frame
    own_pose: np.ndarray  # (V, 3) the same poses in the input's own frame (as its keyframe poses)
    head: np.ndarray  # (K,) the variable standing for each node in inter-recording factors
    factors: list[_Between]  # indices local to this input

    def nearest(self, node_row: int, pose: np.ndarray) -> int:
        """The variable of node ``node_row`` closest to ``pose`` (input's own frame)."""
        rows = np.flatnonzero(self.node_row == node_row)
        return int(rows[np.argmin(np.linalg.norm(self.own_pose[rows, :2] - np.asarray(pose)[None, :2], axis=1))])

    def node_pose(self, var_pose: np.ndarray) -> np.ndarray:
        """Node poses (K, 3): the mean position and circular-mean heading of each node's variables."""
        k = len(self.head)
        if len(self.node_row) == k and np.array_equal(self.node_row, np.arange(k)):
            return var_pose.copy()
        count = np.bincount(self.node_row, minlength=k).astype(float)
        out = np.zeros((k, 3))
        for axis in (0, 1):
            out[:, axis] = np.bincount(self.node_row, weights=var_pose[:, axis], minlength=k) / count
        s = np.bincount(self.node_row, weights=np.sin(var_pose[:, 2]), minlength=k)
        c = np.bincount(self.node_row, weights=np.cos(var_pose[:, 2]), minlength=k)
        cancelled = np.hypot(s, c) < 1e-9 * count
        out[:, 2] = np.where(cancelled, var_pose[self.head, 2], np.arctan2(s, c))
        return out

    def node_cov(self, var_cov: np.ndarray) -> np.ndarray:
        """Node covariances (K, 3, 3): the mean of each node's variables' covariances."""
        k = len(self.head)
        total = np.zeros((k, 3, 3))
        np.add.at(total, self.node_row, var_cov)
        return total / np.bincount(self.node_row, minlength=k)[:, None, None]


def _variables(graph: Graph, registration: Registration, chain: OdometryChain | None,
               config: AlignConfig) -> _Variables:
    """Variables and factors of one input (poses in its own frame, moved by ``registration``).

    Per visit from its odometry chain, else per node.
    """
    def move(pose: np.ndarray) -> np.ndarray:
        return apply_se2(registration.transform, pose) if registration.estimated and len(pose) else pose.copy()

    eu, ev = graph.rows_of(graph.edge_u), graph.rows_of(graph.edge_v)
    if chain is None:
        measured = relative(graph.pose[eu], graph.pose[ev]).reshape(len(eu), 3)
        factors = [
            _Between(int(eu[e]), int(ev[e]), measured[e],
                     config.edge_sigma_xy_m + config.edge_sigma_xy_per_m * float(graph.edge_length_m[e]),
                     config.edge_sigma_theta_rad, graph.edge_kind[e] is not EdgeKind.SEQUENTIAL)
            for e in range(len(eu))
        ]
        rows = np.arange(graph.num_nodes)
        return _Variables(rows, move(graph.pose), graph.pose.copy(), rows, factors)
    try:
        visit_row = graph.rows_of(chain.node)
    except KeyError:
        raise ShapeError(f"the odometry chain of {graph.sequence or 'a graph'} names nodes it does not have") from None
    # Nodes no visit reaches keep one variable at their pose, tied in by their edges.
    lonely = np.setdiff1d(np.arange(graph.num_nodes), visit_row)
    node_row = np.concatenate([visit_row, lonely])
    own_pose = np.vstack([chain.pose, graph.pose[lonely]]).reshape(-1, 3)
    init = move(own_pose)
    head = np.array([int(np.flatnonzero(node_row == r)[0]) for r in range(graph.num_nodes)], dtype=np.int64)
    factors: list[_Between] = []
    for i in range(1, len(chain.node)):
        if chain.start[i]:
            continue
        rel = relative(chain.odom[i - 1], chain.odom[i])
        sigma_xy = config.edge_sigma_xy_m + config.edge_sigma_xy_per_m * float(np.hypot(rel[0], rel[1]))
        sigma_theta = config.edge_sigma_theta_rad + config.edge_sigma_theta_per_rad * abs(float(rel[2]))
        factors.append(_Between(i - 1, i, rel, sigma_xy, sigma_theta, robust=False))
    for r in range(graph.num_nodes):  # the input's loop closures: the visits of one place
        rows = np.flatnonzero(node_row == r)
        for other in rows[1:]:
            dtheta = float(wrap_angle(init[other, 2] - init[rows[0], 2]))
            factors.append(_Between(int(rows[0]), int(other), np.array([0.0, 0.0, dtheta]), config.match_sigma_xy_m,
                                    config.match_sigma_theta_rad, robust=True))
    lonely_set = set(lonely.tolist())
    for e in range(len(eu)):
        if int(eu[e]) in lonely_set or int(ev[e]) in lonely_set:
            a, b = int(head[eu[e]]), int(head[ev[e]])
            factors.append(_Between(a, b, relative(init[a], init[b]),
                                    config.edge_sigma_xy_m + config.edge_sigma_xy_per_m * float(graph.edge_length_m[e]),
                                    config.edge_sigma_theta_rad, robust=True))
    return _Variables(node_row, init, own_pose, head, factors)


def _appearance_factors(
    matches: dict[tuple[int, int], _PairMatch],
    desc_owner: Sequence[np.ndarray],
    kf_pose: Sequence[np.ndarray],
    variables: Sequence[_Variables],
    offsets: np.ndarray,
    config: AlignConfig,
) -> list[_Between]:
    """Robust factors between the views of two recordings that look alike, wherever their maps put them.

    Keyframes of two inputs that are mutual nearest neighbours with cosine ≥
    ``appearance_min_similarity`` saw the same view, so their camera poses agree; the factor ties the
    variables nearest to them (one per node pair, the most similar). These pull maps together that
    registration could only align roughly (each recording's drift bends it differently).
    """
    out: list[_Between] = []
    for (a, b), m in sorted(matches.items()):
        keep = m.cosine >= config.appearance_min_similarity
        pairs, sim = m.pairs[keep], m.cosine[keep]
        if len(pairs):
            best: dict[tuple[int, int], tuple[float, int, int]] = {}
            for (ia, ib), sv in zip(pairs.tolist(), sim.tolist(), strict=True):
                key = (int(desc_owner[a][ia]), int(desc_owner[b][ib]))
                if key not in best or sv > best[key][0]:
                    best[key] = (sv, ia, ib)
            for (na, nb), (_, ia, ib) in sorted(best.items()):
                va, vb = variables[a].nearest(na, kf_pose[a][ia]), variables[b].nearest(nb, kf_pose[b][ib])
                if a == b and va == vb:  # two recordings of one input whose views share a variable
                    continue
                # Predicted va → vb when both cameras stood at one pose: (va → camera) ∘ (vb → camera)⁻¹.
                to_cam_a = relative(variables[a].own_pose[va], kf_pose[a][ia])
                to_cam_b = relative(variables[b].own_pose[vb], kf_pose[b][ib])
                measured = compose(to_cam_a, relative(to_cam_b, np.zeros(3)))
                out.append(_Between(int(offsets[a] + va), int(offsets[b] + vb), measured,
                                    config.appearance_sigma_xy_m, config.appearance_sigma_theta_rad, robust=True))
    return out


def _associate(
    graphs: Sequence[Graph], pair_sim: dict[tuple[int, int], np.ndarray], xy: Sequence[np.ndarray],
    config: AlignConfig,
) -> list[list[tuple[int, int]]]:
    """Fused places: the inputs' nodes (at positions ``xy[k]`` (K_k, 2), common frame) folded in order.

    Each input's nodes link to their best counterpart among the places fused so far and vice versa
    (a place's similarity to a node is the best of its members', ``pair_sim[(j, k)]`` (K_j, K_k));
    links merge places, best score first, while a place spans at most ``match_distance_m``. Returns
    the members (input, row) of every place, in order of first appearance (reference nodes first).
    """
    clusters = _Clusters()
    node_cluster = [np.array([clusters.add(p) for p in xy[0]], dtype=np.int64)]
    for k in range(1, len(graphs)):
        roots = sorted({clusters.find(int(c)) for arr in node_cluster for c in arr})
        root_row = {r: i for i, r in enumerate(roots)}
        fused_xy = np.array([np.mean(clusters.xy[r], axis=0) for r in roots]).reshape(len(roots), 2)
        sim = np.full((len(roots), graphs[k].num_nodes), -1.0, dtype=np.float32)
        for j in range(k):
            place = np.array([root_row[clusters.find(int(c))] for c in node_cluster[j]], dtype=np.int64)
            np.maximum.at(sim, place, pair_sim[(j, k)])
        ids = np.array([clusters.add(p) for p in xy[k]], dtype=np.int64)
        node_cluster.append(ids)
        links = [(score, int(ids[q]), roots[t]) for score, q, t in _best_links(xy[k], fused_xy, sim.T, config)]
        links += [(score, roots[q], int(ids[t])) for score, q, t in _best_links(fused_xy, xy[k], sim, config)]
        for _, a, b in sorted(links):
            clusters.union(a, b, config.match_distance_m)
    order: dict[int, int] = {}
    members: list[list[tuple[int, int]]] = []
    for k, arr in enumerate(node_cluster):
        for r, c in enumerate(arr):
            root = clusters.find(int(c))
            if root not in order:
                order[root] = len(members)
                members.append([])
            members[order[root]].append((k, r))
    return members


def shared_views(pairs: np.ndarray, cosine: np.ndarray, owner_a: np.ndarray, owner_b: np.ndarray, n_a: int,
                 n_b: int, min_similarity: float) -> np.ndarray:
    """Views (n_a, n_b) int64 that each pair of places shares: mutual nearest-neighbour view matches ``pairs``
    (P, 2) rows of a and b with ``cosine`` ≥ ``min_similarity``, counted by the places (``owner_*`` rows) of
    their ends."""
    keep = np.asarray(cosine) >= min_similarity
    counts = np.zeros((n_a, n_b), dtype=np.int64)
    np.add.at(counts, (np.asarray(owner_a)[pairs[keep, 0]], np.asarray(owner_b)[pairs[keep, 1]]), 1)
    return counts


def _match_inputs(
    graphs: Sequence[Graph],
    desc_owner: Sequence[np.ndarray],
    keyframe_pose: Sequence[np.ndarray | None] | None,
    descriptor_groups: Sequence[np.ndarray | None] | None,
    views: Sequence[Views | None] | None,
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], list[np.ndarray | None]]:
    """What registration and the appearance factors match, per input: descriptors, their node rows, camera
    poses and recording groups — an input's views when given, else its keyframes (see :func:`align_graphs`)."""
    if keyframe_pose is not None and len(keyframe_pose) != len(graphs):
        raise ShapeError(f"keyframe_pose needs one entry per graph ({len(graphs)}), got {len(keyframe_pose)}")
    kf_pose: list[np.ndarray] = []
    for k, g in enumerate(graphs):
        given = None if keyframe_pose is None else keyframe_pose[k]
        if given is None:
            kf_pose.append(g.pose[desc_owner[k]].reshape(-1, 3))
            continue
        given = np.asarray(given, dtype=float)
        if given.shape != (len(g.descriptors), 3):
            raise ShapeError(f"keyframe_pose[{k}] must be ({len(g.descriptors)}, 3), got {given.shape}")
        kf_pose.append(given)
    if descriptor_groups is not None and len(descriptor_groups) != len(graphs):
        raise ShapeError(f"descriptor_groups needs one entry per graph ({len(graphs)}), got {len(descriptor_groups)}")
    groups: list[np.ndarray | None] = []
    for k, g in enumerate(graphs):
        given_groups = None if descriptor_groups is None else descriptor_groups[k]
        if given_groups is not None and np.shape(given_groups) != (len(g.descriptors),):
            raise ShapeError(f"descriptor_groups[{k}] must be ({len(g.descriptors)},), got {np.shape(given_groups)}")
        groups.append(given_groups)
    if views is not None and len(views) != len(graphs):
        raise ShapeError(f"views needs one entry per graph ({len(graphs)}), got {len(views)}")
    match_desc = [g.descriptors for g in graphs]
    match_owner = list(desc_owner)
    for k, g in enumerate(graphs):
        v = None if views is None else views[k]
        if v is None:
            continue
        if len(v.descriptors) and v.descriptors.shape[1] != g.descriptors.shape[1]:
            raise ShapeError(f"views[{k}] descriptors are {v.descriptors.shape[1]}-d, the graph's "
                             f"{g.descriptors.shape[1]}-d")
        try:
            match_owner[k] = g.rows_of(v.node)
        except KeyError:
            raise ShapeError(f"views[{k}] name nodes graph {k} does not have") from None
        match_desc[k], kf_pose[k], groups[k] = v.descriptors, v.pose, None
    return match_desc, match_owner, kf_pose, groups


def _register_in_order(
    graphs: Sequence[Graph],
    matches: dict[tuple[int, int], _PairMatch],
    kf_xy: Sequence[np.ndarray],
    config: AlignConfig,
    rng: np.random.Generator,
    assume_same_frame: bool,
    registered: Callable[[int, Graph], None],
) -> list[Registration]:
    """The registration of every input (in processing order) onto the matched keyframes of those before it.

    The first input is the reference (identity); with ``assume_same_frame`` every input is. ``registered``
    is called after each input with its position and graph.
    """
    identity = Registration(np.zeros(3), 0, 0, float("nan"), estimated=False)
    registrations: list[Registration] = [identity]
    for k in range(1, len(graphs)):
        g = graphs[k]
        if assume_same_frame:
            registration = identity
        else:
            ref_xy, new_xy = [], []
            for j in range(k):
                m = matches[(j, k)]
                keep = m.cosine >= config.registration_min_similarity
                moved = apply_se2(registrations[j].transform, kf_xy[j]) if registrations[j].estimated else kf_xy[j]
                ref_xy.append(moved[m.pairs[keep, 0]].reshape(-1, 2))
                new_xy.append(kf_xy[k][m.pairs[keep, 1]].reshape(-1, 2))
            try:
                registration = register_matches(np.concatenate(ref_xy), np.concatenate(new_xy), config, rng)
            except NoMatchError as exc:
                raise NoMatchError(f"graph {k} ({g.sequence or 'unnamed'}): {exc}") from None
        registrations.append(registration)
        registered(k, g)
    return registrations


def _fused_edges(graphs: Sequence[Graph], members: Sequence[Sequence[tuple[int, int]]], node_row: Sequence[np.ndarray],
                 xy: np.ndarray, config: AlignConfig) -> tuple[list[int], list[int], list[EdgeKind], int]:
    """Every input edge between the fused places of its ends (once per pair), after re-routing through
    places only one input saw; returns the ends, kinds and how many edges were split."""
    edges: list[tuple[int, int, EdgeKind, int]] = []
    for k, g in enumerate(graphs):
        eu, ev = node_row[k][g.rows_of(g.edge_u)], node_row[k][g.rows_of(g.edge_v)]
        edges.extend((int(a), int(b), kind, k) for a, b, kind in zip(eu, ev, g.edge_kind, strict=True) if a != b)
    inserted = {c: group[0][0] for c, group in enumerate(members) if len({k for k, _ in group}) == 1}
    edges, splits = _reroute(xy, edges, inserted, config)
    seen: set[tuple[int, int]] = set()
    edge_u: list[int] = []
    edge_v: list[int] = []
    edge_kind: list[EdgeKind] = []
    for a, b, kind, _ in edges:
        key = (min(a, b), max(a, b))
        if a == b or key in seen:
            continue
        seen.add(key)
        edge_u.append(a)
        edge_v.append(b)
        edge_kind.append(kind)
    return edge_u, edge_v, edge_kind, splits


def _fused_graph(graphs: Sequence[Graph], members: Sequence[Sequence[tuple[int, int]]],
                 node_pose: Sequence[np.ndarray], node_cov: Sequence[np.ndarray], desc_owner: Sequence[np.ndarray],
                 config: AlignConfig, dim: int, sequence: str) -> tuple[Graph, int]:
    """The fused map: a node per place (members' mean pose and covariance, their keyframes up to
    ``max_keyframes_per_node``, the majority room) and the inputs' edges between places; returns it and
    how many edges re-routing split."""
    n_fused = len(members)
    node_row = [np.zeros(g.num_nodes, dtype=np.int64) for g in graphs]
    for c, group in enumerate(members):
        for k, r in group:
            node_row[k][r] = c

    # Fused nodes.
    pose = np.zeros((n_fused, 3))
    cov = np.zeros((n_fused, 3, 3))
    gt_xy = np.full((n_fused, 2), np.nan)
    keyframes: list[tuple[int, ...]] = []
    keyframe_images: list[tuple[str, ...]] = []
    segments: list[tuple[int, ...]] = []
    room: list[str | None] = []
    category: list[str | None] = []
    desc_rows: list[np.ndarray] = []
    desc_nodes: list[np.ndarray] = []
    desc_frames: list[np.ndarray] = []
    for c, group in enumerate(members):
        member_pose = np.array([node_pose[k][r] for k, r in group]).reshape(len(group), 3)
        pose[c, :2] = member_pose[:, :2].mean(axis=0)
        pose[c, 2] = circular_mean(member_pose[:, 2])
        cov[c] = np.mean([node_cov[k][r] for k, r in group], axis=0)
        gts = np.array([graphs[k].gt_xy[r] for k, r in group]).reshape(len(group), 2)
        known = np.isfinite(gts).all(axis=1)
        if np.any(known):
            gt_xy[c] = gts[known].mean(axis=0)
        frames_c = [f for k, r in group for f in graphs[k].keyframes[r]]
        images_c = [im for k, r in group for im in graphs[k].keyframe_images[r]]
        d_c = np.concatenate([graphs[k].descriptors[desc_owner[k] == r] for k, r in group], axis=0)
        f_c = np.concatenate([graphs[k].descriptor_frame[desc_owner[k] == r] for k, r in group])
        if len(frames_c) > config.max_keyframes_per_node and len(d_c):
            keep = _select_keyframes(d_c, config.max_keyframes_per_node)
            d_c, f_c = d_c[keep], f_c[keep]
            kept = set(f_c.tolist())
            if len(images_c) == len(frames_c):
                images_c = [im for f, im in zip(frames_c, images_c, strict=True) if f in kept]
            frames_c = [f for f in frames_c if f in kept]
        keyframes.append(tuple(frames_c))
        keyframe_images.append(tuple(images_c))
        segments.append(tuple(s for k, r in group for s in graphs[k].segments[r]))
        weights = [len(graphs[k].keyframes[r]) for k, r in group]
        pick = _majority([graphs[k].room[r] for k, r in group], weights)
        room.append(None if pick is None else graphs[group[pick][0]].room[group[pick][1]])
        category.append(None if pick is None else graphs[group[pick][0]].category[group[pick][1]])
        desc_rows.append(d_c)
        desc_nodes.append(np.full(len(d_c), c, dtype=np.int64))
        desc_frames.append(f_c.astype(np.int64))

    edge_u, edge_v, edge_kind, splits = _fused_edges(graphs, members, node_row, pose[:, :2], config)
    eu_arr, ev_arr = np.array(edge_u, dtype=np.int64), np.array(edge_v, dtype=np.int64)
    length = np.linalg.norm(pose[eu_arr, :2] - pose[ev_arr, :2], axis=1) if len(eu_arr) else np.zeros(0)
    return Graph(
        node_id=np.arange(n_fused, dtype=np.int64), pose=pose, cov=cov, keyframes=tuple(keyframes),
        keyframe_images=tuple(keyframe_images), segments=tuple(segments), gt_xy=gt_xy, room=tuple(room),
        category=tuple(category), edge_u=eu_arr, edge_v=ev_arr, edge_kind=tuple(edge_kind), edge_length_m=length,
        descriptors=np.concatenate(desc_rows, axis=0) if desc_rows else np.zeros((0, dim), np.float32),
        descriptor_node=np.concatenate(desc_nodes), descriptor_frame=np.concatenate(desc_frames),
        pose_frame=PoseFrame.ALIGNED,
        sequence=sequence,
    ), splits


def align_graphs(
    graphs: Sequence[Graph],
    config: AlignConfig,
    *,
    assume_same_frame: bool = False,
    keyframe_pose: Sequence[np.ndarray | None] | None = None,
    chains: Sequence[OdometryChain | None] | None = None,
    descriptor_groups: Sequence[np.ndarray | None] | None = None,
    views: Sequence[Views | None] | None = None,
    progress: ProgressFn | None = None,
) -> AlignResult:
    """Fuse ``graphs`` (two or more maps of one environment) into one map in the frame of ``graphs[0]``.

    Keyframe frame indices must already be unique across the inputs (the stage offsets them per
    recording). ``keyframe_pose[k]`` (M_k, 3), when given, is the camera pose of each of graph k's
    descriptor rows in its pose frame; registration matches keyframes there and appearance factors
    tie the views, otherwise both use their node's pose. ``chains[k]``, when given, lets the joint optimisation work
    from graph k's raw odometry (see :class:`OdometryChain`). ``descriptor_groups[k]`` (M_k,) int,
    when given, labels each descriptor row of graph k with the recording it comes from (an input that
    is itself a fused map): keyframe matches are then mutual per recording. ``views[k]``, when given,
    replaces graph k's keyframes (and ``keyframe_pose[k]``, ``descriptor_groups[k]``) in registration and
    appearance factors by the frames it lists. Raises :class:`NoMatchError` when a
    recording cannot be registered and :class:`ShapeError` on inputs whose descriptors, keyframe
    positions or chains disagree with their graphs.
    """
    progress = progress or no_progress
    graphs = list(graphs)
    if len(graphs) < 2:
        raise ShapeError(f"align needs at least two graphs, got {len(graphs)}")
    dims = {g.descriptors.shape[1] for g in graphs if len(g.descriptors)}
    if len(dims) > 1:
        raise ShapeError(f"the graphs' descriptors differ in dimension ({sorted(dims)}); embed them with one encoder")
    for k, g in enumerate(graphs):
        if g.num_nodes == 0:
            raise ShapeError(f"graph {k} has no nodes")
    rng = np.random.default_rng(config.seed)
    total_steps = len(graphs) + config.association_rounds + 1
    rows = [{int(n): r for r, n in enumerate(g.node_id)} for g in graphs]
    desc_owner = [np.array([rows[k][int(n)] for n in g.descriptor_node], dtype=np.int64) for k, g in enumerate(graphs)]
    if chains is not None and len(chains) != len(graphs):
        raise ShapeError(f"chains needs one entry per graph ({len(graphs)}), got {len(chains)}")
    match_desc, match_owner, kf_pose, groups = _match_inputs(graphs, desc_owner, keyframe_pose, descriptor_groups,
                                                             views)
    kf_xy = [p[:, :2] for p in kf_pose]
    # Every pair of inputs compared once: place similarity and mutual keyframe matches.
    matches = {(j, k): _grouped_pair_match(match_desc[j], match_owner[j], graphs[j].num_nodes, groups[j],
                                           match_desc[k], match_owner[k], graphs[k].num_nodes, groups[k])
               for k in range(len(graphs)) for j in range(k)}
    # An input fusing several recordings keeps the appearance ties between them (key (k, k); appearance only).
    within = {(k, k): _within_match(match_desc[k], match_owner[k], graphs[k].num_nodes, groups[k])
              for k in range(len(graphs)) if groups[k] is not None and len(np.unique(groups[k])) > 1}

    # Inputs are processed in an order fixed by their content (see processing_order), not the order given,
    # so the fused map does not depend on it; the result is expressed in the first given input's frame.
    given = graphs
    order = processing_order(graphs, matches, config)
    position = np.argsort(order)  # (n,) processing position of each given input
    graphs = [given[k] for k in order]
    desc_owner = [desc_owner[k] for k in order]
    match_owner = [match_owner[k] for k in order]
    kf_pose = [kf_pose[k] for k in order]
    kf_xy = [kf_xy[k] for k in order]
    chains = None if chains is None else [chains[k] for k in order]
    matches = _reorder_matches(matches, order)
    within = {(int(position[k]), int(position[k])): m for (k, _), m in within.items()}

    # 1. Registration of every input onto the keyframes of the inputs before it.
    identity = Registration(np.zeros(3), 0, 0, float("nan"), estimated=False)
    registrations = _register_in_order(graphs, matches, kf_xy, config, rng, assume_same_frame,
                                       lambda k, g: progress(k, total_steps, f"registered {g.sequence or k}"))
    registered = [transform_graph(g, r.transform) if r.estimated else g for g, r in zip(graphs, registrations,
                                                                                          strict=True)]

    # 2.–3. Association and joint optimisation; later rounds associate at the optimised positions.
    variables = [_variables(graphs[k], registrations[k], None if chains is None else chains[k], config)
                 for k in range(len(graphs))]
    offsets = np.cumsum([0] + [len(v.node_row) for v in variables])
    init = np.concatenate([v.init for v in variables], axis=0)  # (V, 3)
    own_factors = [dataclasses.replace(f, i=f.i + int(offsets[k]), j=f.j + int(offsets[k]))
                   for k, v in enumerate(variables) for f in v.factors]
    own_factors += _appearance_factors({**matches, **within}, match_owner, kf_pose, variables, offsets, config)
    head_of = [int(offsets[k]) + v.head for k, v in enumerate(variables)]  # (K_k,) variable of each node
    node_pose = [v.node_pose(init[offsets[k]:offsets[k + 1]]) for k, v in enumerate(variables)]
    pair_sim = {key: m.node_sim for key, m in matches.items()}
    if config.match_min_views:  # a place fuses a node only when enough of their views look alike
        for (j, k), m in matches.items():
            shared = shared_views(m.pairs, m.cosine, match_owner[j], match_owner[k], graphs[j].num_nodes,
                                  graphs[k].num_nodes, config.appearance_min_similarity)
            pair_sim[(j, k)] = np.where(shared >= config.match_min_views, m.node_sim, np.float32(-1.0))
    opt = init
    opt_cov = np.full((len(init), 3, 3), np.nan)
    for round_ in range(config.association_rounds):
        members = _associate(graphs, pair_sim, [p[:, :2] for p in node_pose], config)
        factors = list(own_factors)
        for group in members:
            head = int(head_of[group[0][0]][group[0][1]])
            for k, r in group[1:]:
                other = int(head_of[k][r])
                dtheta = float(wrap_angle(init[other, 2] - init[head, 2]))
                factors.append(_Between(head, other, np.array([0.0, 0.0, dtheta]), config.match_sigma_xy_m,
                                        config.match_sigma_theta_rad, robust=True))
        last = round_ == config.association_rounds - 1
        opt, opt_cov = _optimise(init if round_ == 0 else opt, factors, config, covariances=last)
        node_pose = [v.node_pose(opt[offsets[k]:offsets[k + 1]]) for k, v in enumerate(variables)]
        progress(len(graphs) + round_, total_steps, f"association round {round_ + 1}")
    node_cov = []
    for k, v in enumerate(variables):
        cov_k = v.node_cov(opt_cov[offsets[k]:offsets[k + 1]])
        node_cov.append(np.where(np.isfinite(cov_k), cov_k, registered[k].cov))
    if not assume_same_frame:
        # The fused map in the first given input's frame: the rigid fit of its optimised nodes onto its own
        # poses (the processing reference only fixed the gauge of the optimisation). Registrations stay as
        # estimated (rigid fits of keyframe matches), expressed relative to the first input.
        first = int(position[0])
        own = graphs[first]
        to_first = (fit_se2(node_pose[first][:, :2], own.pose[:, :2]) if own.num_nodes >= 2
                    else inverse_se2(registrations[first].transform))
        node_pose = [apply_se2(to_first, p) for p in node_pose]
        rot = pose_rotation(float(to_first[0]))
        node_cov = [rot[None] @ c @ rot.T[None] for c in node_cov]
        if first != 0:  # registrations relative to the first input; the processing reference takes its statistics
            onto_reference = registrations[first]
            from_first = inverse_se2(onto_reference.transform)
            registrations = [dataclasses.replace(r, transform=compose_se2(from_first, r.transform), estimated=True)
                             for r in registrations]
            registrations[0] = dataclasses.replace(onto_reference, transform=registrations[0].transform)
            registrations[first] = identity
            registered = [transform_graph(g, r.transform) if r.estimated else g
                          for g, r in zip(graphs, registrations, strict=True)]
    dim = next(iter(dims)) if dims else 0
    sequences = list(dict.fromkeys(s for g in given for s in g.sequence.split("+") if s))
    fused, splits = _fused_graph(graphs, members, node_pose, node_cov, desc_owner, config, dim, "+".join(sequences))
    progress(total_steps, total_steps, "fused")
    member_ids = tuple(tuple((int(order[k]), int(graphs[k].node_id[r])) for k, r in group) for group in members)
    multi = sum(1 for group in members if len({k for k, _ in group}) > 1)
    merged = sum(len(group) - 1 for group in members)
    optimised = tuple(node_pose[p].copy() for p in position)
    return AlignResult(fused, tuple(registrations[p] for p in position), tuple(registered[p] for p in position),
                       optimised, member_ids, multi, merged, splits)


def processing_order(graphs: Sequence[Graph], matches: dict[tuple[int, int], _PairMatch],
                     config: AlignConfig) -> list[int]:
    """The order in which inputs are registered and associated, from their content alone.

    The reference is the input with the most keyframe matches (cosine ≥ ``registration_min_similarity``)
    to all others — the best connected, so that fewer registrations chain through a poorly matched map;
    each next input is the one with the most matches to those placed already. Ties go to the input with
    more keyframes, then to the smaller sequence name, then to the earlier given position. ``matches``
    holds every pair (j, k), j < k, of the given order.
    """
    n = len(graphs)
    strong = np.zeros((n, n), dtype=np.int64)
    for (j, k), m in matches.items():
        strong[j, k] = strong[k, j] = int(np.count_nonzero(m.cosine >= config.registration_min_similarity))

    def rank(k: int, placed: list[int]) -> tuple[int, int, int]:
        return (int(strong[k, placed].sum()) if placed else 0, int(strong[k].sum()), len(graphs[k].descriptors))

    by_name = sorted(range(n), key=lambda k: (graphs[k].sequence, k))  # max keeps the first of equal ranks
    order: list[int] = []
    while len(order) < n:
        order.append(max((k for k in by_name if k not in order), key=lambda k: rank(k, order)))
    return order


def _reorder_matches(matches: dict[tuple[int, int], _PairMatch], order: Sequence[int]) -> dict[tuple[int, int],
                                                                                               _PairMatch]:
    """``matches`` of the given order re-keyed for the processing ``order``, keyframe pairs sorted by row.

    A pair that changes sides is transposed (place similarity and mutual matches are symmetric); sorting
    the keyframe pairs makes what registration samples independent of which side computed them.
    """
    out: dict[tuple[int, int], _PairMatch] = {}
    for b in range(len(order)):
        for a in range(b):
            ga, gb = int(order[a]), int(order[b])
            if ga < gb:
                m = matches[(ga, gb)]
            else:
                t = matches[(gb, ga)]
                m = _PairMatch(t.node_sim.T, t.pairs[:, ::-1], t.cosine)
            keep = np.lexsort((m.pairs[:, 1], m.pairs[:, 0]))
            out[(a, b)] = _PairMatch(np.ascontiguousarray(m.node_sim), np.ascontiguousarray(m.pairs[keep]),
                                     m.cosine[keep])
    return out
