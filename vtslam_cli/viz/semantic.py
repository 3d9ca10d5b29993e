"""Figures of a labelled map: nodes annotated with their top objects, and a route to a query's goal."""

from __future__ import annotations

import itertools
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

__all__ = ["annotate_objects", "draw_graph", "save_route_figure", "stacked_label_offsets"]


def draw_graph(ax: Axes, graph: Graph, *, color: str = "0.6") -> None:
    """Edges as thin lines along their driven paths (straight where an edge has none) and nodes as dots, in the
    graph's pose frame (m)."""
    for e in range(graph.num_edges):
        path = graph.path_of(e)
        ax.plot(path[:, 0], path[:, 1], color=color, lw=0.8, zorder=1)
    ax.scatter(graph.pose[:, 0], graph.pose[:, 1], s=14, color="0.35", zorder=2)


#: Offset (points) of a node's label from the node, right and up.
LABEL_OFFSET_PT = 3.0
#: Width of a label character and height of a label line, in multiples of the font size (a rough upper bound
#: for the sans-serif font of the figures, enough to keep labels apart).
CHAR_WIDTH_EM, LINE_HEIGHT_EM = 0.6, 1.25


def stacked_label_offsets(anchor_pt: np.ndarray, width_pt: np.ndarray, height_pt: float) -> np.ndarray:
    """Vertical offsets (K,) in points that keep labels from overlapping: label k is a box ``width_pt[k]`` ×
    ``height_pt`` whose lower left corner sits :data:`LABEL_OFFSET_PT` right of and above its node
    (``anchor_pt`` (K, 2), display points), moved a line up, a line down, two lines up … , in order, to the
    nearest place that clears every label placed before it. Nodes a few centimetres apart (the visits of one
    place, a stay beside its place) otherwise print their labels on top of each other."""
    anchor_pt = np.asarray(anchor_pt, dtype=np.float64).reshape(-1, 2)
    width_pt = np.asarray(width_pt, dtype=np.float64).reshape(-1)
    offsets = np.full(len(anchor_pt), LABEL_OFFSET_PT)
    placed: list[tuple[float, float, float, float]] = []  # x0, x1, y0, y1 of the labels placed so far
    for k, ((x, y), w) in enumerate(zip(anchor_pt, width_pt, strict=True)):
        x0, x1 = x + LABEL_OFFSET_PT, x + LABEL_OFFSET_PT + w
        for step in itertools.count():
            lines = (step + 1) // 2 * (1 if step % 2 else -1)  # 0, +1, -1, +2, -2, …
            y0 = y + LABEL_OFFSET_PT + lines * height_pt
            if not any(x0 < b1 and b0 < x1 and y0 < c1 and c0 < y0 + height_pt for b0, b1, c0, c1 in placed):
                break
        offsets[k] = y0 - y
        placed.append((x0, x1, y0, y0 + height_pt))
    return offsets


def annotate_objects(ax: Axes, node_xy: np.ndarray, labels: Sequence[NodeLabel], *, top: int = 2,
                     fontsize: float = 6.0) -> None:
    """Write each node's room type and its ``top`` objects next to it (``node_xy`` (K, 2) m, rows = labels),
    stacked where nodes lie too close for their labels (:func:`stacked_label_offsets`, at the axes' limits when
    called: draw the map first).

    Meant for any map figure (``vtslam plot map`` can call it with its axes).
    """
    node_xy = np.asarray(node_xy, dtype=np.float64).reshape(-1, 2)
    texts = []
    for label in labels:
        objects = ", ".join(label.objects.objects[:top])
        text = label.room_type or ""
        if objects:
            text = f"{text}: {objects}" if text else objects
        texts.append(text)
    if len(texts) != len(node_xy):
        raise ValueError(f"{len(texts)} labels for {len(node_xy)} nodes")
    shown = [k for k, text in enumerate(texts) if text]
    if not shown:
        return
    anchor_pt = ax.transData.transform(node_xy[shown]) * 72.0 / ax.figure.dpi
    widths = np.array([len(texts[k]) * CHAR_WIDTH_EM * fontsize for k in shown])
    offsets = stacked_label_offsets(anchor_pt, widths, LINE_HEIGHT_EM * fontsize)
    for k, dy in zip(shown, offsets, strict=True):
        ax.annotate(texts[k], tuple(node_xy[k]), xytext=(LABEL_OFFSET_PT, dy), textcoords="offset points",
                    fontsize=fontsize, color="0.15", zorder=4)


def save_route_figure(path: Path, smap: SemanticMap, result: RouteAnswer) -> Path:
    """PNG of the map with annotated nodes, the route (start ○ → goal ★) and the query as title."""
    fig, ax = plt.subplots(figsize=(8, 6), dpi=120)
    try:
        graph = smap.graph
        draw_graph(ax, graph)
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
        ax.apply_aspect()  # the final limits, so that the labels are kept apart at the scale they are drawn
        annotate_objects(ax, graph.pose[:, :2], smap.labels)
        ax.legend(loc="best", fontsize=8)
        path = Path(path)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", bbox_inches="tight")
    finally:
        plt.close(fig)
    return path
