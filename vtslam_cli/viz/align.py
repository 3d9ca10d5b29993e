"""The alignment figure: each recording's map in its own colour after registration, and the fused map.

Left: every input graph of ``vtslam align`` moved by its registration into the aligned frame,
before fusion and joint optimisation, one colour per input. Right: the fused map as
:func:`vtslam_cli.viz.graph.plot_map` draws any map (nodes by room, edges by kind), with the places
that two or more recordings saw ringed. With a floor plan both panels are drawn in its frame through
the fused map's SE(2) fit onto ground truth.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.lines import Line2D

from vtslam_cli.core.floorplan import Floorplan
from vtslam_cli.core.mapping.graph import Graph
from vtslam_cli.io.artefacts import atomic_path
from vtslam_cli.viz.graph import display_transform, plot_map
from vtslam_cli.viz.semantic import annotate_objects

if TYPE_CHECKING:
    from vtslam_cli.io.labels_store import NodeLabel

__all__ = ["ALIGN_PNG", "save_alignment_figure"]

ALIGN_PNG = "align.png"


def save_alignment_figure(
    path: Path,
    fused: Graph,
    inputs: Sequence[tuple[str, Graph]],
    *,
    shared: np.ndarray | None = None,
    floorplan: Floorplan | None = None,
    title: str = "",
    labels: Sequence[NodeLabel] | None = None,
) -> Path:
    """Write the two-panel PNG.

    Args:
        path: where the PNG goes.
        fused: the fused graph (aligned frame).
        inputs: (label, graph) of each input, already moved into the aligned frame.
        shared: (K,) bool, fused nodes seen by two or more recordings (ringed on the right).
        floorplan: drawn underneath when given.
        labels: one per fused node row: the fused map's nodes are annotated with room type and top objects.
    """
    to_display, frame = display_transform(fused, floorplan)
    fig, (ax_in, ax_out) = plt.subplots(1, 2, figsize=(15, 6.5), dpi=120)
    try:
        cmap = plt.get_cmap("tab10")
        handles = []
        for i, (label, graph) in enumerate(inputs):
            colour = cmap(i % 10)
            xy = to_display(graph.pose[:, :2]) if graph.num_nodes else np.zeros((0, 2))
            ru, rv = graph.rows_of(graph.edge_u), graph.rows_of(graph.edge_v)
            ax_in.add_collection(LineCollection(np.stack([xy[ru], xy[rv]], axis=1), colors=[colour], linewidths=0.9,
                                                alpha=0.7, zorder=2))
            ax_in.scatter(xy[:, 0], xy[:, 1], s=16, color=colour, edgecolors="black", linewidths=0.3, zorder=3)
            handles.append(Line2D([], [], color=colour, marker="o", label=f"{label} ({graph.num_nodes} nodes)"))
        ax_in.set_title(f"{len(inputs)} recordings registered, before fusion ({frame} frame)", fontsize=9)
        ax_in.legend(handles=handles, fontsize=7, loc="best")
        drawing = plot_map(ax_out, fused, floorplan=floorplan, show_legend=True)
        if labels is not None:
            annotate_objects(ax_out, drawing.node_xy, labels)
        if shared is not None and np.any(shared):
            ring = drawing.node_xy[np.asarray(shared, bool)]
            ax_out.scatter(ring[:, 0], ring[:, 1], s=90, facecolors="none", edgecolors="black", linewidths=0.8,
                           zorder=4)
        ax_out.set_title(title or f"fused: {fused.num_nodes} nodes, {fused.num_edges} edges"
                         f"{'' if shared is None else f', {int(np.sum(shared))} seen by ≥ 2 recordings (ringed)'}",
                         fontsize=9)
        # The recordings' window holds the fused panel's, so the two compare at a glance.
        shown = [to_display(g.pose[:, :2]) for _, g in inputs if g.num_nodes]
        (x0, x1), (y0, y1) = ax_out.get_xlim(), ax_out.get_ylim()
        if shown:
            pts = np.vstack(shown)
            x0, x1 = min(x0, pts[:, 0].min() - 1.0), max(x1, pts[:, 0].max() + 1.0)
            y0, y1 = min(y0, pts[:, 1].min() - 1.0), max(y1, pts[:, 1].max() + 1.0)
        ax_in.set_xlim(x0, x1)
        ax_in.set_ylim(y0, y1)
        ax_in.set_aspect("equal")
        ax_in.set_xlabel("x (m)")
        ax_in.set_ylabel("y (m)")
        fig.tight_layout()
        with atomic_path(Path(path)) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)
    return Path(path)
