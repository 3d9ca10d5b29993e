"""Directions, mean and worst, and the figure-by-figure comparison of two suites."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from vtslam_cli.core.evaluation.suite import (
    Direction,
    Tolerance,
    compare,
    direction_of,
    flatten_figures,
    summarise,
)


def test_directions_follow_the_measure_not_the_stage() -> None:
    assert direction_of("map.lc_recall") is Direction.HIGHER
    assert direction_of("query.en.recall_at_1") is Direction.HIGHER
    assert direction_of("map.ate_opt_m") is Direction.LOWER
    assert direction_of("segments.over_segmentation") is Direction.LOWER
    assert direction_of("map.nodes") is Direction.NONE


def test_worst_is_the_minimum_of_a_share_and_the_maximum_of_an_error() -> None:
    runs = [{"map.lc_recall": 0.8, "map.ate_opt_m": 1.0, "map.nodes": 10.0},
            {"map.lc_recall": 0.4, "map.ate_opt_m": 3.0, "map.nodes": 20.0},
            {"map.lc_recall": None, "map.ate_opt_m": float("nan"), "map.nodes": 30.0}]
    stats = summarise(runs)
    assert math.isclose(stats["map.lc_recall"]["mean"], 0.6) and stats["map.lc_recall"]["worst"] == 0.4
    assert stats["map.ate_opt_m"]["worst"] == 3.0 and stats["map.ate_opt_m"]["n"] == 2
    assert stats["map.nodes"]["mean"] == 20.0 and stats["map.nodes"]["worst"] is None


@given(st.lists(st.floats(0, 1), min_size=1, max_size=8))
def test_worst_is_never_better_than_the_mean(values: list[float]) -> None:
    stats = summarise([{"a.lc_recall": v, "a.ate_opt_m": v} for v in values])
    assert stats["a.lc_recall"]["worst"] <= stats["a.lc_recall"]["mean"] + 1e-12
    assert stats["a.ate_opt_m"]["worst"] >= stats["a.ate_opt_m"]["mean"] - 1e-12


def test_flatten_keeps_numbers_and_nesting_drops_text_and_lists() -> None:
    flat = flatten_figures("query", {"en": {"recall_at_1": 0.5, "language": "en", "curve": [1, 2]},
                                     "ok": True, "none": None})
    assert flat == {"query.en.recall_at_1": 0.5, "query.none": None}


def test_compare_lists_regressions_and_improvements_beyond_the_tolerance() -> None:
    before = {"fr1 night forward": {"map.lc_recall": 0.81, "map.ate_opt_m": 2.0, "map.nodes": 40,
                                    "map.lc_precision": 1.0}}
    after = {"fr1 night forward": {"map.lc_recall": 0.62, "map.ate_opt_m": 1.0, "map.nodes": 10,
                                   "map.lc_precision": 0.97}, "new row": {"map.lc_recall": 0.0}}
    changes = compare(before, after, Tolerance(0.05, {"ate_opt_m": 0.5}))
    assert [(c.figure, c.regression) for c in changes] == [("map.ate_opt_m", False), ("map.lc_recall", True)]
    assert changes[1].line() == "fr1 night forward: map.lc_recall 0.81 → 0.62 (tolerance 0.05)"


def test_a_tolerance_by_full_name_wins_over_the_measure_and_the_default() -> None:
    tolerance = Tolerance(0.05, {"lc_recall": 0.1, "map.lc_recall": 0.2})
    assert tolerance.of("map.lc_recall") == 0.2
    assert tolerance.of("query.lc_recall") == 0.1
    assert tolerance.of("map.purity") == 0.05


def test_an_unchanged_suite_has_no_change() -> None:
    rows = {"r": {"map.lc_recall": 0.5, "map.ate_opt_m": 1.0}}
    assert compare(rows, rows, Tolerance(0.0)) == []
