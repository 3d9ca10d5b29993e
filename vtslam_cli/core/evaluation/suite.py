"""Figures of an evaluation suite: which way each measure is better, mean and worst over runs, and the
comparison of two suites figure by figure (what ``vtslam evaluate suite --baseline`` reports).

A figure is named ``<stage>.<measure>`` (``map.lc_recall``, ``segments.boundary_f1``,
``query.en.recall_at_1``); its direction comes from the measure, the last part of the name. Counts
without a better side (nodes, segments, …) are averaged but have no worst and are never a regression.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Iterable, Mapping, Sequence

__all__ = [
    "Change",
    "Direction",
    "Tolerance",
    "compare",
    "direction_of",
    "flatten_figures",
    "summarise",
]


class Direction(str, enum.Enum):
    """Which side of a measure is better."""

    HIGHER = "higher"
    LOWER = "lower"
    NONE = "none"  # a count or a setting: reported, never judged


#: measures (the last part of a figure's name) with a better side; every other one is NONE
_HIGHER = frozenset({
    "boundary_precision", "boundary_recall", "boundary_f1", "purity", "rooms_covered", "node_purity",
    "doorway_coverage", "lc_precision", "lc_recall", "lc_f1", "lc_precision_segments", "lc_recall_segments",
    "recall_at_1", "recall_at_3", "recall_at_5", "recall_at_10", "mrr", "rejection_auroc", "true_accept_rate",
    "coverage", "accepted_precision", "pr_auc", "recall_at_100_precision", "lc_recall_camera", "nodes_in_own_room",
    "room_type_accuracy",
})
_LOWER = frozenset({
    "over_segmentation", "false_merge_rate", "ate_raw_m", "ate_opt_m", "edges_through_walls", "map_bytes",
    "false_accept_rate", "lc_pair_gt_distance_median_m", "lc_pair_gt_distance_max_m", "nodes_per_room_instance",
    "edge_paths_through_walls", "edges_without_traversal",
})


def direction_of(figure: str) -> Direction:
    """The direction of ``figure`` (``stage.measure`` or ``stage.language.measure``)."""
    measure = figure.rsplit(".", 1)[-1]
    if measure in _HIGHER:
        return Direction.HIGHER
    if measure in _LOWER:
        return Direction.LOWER
    return Direction.NONE


def _number(value: object) -> float | None:
    """A finite float, or None for missing, NaN, text and booleans."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def flatten_figures(prefix: str, payload: Mapping[str, object]) -> dict[str, float | None]:
    """Numbers of a nested ``as_dict()`` payload as ``prefix.key[.subkey]`` → value (lists and text dropped)."""
    out: dict[str, float | None] = {}
    for key, value in payload.items():
        name = f"{prefix}.{key}"
        if isinstance(value, Mapping):
            out.update(flatten_figures(name, value))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out[name] = _number(value)
        elif value is None:
            out[name] = None
    return out


def summarise(runs: Sequence[Mapping[str, float | None]]) -> dict[str, dict[str, float | None]]:
    """Mean and worst of every figure over ``runs`` (missing values left out; worst None without a direction)."""
    names = sorted({name for run in runs for name in run})
    out: dict[str, dict[str, float | None]] = {}
    for name in names:
        values = [v for v in (_number(run.get(name)) for run in runs) if v is not None]
        direction = direction_of(name)
        mean = sum(values) / len(values) if values else None
        worst: float | None = None
        if values and direction is Direction.HIGHER:
            worst = min(values)
        elif values and direction is Direction.LOWER:
            worst = max(values)
        out[name] = {"mean": mean, "worst": worst, "n": float(len(values))}
    return out


@dataclasses.dataclass(frozen=True)
class Tolerance:
    """How far a figure may move the wrong way before it counts as a regression."""

    default: float
    per_measure: Mapping[str, float] = dataclasses.field(default_factory=dict)

    def of(self, figure: str) -> float:
        """The tolerance of ``figure``: by its full name, then by its measure, else the default."""
        if figure in self.per_measure:
            return self.per_measure[figure]
        return self.per_measure.get(figure.rsplit(".", 1)[-1], self.default)


@dataclasses.dataclass(frozen=True)
class Change:
    """One figure of one row that moved by more than its tolerance."""

    row: str  # e.g. "freiburg_a_seq1 night forward"
    figure: str
    before: float
    after: float
    tolerance: float
    regression: bool

    def line(self) -> str:
        """``freiburg_a_seq1 night forward: map.lc_recall 0.810 → 0.620 (tolerance 0.05)``."""
        return (f"{self.row}: {self.figure} {self.before:.3g} → {self.after:.3g} "
                f"(tolerance {self.tolerance:g})")


def compare(
    baseline: Mapping[str, Mapping[str, float | None]],
    current: Mapping[str, Mapping[str, float | None]],
    tolerance: Tolerance,
) -> list[Change]:
    """Every figure, row by row, that got worse (regression) or better by more than its tolerance.

    ``baseline`` and ``current`` map a row name to its figures; rows and figures only one side has,
    figures without a direction and missing values are not compared.
    """
    changes: list[Change] = []
    for row in sorted(set(baseline) & set(current)):
        before_row, after_row = baseline[row], current[row]
        for figure in sorted(set(before_row) & set(after_row)):
            direction = direction_of(figure)
            before, after = _number(before_row[figure]), _number(after_row[figure])
            if direction is Direction.NONE or before is None or after is None:
                continue
            gain = (after - before) if direction is Direction.HIGHER else (before - after)
            allowed = tolerance.of(figure)
            if abs(gain) > allowed + 1e-12:
                changes.append(Change(row, figure, before, after, allowed, regression=gain < 0))
    return changes


def rows_of(groups: Iterable[tuple[str, Mapping[str, Mapping[str, float | None]]]],
            statistic: str = "mean") -> dict[str, dict[str, float | None]]:
    """``{row: {figure: summary[statistic]}}`` from ``(row, summarise(...))`` pairs."""
    return {row: {name: stats.get(statistic) for name, stats in summary.items()} for row, summary in groups}
