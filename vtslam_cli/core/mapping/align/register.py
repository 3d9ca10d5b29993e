"""Registration: descriptor matches between recordings, SE(2) RANSAC on their positions, and the
order the inputs are registered in."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from vtslam_cli.core.geometry import (
    apply_se2,
    fit_se2,
    pose_rotation,
)
from vtslam_cli.core.mapping.align.types import AlignConfig, Registration, Views
from vtslam_cli.core.mapping.graph import Graph, PoseFrame
from vtslam_cli.errors import NoMatchError, ShapeError

__all__ = [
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


def shared_views(pairs: np.ndarray, cosine: np.ndarray, owner_a: np.ndarray, owner_b: np.ndarray, n_a: int,
                 n_b: int, min_similarity: float) -> np.ndarray:
    """Views (n_a, n_b) int64 that each pair of places shares: mutual nearest-neighbour view matches ``pairs``
    (P, 2) rows of a and b with ``cosine`` ≥ ``min_similarity``, counted by the places (``owner_*`` rows) of
    their ends."""
    keep = np.asarray(cosine) >= min_similarity
    counts = np.zeros((n_a, n_b), dtype=np.int64)
    np.add.at(counts, (np.asarray(owner_a)[pairs[keep, 0]], np.asarray(owner_b)[pairs[keep, 1]]), 1)
    return counts


def _keyframe_poses(graphs: Sequence[Graph], desc_owner: Sequence[np.ndarray],
                    keyframe_pose: Sequence[np.ndarray | None] | None) -> list[np.ndarray]:
    """Per input, the camera pose (M_k, 3) of each descriptor row: the given one, else its node's pose."""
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
    return kf_pose


def _descriptor_groups(graphs: Sequence[Graph],
                       descriptor_groups: Sequence[np.ndarray | None] | None) -> list[np.ndarray | None]:
    """Per input, the recording of each descriptor row (None: one recording), checked against its graph."""
    if descriptor_groups is not None and len(descriptor_groups) != len(graphs):
        raise ShapeError(f"descriptor_groups needs one entry per graph ({len(graphs)}), got {len(descriptor_groups)}")
    groups: list[np.ndarray | None] = []
    for k, g in enumerate(graphs):
        given_groups = None if descriptor_groups is None else descriptor_groups[k]
        if given_groups is not None and np.shape(given_groups) != (len(g.descriptors),):
            raise ShapeError(f"descriptor_groups[{k}] must be ({len(g.descriptors)},), got {np.shape(given_groups)}")
        groups.append(given_groups)
    return groups


def _match_inputs(
    graphs: Sequence[Graph],
    desc_owner: Sequence[np.ndarray],
    keyframe_pose: Sequence[np.ndarray | None] | None,
    descriptor_groups: Sequence[np.ndarray | None] | None,
    views: Sequence[Views | None] | None,
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], list[np.ndarray | None], list[np.ndarray]]:
    """What registration and the appearance factors match, per input: descriptors, their node rows, camera
    poses, recording groups and frames — an input's views when given, else its keyframes (see
    :func:`align_graphs`)."""
    kf_pose = _keyframe_poses(graphs, desc_owner, keyframe_pose)
    groups = _descriptor_groups(graphs, descriptor_groups)
    if views is not None and len(views) != len(graphs):
        raise ShapeError(f"views needs one entry per graph ({len(graphs)}), got {len(views)}")
    match_desc = [g.descriptors for g in graphs]
    match_owner = list(desc_owner)
    match_frame = [g.descriptor_frame for g in graphs]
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
        match_desc[k], kf_pose[k], groups[k], match_frame[k] = v.descriptors, v.pose, None, v.frame
    return match_desc, match_owner, kf_pose, groups, match_frame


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
