"""Objects judged over time: a detection counts when its class is seen again in the frames around it.

A real detector's mistakes are mostly single frames (a frosted window read as a "tv" from one angle, a
desk read as a "bench"); an object that is there is seen in most frames that look at it. Temporal
voting keeps a detection of class ``c`` in frame ``i`` when at least ``min_votes`` of the frames
``i - window … i + window`` of the same sequence (frame ``i`` included) detected ``c`` at the
confidence threshold. The sequence is a node's labelled frames in time order, so an object counts for
a place when the place's frames see it consistently, and one glimpse defines nothing.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vtslam_cli.errors import ShapeError

__all__ = ["vote_detections", "vote_mask"]


def vote_mask(frames: Sequence[Sequence[tuple[str, float]]], *, window: int, min_votes: int,
              min_confidence: float = 0.0) -> list[list[bool]]:
    """Per frame, per detection ``(class, confidence)``: whether it stands the vote (see :func:`vote_detections`)."""
    if window < 0:
        raise ShapeError(f"window must be at least 0, got {window}")
    if min_votes < 1:
        raise ShapeError(f"min_votes must be at least 1, got {min_votes}")
    passed = [[np.isfinite(float(conf)) and float(conf) >= min_confidence for _, conf in frame] for frame in frames]
    seen = [{name for (name, _), ok in zip(frame, oks, strict=True) if ok} for frame, oks in zip(frames, passed,
                                                                                                strict=True)]
    min_votes = min(min_votes, max(len(frames), 1))
    out = []
    for i, (frame, oks) in enumerate(zip(frames, passed, strict=True)):
        lo, hi = max(0, i - window), min(len(frames), i + window + 1)
        votes = {name: sum(name in seen[j] for j in range(lo, hi)) for name in seen[i]}
        out.append([ok and votes[name] >= min_votes for (name, _), ok in zip(frame, oks, strict=True)])
    return out


def vote_detections(frames: Sequence[Sequence[tuple[str, float]]], *, window: int, min_votes: int,
                    min_confidence: float = 0.0) -> list[list[tuple[str, float]]]:
    """Per frame, the detections ``(class, confidence)`` whose class enough neighbouring frames also saw.

    Detections under ``min_confidence`` neither vote nor are kept. ``min_votes`` counts frames, not
    boxes (two chairs in one frame are one vote); ``min_votes`` 1 keeps every detection at the
    threshold. A sequence of fewer than ``min_votes`` frames (a node seen in one keyframe) needs all
    its frames to agree: it has no more evidence to give. Returns new lists; the input is not changed.
    """
    mask = vote_mask(frames, window=window, min_votes=min_votes, min_confidence=min_confidence)
    return [[(name, float(conf)) for (name, conf), keep in zip(frame, keeps, strict=True) if keep]
            for frame, keeps in zip(frames, mask, strict=True)]
