"""Fusion: fused nodes, kept and re-routed edges, and :func:`align_graphs`, which runs registration,
association, optimisation and fusion."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from vtslam_cli.core.geometry import (
    apply_se2,
    circular_mean,
    compose_se2,
    fit_se2,
    inverse_se2,
    pose_rotation,
    relative,
    wrap_angle,
)
from vtslam_cli.core.mapping.align.associate import (
    _appearance_factors,
    _associate,
    _Between,
    _optimise,
    _PairMatch,
    _Variables,
    _variables,
    consistent_views,
    view_poses,
    view_variables,
)
from vtslam_cli.core.mapping.align.edges import fused_edges
from vtslam_cli.core.mapping.align.guard import GuardStep, PlaceTie, guard_fusions
from vtslam_cli.core.mapping.align.register import (
    _grouped_pair_match,
    _match_inputs,
    _register_in_order,
    _reorder_matches,
    _within_match,
    processing_order,
    shared_views,
    transform_graph,
)
from vtslam_cli.core.mapping.align.types import (
    AlignConfig,
    AlignResult,
    FusionEvidence,
    OdometryChain,
    Registration,
    UndoneFusion,
    Views,
)
from vtslam_cli.core.mapping.graph import Graph, PoseFrame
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


def _fused_graph(graphs: Sequence[Graph], members: Sequence[Sequence[tuple[int, int]]],
                 node_pose: Sequence[np.ndarray], node_cov: Sequence[np.ndarray], desc_owner: Sequence[np.ndarray],
                 config: AlignConfig, dim: int, sequence: str, shared: _Shared) -> tuple[Graph, int]:
    """The fused map: a node per place (members' mean pose and covariance, their keyframes up to
    ``max_keyframes_per_node``, the majority room) and the inputs' edges between places along their driven
    paths (see :mod:`.edges`); returns it and how many edges re-routing split. ``graphs`` are the registered
    inputs, ``node_pose`` their nodes' optimised poses."""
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

    # Each input's edge paths follow its nodes to their optimised poses, then shift to their fused places (the
    # member's own heading kept: a place passed both ways has a mean heading that would swing the path round).
    moved = [g.with_poses(node_pose[k]).with_poses(np.column_stack([pose[node_row[k], :2], node_pose[k][:, 2]]))
             for k, g in enumerate(graphs)]
    edges, splits = fused_edges(moved, members, node_row, pose[:, :2], shared, config)
    eu_arr = np.array([e.a for e in edges], dtype=np.int64)
    ev_arr = np.array([e.b for e in edges], dtype=np.int64)
    length = np.linalg.norm(pose[eu_arr, :2] - pose[ev_arr, :2], axis=1) if len(eu_arr) else np.zeros(0)
    return Graph(
        node_id=np.arange(n_fused, dtype=np.int64), pose=pose, cov=cov, keyframes=tuple(keyframes),
        keyframe_images=tuple(keyframe_images), segments=tuple(segments), gt_xy=gt_xy, room=tuple(room),
        category=tuple(category), edge_u=eu_arr, edge_v=ev_arr, edge_kind=tuple(e.kind for e in edges),
        edge_length_m=length, edge_path=tuple(e.path for e in edges),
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


class _Shared:
    """Views each pair of places of two inputs shares: mutual view matches alike enough
    (``appearance_min_similarity``) whose cameras the current joint estimate puts where one view is seen
    (:func:`consistent_views`)."""

    def __init__(self, graphs: Sequence[Graph], matches: dict[tuple[int, int], _PairMatch],
                 match_owner: Sequence[np.ndarray], view_pose: Sequence[np.ndarray], config: AlignConfig) -> None:
        self.counts: dict[tuple[int, int], np.ndarray] = {}
        self.consistent: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}  # (pairs (P, 2), cosine (P,))
        self.match_owner = match_owner
        for (j, k), m in matches.items():
            ok = consistent_views(view_pose[j][m.pairs[:, 0]], view_pose[k][m.pairs[:, 1]], config)
            self.counts[(j, k)] = shared_views(m.pairs[ok], m.cosine[ok], match_owner[j], match_owner[k],
                                               graphs[j].num_nodes, graphs[k].num_nodes,
                                               config.appearance_min_similarity)
            alike = ok & (m.cosine >= config.appearance_min_similarity)
            self.consistent[(j, k)] = (m.pairs[alike], m.cosine[alike])

    def __call__(self, node: tuple[int, int], k: int, rows: np.ndarray) -> np.ndarray:
        """Views node ``node`` (input, row) shares with rows ``rows`` of input ``k``."""
        i, r = node
        if i == k:
            return np.zeros(len(rows), dtype=np.int64)
        return self.counts[(i, k)][r, rows] if i < k else self.counts[(k, i)][rows, r]

    def best(self, one: tuple[int, int], other: tuple[int, int]) -> tuple[int, int, float] | None:
        """(one's view, other's view, their cosine): the most alike of the views the two places (input, row)
        share; None where they share none (two nodes of one input have no matches)."""
        if one[0] == other[0]:
            return None
        (a, ra), (b, rb) = (one, other) if one[0] < other[0] else (other, one)
        pairs, cosine = self.consistent[(a, b)]
        mine = (self.match_owner[a][pairs[:, 0]] == ra) & (self.match_owner[b][pairs[:, 1]] == rb)
        if not mine.any():
            return None
        best = int(np.flatnonzero(mine)[np.argmax(cosine[mine])])
        va, vb = (int(v) for v in pairs[best])
        return (va, vb, float(cosine[best])) if one[0] < other[0] else (vb, va, float(cosine[best]))


def _pair_similarity(matches: dict[tuple[int, int], _PairMatch], shared: _Shared,
                     config: AlignConfig) -> dict[tuple[int, int], np.ndarray]:
    """Per pair of inputs, the node similarity association scores by; −1 where two places share fewer than
    ``match_min_views`` consistent views (a place fuses a node only when enough of their views look alike
    where the maps put them)."""
    if not config.match_min_views:
        return {key: m.node_sim for key, m in matches.items()}
    return {key: np.where(shared.counts[key] >= config.match_min_views, m.node_sim, np.float32(-1.0))
            for key, m in matches.items()}


def _view_tree(group: Sequence[tuple[int, int]], consistent: _Shared
               ) -> list[tuple[int, int | None, tuple[int, int, float] | None]]:
    """How a fused place's members (input, row) hang together: (member, the member it hangs from, the two's most
    alike shared view pair (parent's view, member's view, cosine)) for every member but the first, in member
    order. The pairs that share a view form a maximum spanning tree by cosine, walked from the first member; a
    part that shares no view with it starts from its own first member, which hangs from nothing (None)."""
    linked = _spanning_links(group, consistent)
    out: list[tuple[int, int | None, tuple[int, int, float] | None]] = []
    reached = [False] * len(group)
    for start in range(len(group)):
        if reached[start]:
            continue
        reached[start] = True
        if start:
            out.append((start, None, None))
        stack = [start]
        while stack:
            i = stack.pop()
            for j, views in linked[i]:
                if not reached[j]:
                    reached[j] = True
                    out.append((j, i, views))
                    stack.append(j)
    return sorted(out, key=lambda row: row[0])


def _spanning_links(group: Sequence[tuple[int, int]], consistent: _Shared
                    ) -> list[list[tuple[int, tuple[int, int, float]]]]:
    """Per member, its neighbours in the maximum spanning forest (Kruskal, by cosine) of the member pairs that
    share a view, each with the pair's most alike views (the member's view, the neighbour's, cosine)."""
    shared = sorted(((views[2], i, j, views) for i in range(len(group)) for j in range(i + 1, len(group))
                     if (views := consistent.best(group[i], group[j])) is not None),
                    key=lambda row: (-row[0], row[1], row[2]))
    component = list(range(len(group)))

    def find(i: int) -> int:
        while component[i] != i:
            i = component[i]
        return i

    linked: list[list[tuple[int, tuple[int, int, float]]]] = [[] for _ in group]
    for _, i, j, (view_i, view_j, cosine) in shared:
        ri, rj = find(i), find(j)
        if ri != rj:
            component[max(ri, rj)] = min(ri, rj)
            linked[i].append((j, (view_i, view_j, cosine)))
            linked[j].append((i, (view_j, view_i, cosine)))
    return linked


def _node_tie(head: int, other: int, init: np.ndarray, config: AlignConfig) -> _Between:
    """A robust "same place" factor between two nodes' own variables: zero translation, the heading difference of
    the initial poses (for members that share no view)."""
    dtheta = float(wrap_angle(init[other, 2] - init[head, 2]))
    return _Between(head, other, np.array([0.0, 0.0, dtheta]), config.match_sigma_xy_m, config.match_sigma_theta_rad,
                    robust=True)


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


class _Joint:
    """The joint pose graph of all inputs (in processing order) and the association rounds over it."""

    def __init__(self, variables: Sequence[_Variables], graphs: Sequence[Graph],
                 matches: dict[tuple[int, int], _PairMatch], match_owner: Sequence[np.ndarray],
                 kf_pose: Sequence[np.ndarray], match_frame: Sequence[np.ndarray], config: AlignConfig) -> None:
        self.variables, self.graphs, self.matches, self.config = variables, graphs, matches, config
        self.match_owner, self.kf_pose = match_owner, kf_pose
        self.offsets = np.cumsum([0] + [len(v.node_row) for v in variables])
        self.init = np.concatenate([v.init for v in variables], axis=0)  # (V, 3)
        self.own = [[dataclasses.replace(f, i=f.i + int(self.offsets[k]), j=f.j + int(self.offsets[k]))
                     for f in v.factors] for k, v in enumerate(variables)]
        self.factors: list[_Between] = [f for own in self.own for f in own]  # + appearance factors (caller)
        self.head_of = [int(self.offsets[k]) + v.head for k, v in enumerate(variables)]
        self.var_of_view = [view_variables(v, match_owner[k], kf_pose[k]) for k, v in enumerate(variables)]
        self.match_frame = match_frame
        self.tie_shared: _Shared | None = None  # the shared views ties are drawn from (None: at the initial poses)

    def view_pose(self, opt: np.ndarray) -> list[np.ndarray]:
        """Every input's view camera poses (M_k, 3) at the joint estimate ``opt``."""
        o = self.offsets
        return [view_poses(opt[o[k]:o[k + 1]], v, self.var_of_view[k], self.kf_pose[k])
                for k, v in enumerate(self.variables)]

    def shared(self, opt: np.ndarray) -> _Shared:
        """Consistent shared views at the joint estimate ``opt``."""
        return _Shared(self.graphs, self.matches, self.match_owner, self.view_pose(opt), self.config)

    def add_appearance(self, matches: dict[tuple[int, int], _PairMatch]) -> None:
        """Appearance factors for the view matches the registration agrees with (:func:`consistent_views` at
        the registered poses: a match that registration contradicts is aliasing, and as a factor it would bend
        the maps towards the wrong place)."""
        view_pose = self.view_pose(self.init)
        kept = {}
        for (a, b), m in matches.items():
            ok = consistent_views(view_pose[a][m.pairs[:, 0]], view_pose[b][m.pairs[:, 1]], self.config)
            kept[(a, b)] = _PairMatch(m.node_sim, m.pairs[ok], m.cosine[ok])
        self.appearance = _appearance_factors(kept, self.match_owner, self.kf_pose, self.variables, self.offsets,
                                              self.config)
        self.factors += self.appearance

    def _view_tie(self, partner: tuple[int, int], member: tuple[int, int], views: tuple[int, int, float],
                  place: int) -> PlaceTie:
        """The "same place" factor between the variables two shared views stand on, measured so that the two
        cameras stand at one spot (heading difference as initially estimated: a place may be passed either way)."""
        (h, _), (k, _), (hv, mv, _) = partner, member, views
        var_h, var_m = int(self.var_of_view[h][hv]), int(self.var_of_view[k][mv])
        i, j = int(self.offsets[h]) + var_h, int(self.offsets[k]) + var_m
        camera_h = relative(self.variables[h].own_pose[var_h], self.kf_pose[h][hv])
        camera_m = relative(self.variables[k].own_pose[var_m], self.kf_pose[k][mv])
        dtheta = float(wrap_angle(self.init[j, 2] - self.init[i, 2]))
        at = camera_h[:2] - pose_rotation(dtheta)[:2, :2] @ camera_m[:2]  # j's position in i's frame
        factor = _Between(i, j, np.array([at[0], at[1], dtheta]), self.config.match_sigma_xy_m,
                          self.config.match_sigma_theta_rad, robust=True)
        return PlaceTie(factor, place, member, partner, (int(self.match_frame[h][hv]), int(self.match_frame[k][mv])))

    def ties(self, members: Sequence[Sequence[tuple[int, int]]]) -> list[PlaceTie]:
        """One robust "same place" factor per member beyond the first of each fused node: to the member it hangs
        from in the tree of the place's most alike shared views (:func:`_view_tree`, :meth:`_view_tie`), or, for
        a part of the place that shares no view with the rest, to the first member's node at zero translation.

        Two nodes of one input share no view, but a node of another can share views with both (a segment of one
        recording that spans two places of the other): each is then tied to it where the views put it, as tied
        to each other at zero translation they would be drawn onto one spot that their own map puts 1-2 m apart.
        """
        consistent = self.tie_shared if self.tie_shared is not None else self.shared(self.init)
        out = []
        for c, group in enumerate(members):
            for child, parent, views in _view_tree(group, consistent):
                if parent is not None and views is not None:
                    out.append(self._view_tie(group[parent], group[child], views, c))
                    continue
                head, member = group[0], group[child]
                factor = _node_tie(int(self.head_of[head[0]][head[1]]), int(self.head_of[member[0]][member[1]]),
                                   self.init, self.config)
                out.append(PlaceTie(factor, c, member, head))
        return out

    def optimise(self, start: np.ndarray, ties: Sequence[PlaceTie], covariances: bool = False
                 ) -> tuple[np.ndarray, np.ndarray]:
        return _optimise(start, self.factors + [t.factor for t in ties], self.config, covariances=covariances)

    def run(self, progress: Callable[[int], None]
            ) -> tuple[list[list[tuple[int, int]]], np.ndarray, np.ndarray, list[GuardStep], _Shared, list[PlaceTie]]:
        """Association rounds, then the guard; returns members, poses, covariances, undone ties, the
        consistent shared views at the final poses and the final ties."""
        config, o = self.config, self.offsets
        opt = self.init
        members: list[list[tuple[int, int]]] = []
        for round_ in range(config.association_rounds):
            shared = self.tie_shared = self.shared(opt)
            node_xy = [v.node_pose(opt[o[k]:o[k + 1]])[:, :2] for k, v in enumerate(self.variables)]
            members = _associate(self.graphs, _pair_similarity(self.matches, shared, config), node_xy, config)
            opt, _ = self.optimise(self.init if round_ == 0 else opt, self.ties(members))
            progress(round_)
        # The guard's reference: the maps under their own factors and the appearance factors, without ties.
        reference = self.optimise(self.init, [])[0] if config.guard_max_rounds else self.init
        members, opt, steps = guard_fusions(members, self.own, self.ties,
                                            lambda start, ties: self.optimise(start, ties)[0], reference, opt, config)
        ties = self.ties(members)
        opt, cov = self.optimise(opt, ties, covariances=True)
        return members, opt, cov, steps, self.shared(opt), ties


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
    match_desc, match_owner, kf_pose, groups, match_frame = _match_inputs(graphs, desc_owner, keyframe_pose,
                                                                          descriptor_groups, views)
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
    match_frame = [match_frame[k] for k in order]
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
    joint = _Joint(variables, graphs, matches, match_owner, kf_pose, match_frame, config)
    joint.add_appearance({**matches, **within})
    members, opt, opt_cov, steps, shared, ties = joint.run(lambda r: progress(len(graphs) + r, total_steps,
                                                                        f"association round {r + 1}"))
    offsets = joint.offsets
    node_pose = [v.node_pose(opt[offsets[k]:offsets[k + 1]]) for k, v in enumerate(variables)]
    node_cov = []
    for k, v in enumerate(variables):
        cov_k = v.node_cov(opt_cov[offsets[k]:offsets[k + 1]])
        node_cov.append(np.where(np.isfinite(cov_k), cov_k, registered[k].cov))
    if not assume_same_frame:
        node_pose, node_cov, registrations, registered = _in_first_frame(graphs, int(position[0]), node_pose,
                                                                         node_cov, registrations, registered)
    sequences = list(dict.fromkeys(s for g in given for s in g.sequence.split("+") if s))
    fused, splits = _fused_graph(graphs, members, node_pose, node_cov, desc_owner, config, dim, "+".join(sequences),
                                 shared)
    progress(total_steps, total_steps, "fused")
    member_ids = tuple(tuple((int(order[k]), int(graphs[k].node_id[r])) for k, r in group) for group in members)
    multi = sum(1 for group in members if len({k for k, _ in group}) > 1)
    merged = sum(len(group) - 1 for group in members)
    optimised = tuple(node_pose[p].copy() for p in position)
    undone = tuple(UndoneFusion(int(order[st.member[0]]), int(graphs[st.member[0]].node_id[st.member[1]]),
                                tuple((int(order[k]), int(graphs[k].node_id[r])) for k, r in st.place),
                                graphs[st.input].sequence, st.value, st.limit, st.residual,
                                st.reason)
                   for st in steps)
    def given_id(k: int, r: int) -> tuple[int, int]:
        return int(order[k]), int(graphs[k].node_id[r])

    evidence = tuple(FusionEvidence(given_id(*t.member), given_id(*t.head), t.frames[1], t.frames[0]) for t in ties)
    return AlignResult(fused, tuple(registrations[p] for p in position), tuple(registered[p] for p in position),
                       optimised, member_ids, multi, merged, splits, undone, evidence)
