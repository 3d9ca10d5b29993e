"""Frame-level precision and recall of a detector against objects labelled by eye.

A labelled frame lists the classes clearly in view (``objects``) and those partly, far or ambiguously in
view (``maybe``). A detected class is a true positive when in ``objects``, ignored when in ``maybe``,
else a false positive; recall of a class counts the frames that list it in ``objects``. Frame level:
one class counts once a frame, however many boxes the detector drew.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Mapping, Sequence

__all__ = ["ClassScore", "DetectionScores", "LabelledFrame", "score_detections"]


@dataclasses.dataclass(frozen=True)
class LabelledFrame:
    """What is in view in one frame: classes clearly in view, and classes that may or may not count."""

    objects: frozenset[str]
    maybe: frozenset[str] = frozenset()


@dataclasses.dataclass(frozen=True)
class ClassScore:
    """Frame counts of one class: detected and listed, detected and not listed (nor maybe), listed."""

    true_positives: int
    false_positives: int
    positives: int

    @property
    def precision(self) -> float:
        found = self.true_positives + self.false_positives
        return self.true_positives / found if found else float("nan")

    @property
    def recall(self) -> float:
        return self.true_positives / self.positives if self.positives else float("nan")


@dataclasses.dataclass(frozen=True)
class DetectionScores:
    """Per-class scores and their pool over all classes."""

    per_class: Mapping[str, ClassScore]

    @property
    def total(self) -> ClassScore:
        return ClassScore(sum(s.true_positives for s in self.per_class.values()),
                          sum(s.false_positives for s in self.per_class.values()),
                          sum(s.positives for s in self.per_class.values()))


def score_detections(frames: Sequence[LabelledFrame], detected: Sequence[Collection[str]]) -> DetectionScores:
    """Score the classes detected in each frame (``detected[i]`` for ``frames[i]``)."""
    if len(frames) != len(detected):
        raise ValueError(f"{len(frames)} labelled frames but detections for {len(detected)}")
    counts: dict[str, list[int]] = {}
    for frame, found in zip(frames, detected, strict=True):
        for name in frame.objects:
            counts.setdefault(name, [0, 0, 0])[2] += 1
        for name in set(found):
            if name in frame.objects:
                counts.setdefault(name, [0, 0, 0])[0] += 1
            elif name not in frame.maybe:
                counts.setdefault(name, [0, 0, 0])[1] += 1
    return DetectionScores({name: ClassScore(*c) for name, c in sorted(counts.items())})
