"""Edge paths: the path the robot drove between two places, from the optimised per-frame poses.

An edge the traversal does not support is dropped; see :func:`traversal_paths`. Where the support is the robot
coming near the other place rather than driving straight there, the two frames of that approach must be known
relative to each other (:class:`LinkCertainty`): in a map that drifted, two frames can lie together in the
estimate and metres apart in the building.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree

from vtslam_cli.core.mapping.graph import EdgeKind

_PATH_SPACING_M = 0.1
#: how many of the closest hops towards a place are tried before the approach is given up as unknown
_HOPS_TRIED = 21
#: up to this many loops, chains through any number of them are searched (see :class:`LinkCertainty`)
_CHAIN_LOOPS = 64

#: drift_covs(a, b): covariances (Q, 3, 3) of the raw odometry's relative pose between frames a ≤ b (Q,)
DriftCovariances = Callable[[np.ndarray, np.ndarray], np.ndarray]


def largest_position_variance(cov: np.ndarray) -> np.ndarray:
    """The larger eigenvalue (Q,) of each position block of ``cov`` (Q, 3, 3): the variance along the worst
    direction."""
    a, b, c = cov[:, 0, 0], cov[:, 0, 1], cov[:, 1, 1]
    return 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + b * b)


class LinkCertainty:
    """How well the odometry and the loops it closed know where two frames lie relative to each other.

    The variance of the two frames' relative position (along its worst direction) is the odometry's drift
    between them (``drift_covs``), or, where loops closed, the least sum along a chain that drives from the one
    frame to a loop's end, jumps to the frame that loop tied it to (``loop_variance_m2``, the loop factors' own
    σ²), drives on to the next loop or to the other frame, and so on: a loop makes two frames far apart in time
    as well known as the frames it tied. Variances add along a chain, an approximation that leaves out how one
    leg's heading error swings the next. Chains through any number of loops are searched where a map closed at
    most ``_CHAIN_LOOPS`` of them; beyond that (long recordings, where that search grows with the cube of the
    loops), through one loop, among the 16 that begin nearest the one frame in time and the 16 that end nearest
    the other (the shortest legs).

    Args:
        drift_covs: the odometry's relative covariance between frames (see :data:`DriftCovariances`).
        loops: (L, 2) the frame pairs the accepted loop closures tied.
        loop_variance_m2: the variance (m²) of one tie.
    """

    def __init__(self, drift_covs: DriftCovariances, loops: np.ndarray, loop_variance_m2: float) -> None:
        self.drift_covs = drift_covs
        loops = np.asarray(loops, dtype=np.int64).reshape(-1, 2)
        # each loop both ways: a chain enters at ``enter`` and leaves, after the tie, at ``leave``
        self.enter = np.concatenate([loops[:, 0], loops[:, 1]])
        self.leave = np.concatenate([loops[:, 1], loops[:, 0]])
        self.enter_order = np.argsort(self.enter, kind="stable")
        self.leave_order = np.argsort(self.leave, kind="stable")
        self.tie = loop_variance_m2
        self.chain: np.ndarray | None = None  # (2L, 2L): least variance from entering tie i to leaving tie j
        if 0 < len(loops) <= _CHAIN_LOOPS:
            m = len(self.enter)
            legs = self._variance(np.repeat(self.leave, m), np.tile(self.enter, m)).reshape(m, m)
            chain = np.full((m, m), math.inf)
            np.fill_diagonal(chain, self.tie)
            for _ in range(m):  # relax until no chain through one more loop is surer (at most m rounds)
                longer = np.minimum(chain, np.min(chain[:, :, None] + legs[None, :, :] + self.tie, axis=1))
                if np.array_equal(longer, chain):
                    break
                chain = longer
            self.chain = chain

    def _variance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        if not len(a):
            return np.zeros(0)
        return largest_position_variance(self.drift_covs(np.minimum(a, b), np.maximum(a, b)))

    def sigma_m(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """σ (m) of the position of each frame ``b`` (Q,) relative to frame ``a`` (Q,), along its worst direction."""
        a, b = np.atleast_1d(np.asarray(a, np.int64)), np.atleast_1d(np.asarray(b, np.int64))
        return np.sqrt(np.minimum(self._variance(a, b), self._via_loops(a, b)))

    def within(self, a: np.ndarray, b: np.ndarray, sigma_m: float) -> np.ndarray:
        """Whether each frame pair (``a``, ``b``) (Q,) is known to σ ≤ ``sigma_m``: the chains through the loops
        are searched only where the drift between the two alone is too large."""
        a, b = np.atleast_1d(np.asarray(a, np.int64)), np.atleast_1d(np.asarray(b, np.int64))
        ok = self._variance(a, b) <= sigma_m**2
        unsure = np.flatnonzero(~ok)
        if len(unsure):
            ok[unsure] = self._via_loops(a[unsure], b[unsure]) <= sigma_m**2
        return ok

    def _via_loops(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The least variance (Q,) from each frame ``a`` to frame ``b`` along a chain through at least one loop
        (inf without loops)."""
        m, q = len(self.enter), len(a)
        if not m or not q:
            return np.full(q, math.inf)
        if self.chain is None:  # one loop, among those that begin nearest a in time or end nearest b
            near = [np.union1d(_nearest_in_time(self.enter, self.enter_order, int(x)),
                               _nearest_in_time(self.leave, self.leave_order, int(y)))
                    for x, y in zip(a, b, strict=True)]
            query = np.repeat(np.arange(q), [len(n) for n in near])
            loop = np.concatenate(near)
            total = (self._variance(a[query], self.enter[loop]) + self.tie
                     + self._variance(self.leave[loop], b[query]))
            least = np.full(q, math.inf)
            np.minimum.at(least, query, total)
            return least
        to_enter = self._variance(np.repeat(a, m), np.tile(self.enter, q)).reshape(q, m)  # a to where loop i begins
        from_leave = self._variance(np.tile(self.leave, q), np.repeat(b, m)).reshape(q, m)  # where loop j ends to b
        return np.min(np.min(to_enter[:, :, None] + self.chain[None], axis=1) + from_leave, axis=1)


def _nearest_in_time(frames: np.ndarray, order: np.ndarray, frame: int, count: int = 8) -> np.ndarray:
    """Indices of the ``2 count`` entries of ``frames`` (sorted by ``order``) nearest ``frame`` in time: the legs
    that drift the least."""
    at = int(np.searchsorted(frames[order], frame))
    return order[max(0, at - count): at + count]


def _thin(path: np.ndarray, spacing_m: float = _PATH_SPACING_M) -> np.ndarray:
    """``path`` (P, 2) with a point kept every ``spacing_m`` of its length, and both ends."""
    if len(path) <= 2:
        return path
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    _, first = np.unique(np.floor(arc / spacing_m), return_index=True)
    keep = np.union1d(first, [0, len(path) - 1])
    return path[keep]


def _densify(path: np.ndarray, spacing_m: float = _PATH_SPACING_M) -> tuple[np.ndarray, np.ndarray]:
    """``path`` (P, 2) with points added so that consecutive ones lie at most ``spacing_m`` apart, and for each
    point the index of the nearer of the two ``path`` points it lies between."""
    if len(path) < 2:
        return path, np.arange(len(path))
    step = np.linalg.norm(np.diff(path, axis=0), axis=1)
    count = np.maximum(1, np.ceil(step / spacing_m).astype(np.int64))
    seg = np.repeat(np.arange(len(step)), count)
    frac = (np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)) / np.repeat(count, count)
    points = np.vstack([path[seg] + frac[:, None] * (path[seg + 1] - path[seg]), path[-1:]])
    return points, np.concatenate([seg + (frac > 0.5), [len(path) - 1]])


def _passages(var_node: np.ndarray, rep: np.ndarray) -> dict[tuple[int, int], tuple[int, int]]:
    """Each pair of nodes the robot went between directly (consecutive segments), key (u, v) with u < v, and the
    frames (at u's side, at v's side) of the shortest such passage."""
    passages: dict[tuple[int, int], tuple[int, int]] = {}
    for s in range(len(var_node) - 1):
        a, b = int(var_node[s]), int(var_node[s + 1])
        if a == b or a < 0 or b < 0:
            continue
        key = (min(a, b), max(a, b))
        ends = (int(rep[s]), int(rep[s + 1])) if a < b else (int(rep[s + 1]), int(rep[s]))
        best = passages.get(key)
        if best is None or abs(ends[1] - ends[0]) < abs(best[1] - best[0]):
            passages[key] = ends
    return passages


def _frames_between(a: int, b: int) -> np.ndarray:
    """Frame indices from ``a`` to ``b`` inclusive, in that order (either way)."""
    return np.arange(a, b + 1) if a <= b else np.arange(a, b - 1, -1)


class _Traversal:
    """The optimised frame positions grouped by node, to find where the robot came close to a node."""

    def __init__(self, xy: np.ndarray, frame_node: np.ndarray, frame_rep: np.ndarray, k: int,
                 passages: dict[tuple[int, int], tuple[int, int]], hop_m: float,
                 trusted: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> None:
        self.xy, self.frame_rep, self.hop_m, self.trusted = xy, frame_rep, hop_m, trusted
        self.order = np.argsort(frame_node, kind="stable")
        self.bounds = np.searchsorted(frame_node[self.order], np.arange(k + 1))
        self.trees: dict[int, tuple[cKDTree, np.ndarray] | None] = {}
        self.leaving: dict[int, list[np.ndarray]] = {}  # node → frame sequences (F,) leaving it
        for (u, v), (a, b) in passages.items():
            self.leaving.setdefault(u, []).append(_frames_between(a, b))
            self.leaving.setdefault(v, []).append(_frames_between(b, a))

    def along(self, a: int, b: int) -> np.ndarray:
        """Positions (F, 2) of frames ``a`` to ``b``, in that order."""
        return self.xy[a: b + 1] if a <= b else self.xy[b: a + 1][::-1]

    def frames_of(self, node: int) -> np.ndarray:
        return self.order[self.bounds[node]: self.bounds[node + 1]]

    def tree_of(self, node: int) -> tuple[cKDTree, np.ndarray] | None:
        if node not in self.trees:
            frames = self.frames_of(node)
            self.trees[node] = (cKDTree(self.xy[frames]), frames) if len(frames) else None
        return self.trees[node]

    def _to_rep(self, g: int) -> np.ndarray:
        return self.along(g, int(self.frame_rep[g]))

    def approach(self, side: int, other: int) -> tuple[float, np.ndarray] | None:
        """Closest trusted way from ``side`` to ``other``'s frames: (hop length, path side → other), None
        beyond hop_m or where no hop is trusted.

        A hop leaves from one of ``side``'s own frames or from a point along a passage out of it, to the closest
        of ``other``'s frames; between frames f and g it stands only where ``trusted(f, g)``.
        """
        target = self.tree_of(other)
        if target is None:
            return None
        tree, frames = target
        best: tuple[float, np.ndarray] | None = None
        own = self.frames_of(side)
        if len(own):  # among its own frames
            dist, idx = tree.query(self.xy[own], distance_upper_bound=self.hop_m)
            i = self._closest_trusted(dist, own, frames, idx)
            if i is not None:
                f, g = int(own[i]), int(frames[idx[i]])
                best = (float(dist[i]), np.vstack([self.along(int(self.frame_rep[f]), f), self._to_rep(g)]))
        for walk in self.leaving.get(side, []):  # along a passage out of it
            points, origin = _densify(self.xy[walk])
            dist, idx = tree.query(points, distance_upper_bound=self.hop_m)
            if best is not None:
                dist = np.where(dist < best[0], dist, np.inf)
            i = self._closest_trusted(dist, walk[origin], frames, idx)
            if i is not None:
                best = (float(dist[i]), np.vstack([points[: i + 1], self._to_rep(int(frames[idx[i]]))]))
        return best

    def _closest_trusted(self, dist: np.ndarray, start: np.ndarray, frames: np.ndarray, idx: np.ndarray
                         ) -> int | None:
        """The hop of least finite ``dist`` among the closest ``_HOPS_TRIED`` whose frames (``start[i]``,
        ``frames[idx[i]]``) are trusted: the closest first, then the next 4, then the next 16 (most closest hops
        are trusted, and a hop that only far-off frames would support is not the robot's way)."""
        near = np.flatnonzero(np.isfinite(dist))
        near = near[np.argsort(dist[near], kind="stable")][:_HOPS_TRIED]
        batch = 1
        while len(near):
            head, near = near[:batch], near[batch:]
            trusted = self.trusted(start[head], frames[idx[head]])
            if trusted.any():
                return int(head[np.argmax(trusted)])
            batch *= 4
        return None

    def path(self, u: int, v: int) -> np.ndarray | None:
        """The middle of edge (u, v)'s path (u's side first) by the closer approach either way; None if neither."""
        forward, backward = self.approach(u, v), self.approach(v, u)
        if forward is None and backward is None:
            return None
        if backward is None or (forward is not None and forward[0] <= backward[0]):
            return forward[1]  # type: ignore[index]
        return backward[1][::-1]


def _reconnect(kept: dict[tuple[int, int], EdgeKind], passages: dict[tuple[int, int], tuple[int, int]],
               k: int) -> list[tuple[int, int]]:
    """Passages to restore as sequential edges so that consecutive places dropped apart are connected again."""
    parent = list(range(k))

    def root(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for u, v in kept:
        parent[root(u)] = root(v)
    restored = []
    for key, _ in sorted(passages.items(), key=lambda item: min(item[1])):
        u, v = key
        if root(u) != root(v):
            parent[root(u)] = root(v)
            restored.append(key)
    return restored


def traversal_paths(edges: dict[tuple[int, int], EdgeKind], var_node: np.ndarray, rep: np.ndarray,
                    frame_node: np.ndarray, frame_rep: np.ndarray, opt: np.ndarray, node_pose: np.ndarray,
                    hop_m: float, certainty: LinkCertainty | None = None, max_sigma_m: float = math.inf
                    ) -> tuple[dict[tuple[int, int], EdgeKind], dict[tuple[int, int], np.ndarray]]:
    """The edges a traversal supports, each with the path the robot drove between its nodes.

    A *passage* is the robot going from one node straight to another (consecutive segments; its path
    is the optimised poses ``opt`` from one segment's representative to the other's). An edge (u, v),
    u < v, is supported by a passage between u and v (the shortest one is its path), else by the
    robot coming within ``hop_m`` of v's frames on its way out of u (or of u's frames leaving v): along
    a passage out of the one node, or among its own frames (each frame's path starting from its
    segment's representative ``frame_rep``), to the closest point, across, and along the other node's
    frames to their representative. Such a hop, between frames f and g, stands only where ``certainty``
    knows g relative to f to σ ≤ ``max_sigma_m`` (every hop stands without one). Unsupported edges are
    dropped; where that leaves two consecutive places unconnected, the passage between them becomes a
    sequential edge again. Paths run from node u's pose to node v's.
    """
    passages = _passages(var_node, rep)

    def trusted(f: np.ndarray, g: np.ndarray) -> np.ndarray:
        return np.ones(len(f), bool) if certainty is None else certainty.within(f, g, max_sigma_m)

    walk = _Traversal(opt[:, :2], frame_node, frame_rep, len(node_pose), passages, hop_m, trusted)

    def framed(u: int, v: int, middle: np.ndarray) -> np.ndarray:
        return _thin(np.vstack([node_pose[u, :2], middle, node_pose[v, :2]]))

    kept: dict[tuple[int, int], EdgeKind] = {}
    paths: dict[tuple[int, int], np.ndarray] = {}
    for key, kind in edges.items():
        middle = walk.along(*passages[key]) if key in passages else walk.path(*key)
        if middle is not None:
            kept[key], paths[key] = kind, framed(*key, middle)
    for key in _reconnect(kept, passages, len(node_pose)):
        kept[key], paths[key] = EdgeKind.SEQUENTIAL, framed(*key, walk.along(*passages[key]))
    return kept, paths
