"""How well segments match the ground-truth rooms of a recording.

Boundaries are the first frames of segments 1 … S−1; true boundaries are the frames where the room
instance changes. A detected boundary matches a true one within ±k frames — or anywhere inside the
doorway the robot was crossing, when the frames carry a doorway flag — and each is matched once.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from vtslam_cli.core.result import Result, Section, fmt
from vtslam_cli.errors import ShapeError

__all__ = ["SegmentScores", "evaluate_segments", "match_boundaries", "room_visits", "true_boundaries"]


@dataclasses.dataclass(frozen=True)
class SegmentScores:
    """Segmentation quality against ground truth."""

    frames: int
    segments: int
    room_visits: int  # runs of consecutive frames in one room instance
    rooms_visited: int  # distinct room instances
    true_boundaries: int
    detected_boundaries: int
    matched_boundaries: int
    tolerance_frames: int
    boundary_precision: float
    boundary_recall: float
    boundary_f1: float
    mean_offset_frames: float  # mean (detected − true) over matched boundaries; NaN if none
    purity: float  # share of labelled frames in their segment's majority room
    rooms_covered: float  # share of visited room instances holding a representative keyframe
    over_segmentation: float  # segments per room visit

    def as_dict(self) -> dict[str, float | int]:
        """snake_case keys, plain numbers (for ``--json``)."""
        return dataclasses.asdict(self)

    def as_result(self, run: str) -> Result:
        """``vtslam evaluate segments``' report on the run folder ``run``: every measure with its target."""
        rows = (
            ("boundary precision", fmt(self.boundary_precision), ""),
            ("boundary recall", fmt(self.boundary_recall), ""),
            ("boundary F1", fmt(self.boundary_f1), "≥ 0.70"),
            ("segment purity", fmt(self.purity), "≥ 0.90"),
            ("rooms covered", fmt(self.rooms_covered), "≥ 0.90"),
            ("over-segmentation (segments per room visit)", fmt(self.over_segmentation, 2), "≤ 2"),
            ("mean boundary offset (frames)", fmt(self.mean_offset_frames, 1), ""),
            ("segments / room visits / rooms", f"{self.segments} / {self.room_visits} / {self.rooms_visited}", ""),
            ("boundaries detected / true / matched",
             f"{self.detected_boundaries} / {self.true_boundaries} / {self.matched_boundaries}", ""),
        )
        title = f"segments of {run} against the ground-truth rooms (±{self.tolerance_frames} frames)"
        return Result(self.as_dict(), (Section(title, ("measure", "value", "target"), rows,
                                               right=("value", "target")),))


def _filled(room: Sequence[str | None]) -> list[str | None]:
    """Unknown labels take the previous known one (the first known one at the start)."""
    out: list[str | None] = list(room)
    known = next((r for r in out if r is not None), None)
    for i, r in enumerate(out):
        if r is None:
            out[i] = known
        else:
            known = r
    return out


def true_boundaries(room: Sequence[str | None]) -> np.ndarray:
    """Frames whose room instance differs from the previous frame's (unknown labels filled forward)."""
    filled = _filled(room)
    return np.asarray([i for i in range(1, len(filled)) if filled[i] != filled[i - 1]], dtype=np.int64)


def room_visits(room: Sequence[str | None]) -> list[tuple[str, int, int]]:
    """(room, first frame, last frame) of each run of one room instance, in time order."""
    filled = _filled(room)
    runs: list[tuple[str, int, int]] = []
    for i, r in enumerate(filled):
        if r is None:
            continue
        if runs and runs[-1][0] == r and runs[-1][2] == i - 1:
            runs[-1] = (r, runs[-1][1], i)
        else:
            runs.append((r, i, i))
    return runs


def _doorway_span(in_doorway: np.ndarray | None, frame: int) -> tuple[int, int]:
    """The run of doorway frames touching ``frame`` (or ``frame − 1``), else (frame, frame)."""
    if in_doorway is None:
        return frame, frame
    n = len(in_doorway)
    seeds = [f for f in (frame, frame - 1) if 0 <= f < n and in_doorway[f]]
    if not seeds:
        return frame, frame
    lo = hi = seeds[0]
    while lo > 0 and in_doorway[lo - 1]:
        lo -= 1
    while hi < n - 1 and in_doorway[hi + 1]:
        hi += 1
    return min(lo, frame), max(hi + 1, frame)


def match_boundaries(
    detected: np.ndarray, truth: np.ndarray, tolerance: int, in_doorway: np.ndarray | None = None,
) -> list[tuple[int, int]]:
    """One-to-one matches (detected, true) within the tolerance, closest pairs first."""
    spans = [_doorway_span(in_doorway, int(t)) for t in truth]
    pairs: list[tuple[int, int, int]] = []
    for i, b in enumerate(np.asarray(detected, dtype=np.int64)):
        for j, (t, (lo, hi)) in enumerate(zip(truth, spans, strict=True)):
            if lo - tolerance <= b <= hi + tolerance:
                pairs.append((abs(int(b) - int(t)), i, j))
    pairs.sort()
    used_d: set[int] = set()
    used_t: set[int] = set()
    out: list[tuple[int, int]] = []
    for _, i, j in pairs:
        if i not in used_d and j not in used_t:
            used_d.add(i)
            used_t.add(j)
            out.append((int(detected[i]), int(truth[j])))
    return sorted(out)


def evaluate_segments(
    starts: np.ndarray,
    representatives: np.ndarray,
    room: Sequence[str | None],
    *,
    tolerance: int = 5,
    in_doorway: np.ndarray | None = None,
) -> SegmentScores:
    """Score segments (first frames ``starts`` (S,), representative frames (S,)) against per-frame rooms.

    Args:
        starts: first frame of every segment, increasing, starting at 0.
        representatives: the representative keyframe of every segment.
        room: ground-truth room instance per frame (None where unknown).
        tolerance: ±k frames for a boundary to count as found.
        in_doorway: (N,) bool per frame, widening the tolerance to the doorway being crossed.
    """
    n = len(room)
    starts = np.asarray(starts, dtype=np.int64)
    representatives = np.asarray(representatives, dtype=np.int64)
    if n == 0 or len(starts) == 0 or starts[0] != 0 or np.any(np.diff(starts) <= 0) or starts[-1] >= n:
        raise ShapeError(f"segment starts must increase from 0 within {n} frames, got {starts[:5].tolist()}…")
    if len(representatives) != len(starts) or np.any(representatives < 0) or np.any(representatives >= n):
        raise ShapeError(f"need one representative frame in [0, {n}) per segment, got {len(representatives)}")
    if in_doorway is not None and len(in_doorway) != n:
        raise ShapeError(f"in_doorway has {len(in_doorway)} entries for {n} frames")
    if all(r is None for r in room):
        raise ShapeError("the frames carry no room labels; nothing to evaluate against")
    truth = true_boundaries(room)
    detected = starts[1:]
    matches = match_boundaries(detected, truth, tolerance, in_doorway)
    m = len(matches)
    precision = m / len(detected) if len(detected) else 1.0
    recall = m / len(truth) if len(truth) else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    offset = float(np.mean([d - t for d, t in matches])) if matches else float("nan")

    ends = np.concatenate([starts[1:], [n]])
    majority = labelled = 0
    for s, e in zip(starts, ends, strict=True):
        labels = [r for r in room[s:e] if r is not None]
        if labels:
            _, counts = np.unique(np.asarray(labels, dtype=object).astype(str), return_counts=True)
            majority += int(counts.max())
            labelled += len(labels)
    visits = room_visits(room)
    visited = {r for r, _, _ in visits}
    covered = {room[int(f)] for f in representatives if room[int(f)] is not None}
    return SegmentScores(
        frames=n,
        segments=len(starts),
        room_visits=len(visits),
        rooms_visited=len(visited),
        true_boundaries=len(truth),
        detected_boundaries=len(detected),
        matched_boundaries=m,
        tolerance_frames=tolerance,
        boundary_precision=precision,
        boundary_recall=recall,
        boundary_f1=f1,
        mean_offset_frames=offset,
        purity=majority / labelled if labelled else float("nan"),
        rooms_covered=len(covered & visited) / len(visited) if visited else float("nan"),
        over_segmentation=len(starts) / len(visits) if visits else float("nan"),
    )
