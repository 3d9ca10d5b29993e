import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from vtslam_cli.core.evaluation.semantic_eval import (
    LabelledQuery,
    auroc,
    evaluate_queries,
    evaluate_room_types,
    fit_threshold,
    precision_coverage,
    ranking_measures,
    room_type_of_category,
)
from vtslam_cli.errors import ShapeError


class TestAuroc:
    def test_known_values(self) -> None:
        assert auroc(np.array([0.9, 0.8]), np.array([0.1, 0.2])) == 1.0
        assert auroc(np.array([0.1]), np.array([0.9])) == 0.0
        assert auroc(np.array([0.5]), np.array([0.5])) == 0.5
        assert np.isnan(auroc(np.array([]), np.array([0.5])))

    @settings(max_examples=30, deadline=None)
    @given(st.lists(st.floats(0, 1), min_size=1, max_size=20), st.lists(st.floats(0, 1), min_size=1, max_size=20))
    def test_swapping_sides_complements(self, pos: list, neg: list) -> None:
        assert auroc(np.array(pos), np.array(neg)) + auroc(np.array(neg), np.array(pos)) == pytest.approx(1.0)


def test_ranking_measures() -> None:
    r = ranking_measures([[True, False], [False, False, True], [False, False]])
    assert r.recall_at_1 == pytest.approx(1 / 3) and r.recall_at_3 == pytest.approx(2 / 3)
    assert r.mrr == pytest.approx((1 + 1 / 3) / 3)
    assert r.first_relevant_rank == (1, 3, 0)
    assert np.isnan(ranking_measures([]).mrr)


def test_precision_coverage_curve() -> None:
    curve = precision_coverage(np.array([0.9, 0.8, 0.2, 0.1]), np.array([True, False, True, False]))
    assert [p.threshold for p in curve] == [0.9, 0.8, 0.2, 0.1]
    assert [p.coverage for p in curve] == [0.25, 0.5, 0.75, 1.0]
    assert curve[0].accepted_precision == 1.0 and curve[-1].accepted_precision == 0.5
    with pytest.raises(ShapeError):
        precision_coverage(np.array([0.1]), np.array([True, False]))


class TestFitThreshold:
    def test_separable(self) -> None:
        t = fit_threshold(np.array([0.8, 0.9, 0.95]), np.array([0.1, 0.3]))
        assert 0.3 < t < 0.8

    def test_needs_both(self) -> None:
        with pytest.raises(ShapeError):
            fit_threshold(np.array([0.5]), np.array([]))

    @settings(max_examples=30, deadline=None)
    @given(st.lists(st.floats(0, 1), min_size=1, max_size=15), st.lists(st.floats(0, 1), min_size=1, max_size=15))
    @example(pos=[5e-324], neg=[0.0])  # no float between the two scores: the midpoint rounds onto the lower
    def test_fit_is_at_least_as_good_as_any_score(self, pos: list, neg: list) -> None:
        p, n = np.array(pos), np.array(neg)
        t = fit_threshold(p, n)
        j = (p >= t).mean() - (n >= t).mean()
        assert all(j >= (p >= s).mean() - (n >= s).mean() - 1e-12 for s in np.concatenate([p, n]))


def test_evaluate_queries_per_language_and_absent_categories() -> None:
    queries = [
        LabelledQuery("kitchen", "en", ("KT",)),
        LabelledQuery("cocina", "es", ("KT",)),
        LabelledQuery("stairs", "en", ("ST",)),  # the map has no stairs: a negative
        LabelledQuery("pool", "es", ()),
    ]
    category = ["CR", "KT", "TL"]
    scores = np.array([[0.1, 0.9, 0.2], [0.1, 0.4, 0.6], [0.3, 0.2, 0.1], [0.1, 0.1, 0.05]])
    out = evaluate_queries(queries, scores, np.zeros_like(scores), np.array([1, 2, 3]), category, 0.5)
    assert set(out) == {"en", "es", "all"}
    assert out["all"].positives == 2 and out["all"].negatives == 2
    assert out["en"].recall_at_1 == 1.0 and out["es"].recall_at_1 == 0.0 and out["es"].recall_at_3 == 1.0
    assert out["all"].rejection_auroc == 1.0
    assert out["all"].coverage == 0.5 and out["all"].accepted_precision == 0.5
    assert out["all"].false_accept_rate == 0.0 and out["all"].true_accept_rate == 1.0
    with pytest.raises(ShapeError):
        evaluate_queries(queries, scores[:2], scores[:2], np.array([1, 2, 3]), category, 0.5)


FREIBURG = [("corridor", "hallway"), ("office", "study"), ("printer area",), ("stairs",), ("toilet", "bathroom")]


class TestRoomTypes:
    def test_a_category_is_the_room_type_named_after_it_or_after_its_kind(self) -> None:
        assert room_type_of_category("CR", FREIBURG) == 0
        assert room_type_of_category("1PO", FREIBURG) == 1  # a one-person office is an office here
        assert room_type_of_category("LO", FREIBURG) == 1
        assert room_type_of_category("PT", FREIBURG) == 2  # the floor plans' printer code
        assert room_type_of_category("BA", FREIBURG) == 4  # bath: the toilet
        assert room_type_of_category("KT", FREIBURG) is None  # no kitchen in this list
        assert room_type_of_category("XYZ", FREIBURG) is None
        assert room_type_of_category("LAB", [("robotics lab", "lab")]) == 0  # named by its also

    def test_accuracy_counts_scored_unknown_and_uncovered_nodes(self) -> None:
        given = ["corridor", "stairs", "office", None, "office", "toilet", "kitchen"]
        truth = ["CR", "CR", "2PO", "PA", None, "DW", "KT"]
        result = evaluate_room_types(given, truth, FREIBURG)
        assert (result.nodes, result.scored, result.correct) == (7, 5, 2)
        assert result.unknown == 1 and result.uncovered == 1  # PA unknown; no kitchen in the list
        assert result.accuracy == pytest.approx(2 / 5)
        assert result.confusion == (("corridor", "stairs", 1), ("kitchen", "kitchen", 1), ("printer area", "", 1))
        assert result.as_dict()["room_type_accuracy"] == pytest.approx(0.4)
        table = result.as_result("run")
        assert [s.title for s in table.sections][1] == "wrong room types"

    def test_nothing_to_score_is_nan_and_lengths_must_match(self) -> None:
        assert np.isnan(evaluate_room_types(["office"], [None], FREIBURG).accuracy)
        with pytest.raises(ShapeError):
            evaluate_room_types(["office"], ["CR", "CR"], FREIBURG)

    @settings(max_examples=40, deadline=None)
    @given(st.lists(st.tuples(st.sampled_from(["corridor", "office", "stairs", None]),
                              st.sampled_from(["CR", "1PO", "ST", "KT", "DW", None])), max_size=30))
    def test_right_plus_wrong_is_scored(self, nodes: list) -> None:
        result = evaluate_room_types([g for g, _ in nodes], [c for _, c in nodes], FREIBURG)
        assert result.correct + sum(n for *_, n in result.confusion) == result.scored
        assert result.unknown <= result.scored and result.uncovered <= result.scored - result.correct
