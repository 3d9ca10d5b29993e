"""Figures of ``vtslam segment``: the λ2 series with its valleys, and the trajectory coloured by segment."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from vtslam_cli.core.evaluation.segment_eval import true_boundaries
from vtslam_cli.core.floorplan import Floorplan
from vtslam_cli.core.mapping.lambda2 import lambda2_max
from vtslam_cli.io.artefacts import atomic_path

__all__ = ["save_lambda2_figure", "save_segments_figure"]


def _save(fig: plt.Figure, path: Path) -> Path:
    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path


def _room_strip(ax: Axes, room: Sequence[str | None]) -> None:
    names = sorted({r for r in room if r is not None})
    index = {r: i for i, r in enumerate(names)}
    codes = np.array([index.get(r, -1) for r in room], dtype=float)
    codes[codes < 0] = np.nan
    cmap = plt.get_cmap("tab20", max(len(names), 1))
    ax.imshow(codes[None, :], aspect="auto", cmap=cmap, vmin=-0.5, vmax=len(names) - 0.5,
              extent=(-0.5, len(room) - 0.5, 0, 1), interpolation="nearest")
    ax.set_yticks([])
    ax.set_ylabel("GT room", rotation=0, ha="right", va="center")
    previous = 0
    for b in [*true_boundaries(room).tolist(), len(room)]:
        mid = 0.5 * (previous + b)
        if b - previous > len(room) / 60 and room[previous] is not None:
            ax.text(mid, 0.5, str(room[previous]), ha="center", va="center", fontsize=7)
        previous = b


def save_lambda2_figure(
    path: Path,
    lambda2: np.ndarray,
    *,
    window: int,
    gamma: float,
    valleys: np.ndarray,
    boundaries: np.ndarray,
    levels: np.ndarray | None = None,
    rule: str = "",
    room: Sequence[str | None] | None = None,
    title: str = "",
) -> Path:
    """λ2 / (n/(n−1)) per frame with the valleys, the segment starts and the level the detector waited for
    (``levels`` (N,), peak − δ to open a valley, minimum + δ to close it; see ``valley_levels``); the true
    rooms as a second row. The axis spans the data (and the levels), not [0, 1]; γ is drawn where it falls
    inside it."""
    has_rooms = room is not None and any(r is not None for r in room)
    fig, axes = plt.subplots(2 if has_rooms else 1, 1, sharex=True, figsize=(14, 4.2 if has_rooms else 3.2),
                             gridspec_kw={"height_ratios": [4, 1]} if has_rooms else None, squeeze=False)
    ax = axes[0, 0]
    x = np.asarray(lambda2, dtype=float) / lambda2_max(window)
    frames = np.arange(len(x))
    ax.plot(frames, x, lw=0.8, color="tab:blue", label="λ2 / (n/(n−1))")
    shown = [x[np.isfinite(x)]]
    if levels is not None:
        level = np.asarray(levels, dtype=float)
        ax.plot(frames, level, lw=0.7, color="tab:orange", drawstyle="steps-mid",
                label=f"valley threshold ({rule})" if rule else "valley threshold")
        shown.append(level[np.isfinite(level)])
    if len(valleys):
        ax.plot(valleys, x[valleys], "v", color="tab:red", ms=5, label=f"valleys ({len(valleys)})")
    for i, b in enumerate(boundaries):
        ax.axvline(b, color="tab:red", lw=0.6, ls="--", alpha=0.6, label="segment starts" if i == 0 else None)
    if has_rooms:
        for i, b in enumerate(true_boundaries(room)):
            ax.axvline(b, color="0.3", lw=0.6, alpha=0.5, label="room changes (GT)" if i == 0 else None)
    values = np.concatenate(shown)
    low, high = (float(values.min()), float(values.max())) if values.size else (0.0, 1.0)
    pad = max(0.05 * (high - low), 1e-3)
    low, high = low - pad, high + pad
    if low <= gamma <= high:
        ax.axhline(gamma, color="tab:green", lw=0.8, ls=":", label=f"γ = {gamma:g}")
    ax.set_ylim(low, high)
    ax.set_ylabel("normalised λ2")
    ax.legend(loc="lower left", fontsize=7, ncol=6)
    ax.set_title(title or f"algebraic connectivity of the last {window} frames")
    if has_rooms:
        _room_strip(axes[1, 0], room)  # type: ignore[arg-type]
    axes[-1, 0].set_xlabel("frame")
    axes[-1, 0].set_xlim(-0.5, len(x) - 0.5)
    return _save(fig, path)


def _draw_floorplan(ax: Axes, plan: Floorplan, lo: np.ndarray, hi: np.ndarray) -> None:
    """The occupancy grid cropped to [lo, hi] (floor-plan frame, m), with the room outlines."""
    h, w = plan.occupancy.shape
    res = plan.resolution_m
    x0, y0 = plan.origin_m
    c0, c1 = (int(np.clip(np.floor((v - x0) / res), 0, w)) for v in (lo[0], hi[0] + res))
    r0, r1 = (int(np.clip(np.floor(h - (v - y0) / res), 0, h)) for v in (hi[1] + res, lo[1]))
    if c1 > c0 and r1 > r0:
        extent = (x0 + c0 * res, x0 + c1 * res, y0 + (h - r1) * res, y0 + (h - r0) * res)
        ax.imshow(plan.occupancy[r0:r1, c0:c1], cmap="gray", vmin=0, vmax=255, extent=extent, origin="upper",
                  zorder=0, interpolation="nearest")
    for room in plan.places:
        poly = np.vstack([room.polygon_m, room.polygon_m[:1]])
        ax.plot(poly[:, 0], poly[:, 1], lw=0.4, color="0.55", zorder=1)


def save_segments_figure(
    path: Path,
    xy: np.ndarray,
    segment: np.ndarray,
    representatives: np.ndarray,
    *,
    floorplan: Floorplan | None = None,
    pose_frame: str = "trajectory",
    title: str = "",
) -> Path:
    """The trajectory (N, 2) coloured by segment, representatives as stars; over the floor plan if given.

    ``xy`` is in the trajectory frame; with a floor plan it is mapped through ``Floorplan.to_map``.
    """
    xy = np.asarray(xy, dtype=float)
    finite = np.isfinite(xy).all(axis=1)
    shown = floorplan.to_map(np.where(finite[:, None], xy, 0.0)) if floorplan is not None else xy
    fig, ax = plt.subplots(figsize=(9, 8))
    if floorplan is not None and finite.any():
        margin = 1.0
        lo, hi = shown[finite].min(axis=0) - margin, shown[finite].max(axis=0) + margin
        bounds = floorplan.bounds_m()  # the floor plan in full, not cropped to the trajectory
        if bounds is not None:
            lo, hi = np.minimum(lo, bounds[0] - 0.5), np.maximum(hi, bounds[1] + 0.5)
        _draw_floorplan(ax, floorplan, lo, hi)
    count = int(segment.max()) + 1 if len(segment) else 0
    cmap = plt.get_cmap("tab20")
    colours = cmap(np.asarray(segment) % 20)
    ax.scatter(shown[finite, 0], shown[finite, 1], c=colours[finite], s=4, zorder=2, linewidths=0)
    reps = np.asarray(representatives, dtype=np.int64)
    reps = reps[finite[reps]] if len(reps) else reps
    if len(reps):
        ax.scatter(shown[reps, 0], shown[reps, 1], marker="*", s=90, c=cmap(np.asarray(segment)[reps] % 20),
                   edgecolors="black", linewidths=0.6, zorder=3, label="representative keyframes")
        for r in reps:
            ax.annotate(str(int(segment[r])), shown[r], fontsize=6, xytext=(3, 3), textcoords="offset points",
                        zorder=4)
        ax.legend(loc="upper right", fontsize=8)
    ax.set_aspect("equal")
    frame = "floor-plan frame" if floorplan is not None else f"{pose_frame} frame"
    ax.set_xlabel(f"x (m, {frame})")
    ax.set_ylabel(f"y (m, {frame})")
    ax.set_title(title or f"{count} segments")
    return _save(fig, path)
