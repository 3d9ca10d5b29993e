"""Association and joint optimisation: nodes linked to their counterparts in other maps, and the
pose graph over all inputs."""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Sequence

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from vtslam_cli.core.geometry import (
    apply_se2,
    compose,
    relative,
    wrap_angle,
)
from vtslam_cli.core.mapping.align.register import _PairMatch
from vtslam_cli.core.mapping.align.types import AlignConfig, OdometryChain, Registration
from vtslam_cli.core.mapping.graph import EdgeKind, Graph
from vtslam_cli.core.mapping.pose_graph import PoseGraph, Solver
from vtslam_cli.errors import ShapeError


class _Clusters:
    """Union-find over fused places with complete linkage on their members' positions.

    Each member also keeps its input and its position in that input's own map: two members of one input
    share a place only when their own map puts them within ``same_input_gap_m`` (the recording's own
    odometry and closures say they may be one place).
    """

    def __init__(self) -> None:
        self.parent: list[int] = []
        self.xy: list[list[np.ndarray]] = []
        self.own: list[list[tuple[int, np.ndarray]]] = []

    def add(self, xy: np.ndarray, source: int = -1, own_xy: np.ndarray | None = None) -> int:
        self.parent.append(len(self.parent))
        self.xy.append([np.asarray(xy, dtype=float)])
        self.own.append([(source, np.asarray(xy if own_xy is None else own_xy, dtype=float))])
        return len(self.parent) - 1

    def find(self, i: int) -> int:
        root = i
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[i] != root:
            self.parent[i], i = root, self.parent[i]
        return root

    def _own_conflict(self, ri: int, rj: int, gap_m: float) -> bool:
        """Whether the two places hold members of one input that its own map puts more than ``gap_m`` apart."""
        return any(ka == kb and ka >= 0 and float(np.linalg.norm(pa - pb)) > gap_m
                   for ka, pa in self.own[ri] for kb, pb in self.own[rj])

    def union(self, i: int, j: int, max_extent_m: float, gap_m: float = np.inf) -> bool:
        ri, rj = self.find(i), self.find(j)
        if ri == rj:
            return True
        a, b = np.array(self.xy[ri]), np.array(self.xy[rj])
        if np.max(np.linalg.norm(a[:, None] - b[None], axis=2)) > max_extent_m or self._own_conflict(ri, rj, gap_m):
            return False
        keep, drop = min(ri, rj), max(ri, rj)
        self.parent[drop] = keep
        self.xy[keep].extend(self.xy[drop])
        self.own[keep].extend(self.own[drop])
        self.xy[drop], self.own[drop] = [], []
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
    links merge places, best score first, while a place spans at most ``match_distance_m`` and holds no
    two nodes of one input that its own map (``graphs[k].pose``) puts more than ``same_input_gap_m`` apart. Returns
    the members (input, row) of every place, in order of first appearance (reference nodes first).
    """
    clusters = _Clusters()
    node_cluster = [np.array([clusters.add(p, 0, o) for p, o in zip(xy[0], graphs[0].pose[:, :2], strict=True)],
                             dtype=np.int64)]
    for k in range(1, len(graphs)):
        roots = sorted({clusters.find(int(c)) for arr in node_cluster for c in arr})
        root_row = {r: i for i, r in enumerate(roots)}
        fused_xy = np.array([np.mean(clusters.xy[r], axis=0) for r in roots]).reshape(len(roots), 2)
        sim = np.full((len(roots), graphs[k].num_nodes), -1.0, dtype=np.float32)
        for j in range(k):
            place = np.array([root_row[clusters.find(int(c))] for c in node_cluster[j]], dtype=np.int64)
            np.maximum.at(sim, place, pair_sim[(j, k)])
        ids = np.array([clusters.add(p, k, o) for p, o in zip(xy[k], graphs[k].pose[:, :2], strict=True)],
                       dtype=np.int64)
        node_cluster.append(ids)
        links = [(score, int(ids[q]), roots[t]) for score, q, t in _best_links(xy[k], fused_xy, sim.T, config)]
        links += [(score, roots[q], int(ids[t])) for score, q, t in _best_links(fused_xy, xy[k], sim, config)]
        for _, a, b in sorted(links):
            clusters.union(a, b, config.match_distance_m, config.same_input_gap_m)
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


def view_variables(variables: _Variables, owner: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """The variable (M,) each view stands on: the nearest (own frame) of those of its node ``owner`` (M,) rows."""
    out = np.zeros(len(owner), dtype=np.int64)
    for r in np.unique(owner):
        views = np.flatnonzero(owner == r)
        rows = np.flatnonzero(variables.node_row == r)
        dist = np.linalg.norm(variables.own_pose[rows][None, :, :2] - np.asarray(pose)[views][:, None, :2], axis=2)
        out[views] = rows[np.argmin(dist, axis=1)]
    return out


def view_poses(var_pose: np.ndarray, variables: _Variables, var_of_view: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Camera poses (M, 3) of an input's views in the common frame, carried by their variables' poses
    ``var_pose`` (V_k, 3): each view keeps its pose relative to its variable in the input's own map."""
    if len(var_of_view) == 0:
        return np.zeros((0, 3))
    local = relative(variables.own_pose[var_of_view], np.asarray(pose, dtype=float))
    return compose(var_pose[var_of_view], local)


def consistent_views(pose_a: np.ndarray, pose_b: np.ndarray, config: AlignConfig) -> np.ndarray:
    """Which matched view pairs (camera poses (P, 3) each, common frame) the geometry agrees with: the two
    cameras within ``fusion_view_offset_m`` and, unless ``appearance_max_turn_rad`` is None, facing one way
    within it. A match the geometry contradicts is aliasing, not evidence: a forward camera sees a view
    again only facing the same way, and the appearance factor a match becomes says the two cameras faced one
    way (whatever the lens). On rendered COLD the few matches of cameras facing opposite ways (1-1.5 m apart,
    so within the offset) bent the fused maps most."""
    pose_a, pose_b = np.asarray(pose_a, dtype=float).reshape(-1, 3), np.asarray(pose_b, dtype=float).reshape(-1, 3)
    ok = np.linalg.norm(pose_a[:, :2] - pose_b[:, :2], axis=1) <= config.fusion_view_offset_m
    if config.appearance_max_turn_rad is not None:
        ok &= np.abs(wrap_angle(pose_a[:, 2] - pose_b[:, 2])) <= config.appearance_max_turn_rad
    return ok
