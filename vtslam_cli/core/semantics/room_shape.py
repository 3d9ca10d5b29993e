"""Corridors recognised from the map's shape, not from objects.

A corridor holds few objects of its own (a plant, a bench, a clock also stand in offices and on
stairs), so objects alone cannot tell it; its place in the map can: the robot's path through it is
long and narrow, and it leads to many other places (a doorway each). A node is *corridor-shaped* when
the extent of its frames' positions along their main axis is at least ``min_length_m``, that length is at
least ``min_elongation`` times the extent across, and the node has at least ``min_neighbours`` neighbours
in the graph. Extents are the 5–95 % quantile ranges of the positions projected on their principal
axes, so one odometry jump does not make a room long.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from vtslam_cli.errors import ShapeError

__all__ = ["CorridorShape", "PlaceShape", "corridor_shaped", "place_shapes"]


@dataclasses.dataclass(frozen=True)
class PlaceShape:
    """How a node's frames lie: extent along and across their main axis (m), and its neighbours in the graph."""

    length_m: float
    width_m: float
    neighbours: int

    @property
    def elongation(self) -> float:
        """Length over width; the width is at least 0.25 m (a straight drive has none)."""
        return self.length_m / max(self.width_m, 0.25)


@dataclasses.dataclass(frozen=True)
class CorridorShape:
    """Thresholds of :func:`corridor_shaped` (config ``label.corridor_*``)."""

    min_length_m: float = 4.0
    min_elongation: float = 3.0
    min_neighbours: int = 3


def _extents(positions: np.ndarray) -> tuple[float, float]:
    if len(positions) < 2:
        return 0.0, 0.0
    centred = positions - positions.mean(axis=0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    span = [float(np.quantile(v, 0.95) - np.quantile(v, 0.05)) for v in (centred @ axes[0], centred @ axes[1])]
    return span[0], span[1]


def place_shapes(node_id: np.ndarray, edge_u: np.ndarray, edge_v: np.ndarray,
                 positions: Sequence[np.ndarray]) -> list[PlaceShape]:
    """The :class:`PlaceShape` of each node: ``positions[i]`` (n_i, 2) are node ``node_id[i]``'s frame positions (m)."""
    node_id = np.asarray(node_id, dtype=np.int64).reshape(-1)
    if len(positions) != len(node_id):
        raise ShapeError(f"positions for {len(positions)} nodes but {len(node_id)} node ids")
    neighbours: dict[int, set[int]] = {int(n): set() for n in node_id}
    for u, v in zip(np.asarray(edge_u).tolist(), np.asarray(edge_v).tolist(), strict=True):
        if u != v:
            neighbours.setdefault(int(u), set()).add(int(v))
            neighbours.setdefault(int(v), set()).add(int(u))
    out = []
    for node, pos in zip(node_id.tolist(), positions, strict=True):
        pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
        pos = pos[np.isfinite(pos).all(axis=1)]
        length, width = _extents(pos)
        out.append(PlaceShape(length, width, len(neighbours[int(node)])))
    return out


def corridor_shaped(shape: PlaceShape, thresholds: CorridorShape = CorridorShape()) -> bool:
    """Whether a node is long, narrow and leads to many places (see the module docstring)."""
    return (shape.length_m >= thresholds.min_length_m and shape.elongation >= thresholds.min_elongation
            and shape.neighbours >= thresholds.min_neighbours)
