"""Edges with no traversal behind them: links between places that no recording drove between.

An edge (a, b) is driven when some recording went from a to b directly (consecutive nodes along its frames;
frames without a node skipped), or, on its way out of a (a's frames and the next node's), came within
``radius_m`` (1.5 m) of where it was in b (any of b's frames: b lies on the way, as for a rewired or
passing-close edge), or the same from b. Any other edge links places that no recording drove between.
(Until this figure covered single maps it was a fused map's, judged against b's mean position, which wrongly
counted an edge into a long corridor place entered at its end.)
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from vtslam_cli.core.mapping.graph import Graph
from vtslam_cli.errors import ShapeError

__all__ = ["frame_recordings", "undriven_edges"]


def frame_recordings(frame_offsets: Sequence[int] | None, frame: np.ndarray) -> np.ndarray:
    """Which recording (N,) each of a map's frames ``frame`` (N,) belongs to, from each recording's first frame
    (``frame_offsets``, as a fused map's manifest lists them); all 0 for a map of one recording."""
    if frame_offsets is None or len(frame_offsets) == 0:
        return np.zeros(len(frame), dtype=np.int64)
    return np.searchsorted(np.asarray(frame_offsets, np.int64), np.asarray(frame), side="right") - 1


def _runs(node: np.ndarray) -> list[tuple[int, int, int]]:
    """Runs (node, first frame, last frame) of equal labels along ``node`` (N,), frames labelled −1 skipped."""
    runs: list[tuple[int, int, int]] = []
    for f, n in enumerate(node.tolist()):
        if n < 0:
            continue
        if runs and runs[-1][0] == n:
            runs[-1] = (n, runs[-1][1], f)
        else:
            runs.append((n, f, f))
    return runs


def _passages(frame_node: np.ndarray, recording: np.ndarray
              ) -> tuple[set[tuple[int, int]], dict[int, list[np.ndarray]]]:
    """The node pairs some recording went between directly, and per node the frames of each passage out of
    it (its run of frames and the next node's)."""
    direct: set[tuple[int, int]] = set()
    leaving: dict[int, list[np.ndarray]] = {}
    for r in np.unique(recording):
        frames = np.flatnonzero(recording == r)
        for (a, a0, _), (c, _, c1) in itertools.pairwise(_runs(frame_node[frames])):
            direct.add((min(a, c), max(a, c)))
            span = frames[a0: c1 + 1]
            leaving.setdefault(a, []).append(span)
            leaving.setdefault(c, []).append(span)
    return direct, leaving


def undriven_edges(graph: Graph, frame_node: np.ndarray, gt_xy: np.ndarray, recording: np.ndarray,
                   radius_m: float = 1.5) -> list[int]:
    """Rows of the edges no recording drove between (see the module docstring).

    ``frame_node`` (N,) is each frame's node id (−1: none), ``gt_xy`` (N, 2) its ground-truth position,
    ``recording`` (N,) which recording it belongs to (frames of one recording in time order).
    """
    frame_node, recording = np.asarray(frame_node, np.int64), np.asarray(recording, np.int64)
    gt_xy = np.asarray(gt_xy, float)
    if frame_node.shape != recording.shape or gt_xy.shape != (len(frame_node), 2):
        raise ShapeError(f"frame_node, recording (N,) and gt_xy (N, 2) disagree: {frame_node.shape}, "
                         f"{recording.shape}, {gt_xy.shape}")
    direct, leaving = _passages(frame_node, recording)
    finite = np.isfinite(gt_xy).all(axis=1)
    trees: dict[int, cKDTree | None] = {}

    def place(node: int) -> cKDTree | None:  # where the node's frames were
        if node not in trees:
            points = gt_xy[(frame_node == node) & finite]
            trees[node] = cKDTree(points) if len(points) else None
        return trees[node]

    def passes(a: int, b: int) -> bool:
        tree = place(b)
        if tree is None:
            return False
        for span in leaving.get(a, []):
            points = gt_xy[span[finite[span]]]
            if len(points) and float(tree.query(points, distance_upper_bound=radius_m)[0].min()) <= radius_m:
                return True
        return False

    out = []
    for e, (u, v) in enumerate(zip(graph.edge_u.tolist(), graph.edge_v.tolist(), strict=True)):
        if (min(u, v), max(u, v)) not in direct and not passes(u, v) and not passes(v, u):
            out.append(e)
    return out
