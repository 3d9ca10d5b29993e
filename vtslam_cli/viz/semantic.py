"""Figures of a labelled map: nodes annotated with their top objects, and a route to a query's goal."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from vtslam_cli.core.mapping.graph import Graph
from vtslam_cli.io.artefacts import atomic_path

if TYPE_CHECKING:
    from vtslam_cli.io.labels_store import NodeLabel
    from vtslam_cli.stages.query import RouteAnswer, SemanticMap

__all__ = ["annotate_objects", "draw_graph", "save_route_figure"]


def draw_graph(ax: Axes, graph: Graph, *, color: str = "0.6") -> None:
    """Edges as thin lines along their driven paths (straight where an edge has none) and nodes as dots, in the
    graph's pose frame (m)."""
    for e in range(graph.num_edges):
        path = graph.path_of(e)
        ax.plot(path[:, 0], path[:, 1], color=color, lw=0.8, zorder=1)
    ax.scatter(graph.pose[:, 0], graph.pose[:, 1], s=14, color="0.35", zorder=2)


def annotate_objects(ax: Axes, node_xy: np.ndarray, labels: Sequence[NodeLabel], *, top: int = 2,
                     fontsize: float = 6.0) -> None:
    """Write each node's room type and its ``top`` objects next to it (``node_xy`` (K, 2) m, rows = labels).

    Meant for any map figure (``vtslam plot map`` can call it with its axes).
    """
    node_xy = np.asarray(node_xy, dtype=np.float64).reshape(-1, 2)
    for (x, y), label in zip(node_xy, labels, strict=True):
        objects = ", ".join(label.objects.objects[:top])
        text = label.room_type or ""
        if objects:
            text = f"{text}: {objects}" if text else objects
        if text:
            ax.annotate(text, (x, y), xytext=(3, 3), textcoords="offset points", fontsize=fontsize, color="0.15",
                        zorder=4)


def save_route_figure(path: Path, smap: SemanticMap, result: RouteAnswer) -> Path:
    """PNG of the map with annotated nodes, the route (start ○ → goal ★) and the query as title."""
    fig, ax = plt.subplots(figsize=(8, 6), dpi=120)
    try:
        graph = smap.graph
        draw_graph(ax, graph)
        annotate_objects(ax, graph.pose[:, :2], smap.labels)
        xy = result.positions
        ax.plot(result.path[:, 0], result.path[:, 1], color="tab:red", lw=2.2, zorder=3,
                label=f"route {result.route.length_m:.1f} m (along the driven paths)")
        ax.scatter(xy[0, 0], xy[0, 1], s=80, facecolors="white", edgecolors="tab:red", lw=2, zorder=5,
                   label=f"start (node {result.start})")
        ax.scatter(xy[-1, 0], xy[-1, 1], s=180, marker="*", color="tab:red", zorder=5,
                   label=f"goal (node {result.goal})")
        if result.start_xy is not None:  # the position asked for, joined to the node the route starts at
            sx, sy = result.start_xy
            ax.plot([sx, xy[0, 0]], [sy, xy[0, 1]], color="tab:red", lw=1.2, ls="--", zorder=3)
            ax.scatter(sx, sy, s=60, marker="x", color="tab:red", zorder=5,
                       label=f"from ({sx:.1f}, {sy:.1f}), {result.start_offset_m:.1f} m from node {result.start}")
        ax.set_title(f"{result.answer.query!r} → node {result.goal}")
        ax.set_xlabel(f"x (m, {graph.pose_frame.value} frame)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(loc="best", fontsize=8)
        path = Path(path)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", bbox_inches="tight")
    finally:
        plt.close(fig)
    return path
