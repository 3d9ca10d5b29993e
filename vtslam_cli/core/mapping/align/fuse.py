"""Fusion: fused nodes, kept and re-routed edges, and :func:`align_graphs`, which runs registration,
association, optimisation and fusion."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from vtslam_cli.core.geometry import (
    apply_se2,
    circular_mean,
    compose_se2,
    fit_se2,
    inverse_se2,
    pose_rotation,
    wrap_angle,
)
from vtslam_cli.core.mapping.align.associate import _appearance_factors, _associate, _Between, _optimise, _variables
from vtslam_cli.core.mapping.align.register import (
    _grouped_pair_match,
    _match_inputs,
    _PairMatch,
    _register_in_order,
    _reorder_matches,
    _within_match,
    processing_order,
    shared_views,
    transform_graph,
)
from vtslam_cli.core.mapping.align.types import AlignConfig, AlignResult, OdometryChain, Registration, Views
from vtslam_cli.core.mapping.graph import EdgeKind, Graph, PoseFrame
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.errors import ShapeError

__all__ = ["align_graphs"]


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


def _check_inputs(graphs: Sequence[Graph], chains: Sequence[OdometryChain | None] | None) -> int:
    """Refuse inputs that cannot be fused; returns the descriptors' dimension (0 without descriptors)."""
    if len(graphs) < 2:
        raise ShapeError(f"align needs at least two graphs, got {len(graphs)}")
    dims = {g.descriptors.shape[1] for g in graphs if len(g.descriptors)}
    if len(dims) > 1:
        raise ShapeError(f"the graphs' descriptors differ in dimension ({sorted(dims)}); embed them with one encoder")
    for k, g in enumerate(graphs):
        if g.num_nodes == 0:
            raise ShapeError(f"graph {k} has no nodes")
    if chains is not None and len(chains) != len(graphs):
        raise ShapeError(f"chains needs one entry per graph ({len(graphs)}), got {len(chains)}")
    return next(iter(dims)) if dims else 0


def _pair_similarity(graphs: Sequence[Graph], matches: dict[tuple[int, int], _PairMatch],
                     match_owner: Sequence[np.ndarray], config: AlignConfig) -> dict[tuple[int, int], np.ndarray]:
    """Per pair of inputs, the node similarity association scores by; −1 where two places share fewer than
    ``match_min_views`` views (a place fuses a node only when enough of their views look alike)."""
    pair_sim = {key: m.node_sim for key, m in matches.items()}
    if config.match_min_views:
        for (j, k), m in matches.items():
            shared = shared_views(m.pairs, m.cosine, match_owner[j], match_owner[k], graphs[j].num_nodes,
                                  graphs[k].num_nodes, config.appearance_min_similarity)
            pair_sim[(j, k)] = np.where(shared >= config.match_min_views, m.node_sim, np.float32(-1.0))
    return pair_sim


def _same_place_factors(members: Sequence[Sequence[tuple[int, int]]], head_of: Sequence[np.ndarray],
                        init: np.ndarray, config: AlignConfig) -> list[_Between]:
    """A robust "same place" factor from the first member of each fused node to each other member (zero
    translation, the heading difference of the initial poses)."""
    factors = []
    for group in members:
        head = int(head_of[group[0][0]][group[0][1]])
        for k, r in group[1:]:
            other = int(head_of[k][r])
            dtheta = float(wrap_angle(init[other, 2] - init[head, 2]))
            factors.append(_Between(head, other, np.array([0.0, 0.0, dtheta]), config.match_sigma_xy_m,
                                    config.match_sigma_theta_rad, robust=True))
    return factors


def _in_first_frame(graphs: Sequence[Graph], first: int, node_pose: list[np.ndarray], node_cov: list[np.ndarray],
                    registrations: list[Registration], registered: list[Graph]
                    ) -> tuple[list[np.ndarray], list[np.ndarray], list[Registration], list[Graph]]:
    """The fused map in the first given input's frame (processing position ``first``): the rigid fit of its
    optimised nodes onto its own poses (the processing reference only fixed the gauge of the optimisation).
    Registrations stay as estimated (rigid fits of keyframe matches), expressed relative to the first input."""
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
        registrations[first] = Registration(np.zeros(3), 0, 0, float("nan"), estimated=False)
        registered = [transform_graph(g, r.transform) if r.estimated else g
                      for g, r in zip(graphs, registrations, strict=True)]
    return node_pose, node_cov, registrations, registered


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
    dim = _check_inputs(graphs, chains)
    rng = np.random.default_rng(config.seed)
    total_steps = len(graphs) + config.association_rounds + 1
    rows = [{int(n): r for r, n in enumerate(g.node_id)} for g in graphs]
    desc_owner = [np.array([rows[k][int(n)] for n in g.descriptor_node], dtype=np.int64) for k, g in enumerate(graphs)]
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
    pair_sim = _pair_similarity(graphs, matches, match_owner, config)
    opt = init
    opt_cov = np.full((len(init), 3, 3), np.nan)
    for round_ in range(config.association_rounds):
        members = _associate(graphs, pair_sim, [p[:, :2] for p in node_pose], config)
        factors = own_factors + _same_place_factors(members, head_of, init, config)
        last = round_ == config.association_rounds - 1
        opt, opt_cov = _optimise(init if round_ == 0 else opt, factors, config, covariances=last)
        node_pose = [v.node_pose(opt[offsets[k]:offsets[k + 1]]) for k, v in enumerate(variables)]
        progress(len(graphs) + round_, total_steps, f"association round {round_ + 1}")
    node_cov = []
    for k, v in enumerate(variables):
        cov_k = v.node_cov(opt_cov[offsets[k]:offsets[k + 1]])
        node_cov.append(np.where(np.isfinite(cov_k), cov_k, registered[k].cov))
    if not assume_same_frame:
        node_pose, node_cov, registrations, registered = _in_first_frame(graphs, int(position[0]), node_pose,
                                                                         node_cov, registrations, registered)
    sequences = list(dict.fromkeys(s for g in given for s in g.sequence.split("+") if s))
    fused, splits = _fused_graph(graphs, members, node_pose, node_cov, desc_owner, config, dim, "+".join(sequences))
    progress(total_steps, total_steps, "fused")
    member_ids = tuple(tuple((int(order[k]), int(graphs[k].node_id[r])) for k, r in group) for group in members)
    multi = sum(1 for group in members if len({k for k, _ in group}) > 1)
    merged = sum(len(group) - 1 for group in members)
    optimised = tuple(node_pose[p].copy() for p in position)
    return AlignResult(fused, tuple(registrations[p] for p in position), tuple(registered[p] for p in position),
                       optimised, member_ids, multi, merged, splits)
