"""Shortest routes over a topological map's edges (Dijkstra, ``scipy.sparse.csgraph``)."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence

import numpy as np

from vtslam_cli.errors import NoMatchError, ShapeError

__all__ = ["Route", "nearest_node", "shortest_route"]


@dataclasses.dataclass(frozen=True)
class Route:
    """A path of node ids from the start to the goal with its length (m, in the graph's pose frame)."""

    nodes: tuple[int, ...]
    length_m: float
    leg_length_m: tuple[float, ...]  # (len(nodes) - 1,) length of each edge walked


def nearest_node(node_id: np.ndarray, node_xy: np.ndarray, xy: Sequence[float]) -> int:
    """Id of the node nearest (Euclidean) to position ``xy`` (m, graph pose frame)."""
    node_xy = np.asarray(node_xy, dtype=np.float64)
    point = np.asarray(xy, dtype=np.float64).reshape(-1)
    if node_xy.ndim != 2 or node_xy.shape[1] != 2 or point.shape != (2,):
        raise ShapeError(f"nearest_node needs node_xy (K, 2) and xy (2,), got {node_xy.shape} and {point.shape}")
    if len(node_xy) == 0:
        raise ShapeError("nearest_node: the map has no nodes")
    return int(np.asarray(node_id)[int(np.argmin(np.linalg.norm(node_xy - point, axis=1)))])


def shortest_route(
    node_id: np.ndarray,
    edge_u: np.ndarray,
    edge_v: np.ndarray,
    edge_length_m: np.ndarray,
    start: int,
    goals: Sequence[int],
) -> Route:
    """Shortest undirected path from node ``start`` to the nearest (by path length) of ``goals``.

    Edges are undirected with non-negative lengths (m); the goal reached first wins ties in the
    order given. Raises ``NoMatchError`` when no goal can be reached from the start.
    """
    node_id = np.asarray(node_id, dtype=np.int64)
    u = np.asarray(edge_u, dtype=np.int64)
    v = np.asarray(edge_v, dtype=np.int64)
    length = np.asarray(edge_length_m, dtype=np.float64)
    if not (u.shape == v.shape == length.shape) or u.ndim != 1:
        raise ShapeError(f"edges must be (E,) arrays of equal length, got {u.shape}, {v.shape}, {length.shape}")
    if np.any(~np.isfinite(length)) or np.any(length < 0):
        raise ShapeError("edge lengths must be finite and non-negative")
    row = {int(n): i for i, n in enumerate(node_id.tolist())}
    missing = [n for n in (start, *goals) if int(n) not in row]
    if missing:
        raise ShapeError(f"unknown node ids {missing[:5]}")
    if not goals:
        raise ShapeError("shortest_route needs at least one goal")
    k = len(node_id)
    rows_u = np.array([row[int(a)] for a in u], dtype=np.int64)
    rows_v = np.array([row[int(b)] for b in v], dtype=np.int64)
    # Zero-length edges would vanish from a sparse matrix (give them a negligible length); of parallel
    # edges the shortest counts.
    pairs: dict[tuple[int, int], float] = {}
    for a, b, w in zip(rows_u.tolist(), rows_v.tolist(), np.maximum(length, 1e-9).tolist(), strict=True):
        key = (min(a, b), max(a, b))
        pairs[key] = min(w, pairs.get(key, np.inf))
    ends = np.array(list(pairs), dtype=np.int64).reshape(-1, 2)
    from scipy.sparse import coo_matrix  # imported here: 0.4 s that every cold `vtslam query` would pay
    from scipy.sparse.csgraph import dijkstra

    matrix = coo_matrix((list(pairs.values()), (ends[:, 0], ends[:, 1])), shape=(k, k)).tocsr()
    dist, pred = dijkstra(matrix, directed=False, indices=row[int(start)], return_predecessors=True)
    goal_rows = [row[int(g)] for g in goals]
    reachable = [g for g in goal_rows if np.isfinite(dist[g])]
    if not reachable:
        raise NoMatchError(f"no route from node {start} to node(s) {list(goals)[:5]}: they are not connected")
    goal = min(reachable, key=lambda g: (dist[g], goal_rows.index(g)))
    path = [goal]
    while path[-1] != row[int(start)]:
        path.append(int(pred[path[-1]]))
    path.reverse()
    legs = [pairs[(min(a, b), max(a, b))] for a, b in itertools.pairwise(path)]
    legs = [0.0 if leg <= 1e-9 else leg for leg in legs]
    return Route(tuple(int(node_id[p]) for p in path), float(sum(legs)), tuple(legs))
