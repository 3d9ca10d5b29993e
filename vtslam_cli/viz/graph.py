"""The map figure: trajectory (raw and optimised), nodes coloured by room, edges by kind, over a floor plan.

:func:`plot_map` draws into any axes so that other figures (the aligned map of several recordings,
a route) can reuse it; :func:`save_map_figure` writes the PNG of ``vtslam plot map``.

Frames: without a floor plan everything is drawn in the graph's pose frame. With one, poses go to
the floor-plan frame: a ground-truth graph directly (``Floorplan.to_map``), an odometry or aligned
graph through the SE(2) fit of its node poses onto their ground-truth positions first (the same fit
moves the raw odometry, so its drift stays visible).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D

from vtslam_cli.core.floorplan import Floorplan
from vtslam_cli.core.geometry import fit_se2_svd, transform_points
from vtslam_cli.core.mapping.graph import EdgeKind, Graph, PoseFrame, Trajectory
from vtslam_cli.io.artefacts import atomic_path
from vtslam_cli.viz.semantic import annotate_objects

if TYPE_CHECKING:
    from vtslam_cli.io.labels_store import NodeLabel

__all__ = ["EDGE_STYLE", "MapDrawing", "display_transform", "plot_map", "save_map_figure"]

#: colour and line style of each edge kind
EDGE_STYLE: dict[EdgeKind, tuple[str, str]] = {
    EdgeKind.SEQUENTIAL: ("0.35", "-"),
    EdgeKind.LOOP: ("tab:red", "-"),
    EdgeKind.PROXIMITY: ("tab:blue", "--"),
    EdgeKind.REWIRED: ("tab:green", "-"),
}


@dataclasses.dataclass(frozen=True)
class MapDrawing:
    """What :func:`plot_map` drew: node positions in the display frame and the room colours."""

    node_xy: np.ndarray  # (K, 2) display frame
    room_colours: dict[str, tuple[float, float, float, float]]
    frame: str  # "floor plan" or the graph's pose frame


def display_transform(graph: Graph, floorplan: Floorplan | None) -> tuple[Callable[[np.ndarray], np.ndarray], str]:
    """A function taking pose-frame points (N, 2) to the display frame, and the frame's name."""
    if floorplan is None:
        return (lambda xy: np.asarray(xy, float)), graph.pose_frame.value
    if graph.pose_frame is PoseFrame.GT:
        return floorplan.to_map, "floor plan"
    finite = np.isfinite(graph.gt_xy).all(axis=1)
    if finite.sum() < 2:
        return (lambda xy: np.asarray(xy, float)), graph.pose_frame.value
    to_gt = fit_se2_svd(graph.pose[finite, :2], graph.gt_xy[finite])
    return (lambda xy: floorplan.to_map(transform_points(to_gt, xy))), "floor plan"


def _draw_floorplan(ax: Axes, plan: Floorplan, lo: np.ndarray, hi: np.ndarray) -> None:
    """The occupancy grid under the window [lo, hi] (floor-plan frame, m), cropped to it."""
    h, w = plan.occupancy.shape
    res = plan.resolution_m
    x0, y0 = plan.origin_m
    c0, c1 = (int(np.clip(np.floor((v - x0) / res), 0, w)) for v in (lo[0], hi[0] + res))
    r0, r1 = (int(np.clip(np.floor(h - (v - y0) / res), 0, h)) for v in (hi[1] + res, lo[1]))
    if c1 <= c0 or r1 <= r0:
        return
    extent = (x0 + c0 * res, x0 + c1 * res, y0 + (h - r1) * res, y0 + (h - r0) * res)
    ax.imshow(plan.occupancy[r0:r1, c0:c1], cmap="gray", vmin=0, vmax=255, extent=extent, origin="upper",
              zorder=0, interpolation="nearest")


def _with_floorplan(plan: Floorplan, lo: np.ndarray, hi: np.ndarray, margin_m: float = 0.5
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The window [lo, hi] grown to hold the whole floor plan (plus a margin), so no outline runs off it."""
    bounds = plan.bounds_m()
    if bounds is None:
        return lo, hi
    return np.minimum(lo, bounds[0] - margin_m), np.maximum(hi, bounds[1] + margin_m)


def plot_map(
    ax: Axes,
    graph: Graph,
    *,
    trajectory: Trajectory | None = None,
    floorplan: Floorplan | None = None,
    node_size: float = 28.0,
    show_legend: bool = True,
) -> MapDrawing:
    """Draw ``graph`` (and its ``trajectory``) into ``ax``; the floor plan underneath when given."""
    to_display, frame = display_transform(graph, floorplan)
    on_plan = frame == "floor plan" and floorplan is not None
    node_xy = to_display(graph.pose[:, :2]) if graph.num_nodes else np.zeros((0, 2))
    extent_points = [node_xy]
    if trajectory is not None and len(trajectory.frame):
        raw = to_display(trajectory.odom[:, :2])
        opt = to_display(trajectory.opt[:, :2])
        ax.plot(raw[:, 0], raw[:, 1], color="tab:orange", lw=0.8, alpha=0.7, zorder=1, label="raw odometry")
        ax.plot(opt[:, 0], opt[:, 1], color="tab:purple", lw=0.8, alpha=0.8, zorder=1, label="optimised")
        extent_points += [raw, opt]
    for e, kind in enumerate(graph.edge_kind):  # along the path the robot drove (straight where none)
        colour, style = EDGE_STYLE[kind]
        path = to_display(graph.path_of(e))
        ax.plot(path[:, 0], path[:, 1], color=colour, ls=style, lw=1.3, zorder=2)
    rooms = sorted({r for r in graph.room if r is not None})
    cmap = plt.get_cmap("tab20")
    colours = {r: cmap(i % 20) for i, r in enumerate(rooms)}
    node_colours = [colours.get(r, (0.5, 0.5, 0.5, 1.0)) if r is not None else (0.5, 0.5, 0.5, 1.0)
                    for r in graph.room]
    ax.scatter(node_xy[:, 0], node_xy[:, 1], s=node_size, c=node_colours, edgecolors="black", linewidths=0.5,
               zorder=3)
    points = np.vstack([p for p in extent_points if len(p)]) if any(len(p) for p in extent_points) else None
    if points is not None:
        lo, hi = np.nanmin(points, axis=0) - 1.5, np.nanmax(points, axis=0) + 1.5  # NaN rows: a trajectory broken
        if on_plan:
            lo, hi = _with_floorplan(floorplan, lo, hi)
            _draw_floorplan(ax, floorplan, lo, hi)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if show_legend:
        handles = [Line2D([], [], color=c, ls=s, label=k.value) for k, (c, s) in EDGE_STYLE.items()
                   if k in set(graph.edge_kind)]
        handles += [Line2D([], [], marker="o", ls="", color=colours[r], markeredgecolor="black", label=r)
                    for r in rooms[:20]]
        if trajectory is not None:
            handles += [Line2D([], [], color="tab:orange", label="raw odometry"),
                        Line2D([], [], color="tab:purple", label="optimised")]
        ax.legend(handles=handles, fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return MapDrawing(node_xy, colours, frame)


def save_map_figure(path: Path, graph: Graph, *, trajectory: Trajectory | None = None,
                    floorplan: Floorplan | None = None, title: str = "",
                    labels: Sequence[NodeLabel] | None = None) -> Path:
    """Write the map figure of ``vtslam plot map`` as a PNG; ``labels`` (one per node row) annotate each node
    with its room type and top objects."""
    fig, ax = plt.subplots(figsize=(9, 7), dpi=130)
    try:
        drawing = plot_map(ax, graph, trajectory=trajectory, floorplan=floorplan)
        ax.set_title(title or f"{graph.sequence or 'map'}: {graph.num_nodes} nodes, {graph.num_edges} edges "
                     f"({drawing.frame} frame)", fontsize=9)
        fig.tight_layout()
        if labels is not None:  # at the final layout, so that the labels are kept apart at the scale drawn
            ax.apply_aspect()
            annotate_objects(ax, drawing.node_xy, labels)
        with atomic_path(Path(path)) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)
    return Path(path)
