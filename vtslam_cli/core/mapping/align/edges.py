"""The fused map's edges: every input edge between the fused places of its ends, along the path its
recording drove, and re-routing through a place only another recording inserted — only where the recording
drove through it.

No edge without a traversal behind it: an edge of the fused map is an input edge (its recording drove
between its ends) or one half of an input edge split through an inserted node ``n``. A split is made only
when the edge's driven path passes within ``reroute_distance_m`` of ``n`` (the path, not the straight line
between the ends: a straight line cuts corners and crosses walls), the directions agree (``reroute_cosine``)
and ``n`` shares at least ``reroute_min_views`` geometry-consistent views with an end of the edge — the
recording saw ``n``'s place from that stretch, so it drove through it. Each half keeps its part of the path.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np
from scipy.spatial import cKDTree

from vtslam_cli.core.mapping.align.types import AlignConfig
from vtslam_cli.core.mapping.graph import EdgeKind, Graph

__all__ = ["FusedEdge", "fused_edges"]


@dataclasses.dataclass(frozen=True)
class FusedEdge:
    """An edge of the fused map: places ``a`` → ``b``, from input ``source``'s edge between its rows ``ends``."""

    a: int
    b: int
    kind: EdgeKind
    source: int
    ends: tuple[int, int]  # the input edge's node rows in its input
    path: np.ndarray  # (P, 2) driven path a → b, fused frame; (0, 2) where the input edge had none


def _polyline(edge: FusedEdge, xy: np.ndarray) -> np.ndarray:
    return edge.path if len(edge.path) >= 2 else xy[[edge.a, edge.b]]


def _closest_on(path: np.ndarray, p: np.ndarray) -> tuple[float, int, np.ndarray]:
    """Distance from ``p`` (2,) to polyline ``path`` (P, 2), the segment it is closest on, and the point."""
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.clip(np.sum((p[None] - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-12), 0.0, 1.0)
    proj = a + t[:, None] * ab
    dist = np.linalg.norm(proj - p[None], axis=1)
    s = int(np.argmin(dist))
    return float(dist[s]), s, proj[s]


def _split(edge: FusedEdge, node: int, xy: np.ndarray, config: AlignConfig) -> tuple[FusedEdge, FusedEdge] | None:
    """The two halves of ``edge`` through ``node`` when its driven path passes the node, else None."""
    path = _polyline(edge, xy)
    p = xy[node]
    dist, s, proj = _closest_on(path, p)
    d_in, d_out = p - xy[edge.a], xy[edge.b] - p
    n_in, n_out = float(np.linalg.norm(d_in)), float(np.linalg.norm(d_out))
    if dist > config.reroute_distance_m or n_in <= 1e-6 or n_out <= 1e-6:
        return None
    if float(d_in @ d_out) / (n_in * n_out) <= config.reroute_cosine:
        return None
    if len(edge.path) >= 2:
        first, second = np.vstack([path[: s + 1], proj, p]), np.vstack([p, proj, path[s + 1:]])
    else:
        first, second = np.zeros((0, 2)), np.zeros((0, 2))
    return (dataclasses.replace(edge, b=node, kind=EdgeKind.REWIRED, path=first),
            dataclasses.replace(edge, a=node, kind=EdgeKind.REWIRED, path=second))


def _reroute(xy: np.ndarray, edges: list[FusedEdge], inserted: dict[int, tuple[int, int]],
             drove_through: Callable[[tuple[int, int], FusedEdge], bool],
             config: AlignConfig) -> tuple[list[FusedEdge], int]:
    """Split edges through nodes only one input inserted (node → its (input, row)) where ``drove_through``.

    Candidate edges come from a k-d tree on the chords' midpoints: a point of a path of length L lies
    within L / 2 of its chord's midpoint, so the radius is half the longest path plus the split distance.
    An edge split earlier is replaced by its halves.
    """
    if not edges or not inserted:
        return list(edges), 0
    edges = list(edges)
    alive = [True] * len(edges)
    children: dict[int, tuple[int, int]] = {}
    lengths = np.array([float(np.linalg.norm(np.diff(_polyline(e, xy), axis=0), axis=1).sum()) for e in edges])
    tree = cKDTree(np.array([0.5 * (xy[e.a] + xy[e.b]) for e in edges]))
    radius = 0.5 * float(lengths.max()) + config.reroute_distance_m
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
        best: tuple[float, int, tuple[FusedEdge, FusedEdge]] | None = None
        for e in sorted(cand):
            edge = edges[e]
            if edge.source == inserted[node][0] or node in (edge.a, edge.b):
                continue
            halves = _split(edge, node, xy, config)
            if halves is None or not drove_through(inserted[node], edge):
                continue
            dist = _closest_on(_polyline(edge, xy), xy[node])[0]
            if best is None or dist < best[0]:
                best = (dist, e, halves)
        if best is None:
            continue
        _, e, halves = best
        alive[e] = False
        edges.extend(halves)
        alive.extend([True, True])
        children[e] = (len(edges) - 2, len(edges) - 1)
        splits += 1
    return [e for e, keep in zip(edges, alive, strict=True) if keep], splits


def fused_edges(moved: Sequence[Graph], members: Sequence[Sequence[tuple[int, int]]],
                node_row: Sequence[np.ndarray], xy: np.ndarray,
                shared: Callable[[tuple[int, int], int, np.ndarray], np.ndarray],
                config: AlignConfig) -> tuple[list[FusedEdge], int]:
    """Every input edge between the fused places of its ends (once per pair of places: the shortest driven path,
    an edge without one only where no input has one),
    after re-routing; returns the edges and how many were split.

    ``moved[k]`` is input k with its nodes at their fused places (its edge paths follow them), ``node_row[k]``
    the fused place of each of its rows, ``shared((i, r), k, rows)`` the views node r of input i shares with
    rows ``rows`` of input k.
    """
    edges: list[FusedEdge] = []
    for k, g in enumerate(moved):
        ru, rv = g.rows_of(g.edge_u), g.rows_of(g.edge_v)
        for e, (u, v) in enumerate(zip(ru.tolist(), rv.tolist(), strict=True)):
            a, b = int(node_row[k][u]), int(node_row[k][v])
            if a != b:
                edges.append(FusedEdge(a, b, g.edge_kind[e], k, (u, v), g.edge_path[e]))
    inserted = {c: group[0] for c, group in enumerate(members) if len({k for k, _ in group}) == 1}

    def drove_through(node: tuple[int, int], edge: FusedEdge) -> bool:
        if config.reroute_min_views == 0:
            return True
        return int(shared(node, edge.source, np.array(edge.ends)).max()) >= config.reroute_min_views

    edges, splits = _reroute(xy, edges, inserted, drove_through, config)
    # pair of places → (edge index, (no driven path, length)): the shortest driven path, a straight one last
    best: dict[tuple[int, int], tuple[int, tuple[bool, float]]] = {}
    for i, edge in enumerate(edges):
        key = (min(edge.a, edge.b), max(edge.a, edge.b))
        rank = (len(edge.path) < 2, _length(edge, xy))
        if key not in best or rank < best[key][1]:
            best[key] = (i, rank)
    return [edges[i] for i in sorted(i for i, _ in best.values())], splits


def _length(edge: FusedEdge, xy: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(_polyline(edge, xy), axis=0), axis=1).sum())
