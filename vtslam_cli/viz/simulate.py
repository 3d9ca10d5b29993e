"""Figures of sequences and floor plans: a contact sheet of frames, and the occupancy map with outlines.

``vtslam plot frames SEQ`` shows a frame every few seconds, each labelled with its time, room and
lighting condition; ``vtslam plot floorplan DIR`` the occupancy grid with room outlines (coloured
by category, named by place), doorway boxes and, optionally, a trajectory in the floor-plan frame.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon

from vtslam_cli.core.floorplan import UNKNOWN, Floorplan
from vtslam_cli.errors import InputError
from vtslam_cli.io.artefacts import atomic_path

if TYPE_CHECKING:
    from vtslam_cli.stages.plot import FramesView

__all__ = ["CATEGORY_COLOURS", "save_contact_sheet", "save_floorplan_figure"]

#: A colour per room category (COLD codes), shared by the figures of every stage that wants one.
CATEGORY_COLOURS: dict[str, str] = {
    "CR": "tab:gray", "1PO": "tab:blue", "2PO": "tab:cyan", "LO": "tab:olive", "KT": "tab:orange",
    "TL": "tab:purple", "PA": "gold", "ST": "tab:brown", "CNR": "tab:red", "LAB": "tab:green",
    "TR": "tab:pink", "RL": "yellowgreen",
}


def _save(fig: plt.Figure, path: Path, dpi: int) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return path


def save_contact_sheet(view: FramesView, path: Path, *, columns: int = 6) -> Path:
    """A grid of the frames of ``view`` (see :func:`vtslam_cli.stages.plot.frames_view`), ``columns`` a row,
    each titled with its label: the time since the first frame, the room and a simulation's lighting."""
    rows = int(np.ceil(len(view.images) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(2.4 * columns, 2.05 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, bgr, label in zip(axes.ravel(), view.images, view.labels, strict=False):
        ax.imshow(bgr[:, :, ::-1])
        ax.set_title(label, fontsize=8)
    fig.suptitle(f"{view.sequence}: {view.frames} frames, one every {view.every_s:g} s", fontsize=10)
    fig.tight_layout()
    return _save(fig, path, dpi=110)


def save_floorplan_figure(plan: Floorplan, path: Path, *, place_names: dict[str, str] | None = None,
                          trajectory_xy_map: np.ndarray | None = None, title: str = "") -> Path:
    """The occupancy grid (cropped to its known part) with outlines, doorways and a trajectory."""
    occ = plan.occupancy
    h, w = occ.shape
    rows, cols = np.nonzero(occ != UNKNOWN)
    if rows.size == 0:
        raise InputError("the floor plan's occupancy grid holds no known cells")
    pad = int(1.0 / plan.resolution_m)
    r0, r1 = max(0, rows.min() - pad), min(h, rows.max() + 1 + pad)
    c0, c1 = max(0, cols.min() - pad), min(w, cols.max() + 1 + pad)
    crop = occ[r0:r1, c0:c1]
    step = max(1, int(np.ceil(max(crop.shape) / 2000)))  # keep the figure's image at most ~2000 px
    crop = crop[::step, ::step]
    x0 = plan.origin_m[0] + c0 * plan.resolution_m
    x1 = plan.origin_m[0] + c1 * plan.resolution_m
    y1 = plan.origin_m[1] + (h - r0) * plan.resolution_m
    y0 = plan.origin_m[1] + (h - r1) * plan.resolution_m
    aspect = (y1 - y0) / max(x1 - x0, 1e-6)
    width_in = 9.0 if aspect < 1.2 else 6.0
    fig, ax = plt.subplots(figsize=(width_in, min(16.0, max(4.0, width_in * aspect + 1.0))))
    ax.imshow(crop, cmap="gray", vmin=0, vmax=255, extent=(x0, x1, y0, y1), interpolation="nearest")
    names = place_names or {}
    for room in plan.rooms:
        if room.is_doorway:
            ax.add_patch(Polygon(room.polygon_m, closed=True, facecolor="tab:green", alpha=0.35,
                                 edgecolor="tab:green", lw=0.8))
            continue
        colour = CATEGORY_COLOURS.get(room.category, "tab:blue")
        ax.add_patch(Polygon(room.polygon_m, closed=True, facecolor=colour, alpha=0.12, edgecolor=colour, lw=1.5))
        cx, cy = room.polygon_m.mean(axis=0)
        ax.text(cx, cy, names.get(room.room_id, room.room_id), ha="center", va="center", fontsize=8,
                color="black", bbox={"facecolor": "white", "alpha": 0.7, "lw": 0, "pad": 1})
    if trajectory_xy_map is not None and len(trajectory_xy_map):
        xy = np.asarray(trajectory_xy_map, float)
        ax.plot(xy[:, 0], xy[:, 1], color="tab:red", lw=1.0, alpha=0.8, label="trajectory")
        ax.plot(*xy[0], marker="o", color="tab:red", ms=6, label="start")
        ax.plot(*xy[-1], marker="s", color="tab:red", ms=6, mfc="white", label="end")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, floor-plan frame)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or "floor plan", fontsize=10)
    fig.tight_layout()
    return _save(fig, path, dpi=120)
