"""Fused-map figures: fusion precision and recall, and the node ATE against the maps fused."""

import numpy as np
import pytest

from tests.support.graphs import graph_at
from vtslam_cli.core.evaluation.fusion_eval import FUSION_REASON, FusionEvaluation, against_inputs, evaluate_fusion
from vtslam_cli.core.mapping.graph import Decision, DecisionKind, Trajectory
from vtslam_cli.errors import ShapeError


def test_fusion_precision_and_recall():
    """Two recordings of one corridor (segments 0–1 and 2–3); segments 0 and 2 are one spot, 1 and 3 too.
    One fusion ties the right frames (0 ↔ 2), one ties frames 6 m apart (1 ↔ 2): precision 1/2; one of the
    two cross-recording revisits ends up in one node: recall 1/2."""
    gt = np.array([[0.0, 0.0, 0.0], [6.0, 0.0, 0.0], [0.2, 0.0, 0.0], [6.1, 0.0, 0.0]])
    traj = Trajectory(np.arange(4), gt.copy(), gt.copy(), gt, np.array([0, 1, 0, 1]))
    graph = graph_at(gt[:2, :2], [(0, 1)], [(0, 2), (1,)])

    def fusion(new: int, old: int) -> Decision:
        return Decision(segment=new, node=0, candidates=(0,), best_candidate=0, mahalanobis=np.nan,
                        visual_similarity=np.nan, margin=np.nan, accepted=True, kind=DecisionKind.LOOP,
                        reason=FUSION_REASON + "b fused into a place of a", frame_new=new, frame_old=old)

    ev = evaluate_fusion(graph, [fusion(2, 0), fusion(2, 1)], traj, np.arange(4), ["R-A"] * 4, np.array([0, 0, 1, 1]))
    assert (ev.fusions, ev.fusion_true, ev.fusion_precision) == (2, 1, 0.5)
    assert (ev.cross_revisits, ev.cross_revisits_fused, ev.fusion_recall) == (2, 1, 0.5)
    assert (ev.revisiting_segments, ev.revisiting_segments_fused, ev.fusion_recall_revisits) == (4, 2, 0.5)
    assert ev.recordings == 2


def test_recall_over_revisiting_segments_counts_a_segment_once():
    """Recording a's one segment spans the corridor that b cut in two: both of b's segments revisit it. Fused
    with the first, a's segment is recalled, as is b's first; b's second is not: 2 of 3 segments, while only
    1 of the 2 pairs lies in one node."""
    gt = np.array([[0.0, 0.0, 0.0], [6.0, 0.0, 0.0], [0.2, 0.0, 0.0], [6.1, 0.0, 0.0]])
    traj = Trajectory(np.arange(4), gt.copy(), gt.copy(), gt, np.array([0, 0, 1, 2]))
    graph = graph_at(np.array([[0.0, 0.0], [6.0, 0.0]]), [(0, 1)], [(0, 1), (2,)])
    ev = evaluate_fusion(graph, [], traj, np.array([0, 0, 1, 2]), ["R-A"] * 4, np.array([0, 0, 1, 1]))
    assert (ev.cross_revisits, ev.cross_revisits_fused, ev.fusion_recall) == (2, 1, 0.5)
    assert (ev.revisiting_segments, ev.revisiting_segments_fused) == (3, 2)
    assert ev.fusion_recall_revisits == 2 / 3


def test_a_room_a_fused_map_lost_is_a_miss_not_absent():
    """The printer area was visited by one recording but no fused node holds it: its query is a positive
    that the map misses (R@1 0), not a negative as it would be from the nodes alone."""
    from vtslam_cli.core.evaluation.semantic_eval import LabelledQuery, evaluate_queries

    queries = [LabelledQuery("printer", "en", ("PA",)), LabelledQuery("kitchen", "en", ("KT",))]
    scores = np.array([[0.7, 0.2], [0.1, 0.9]])
    by_nodes = evaluate_queries(queries, scores, np.zeros_like(scores), np.array([1, 2]), ["CR", "KT"], 0.5)
    fused = evaluate_queries(queries, scores, np.zeros_like(scores), np.array([1, 2]), ["CR", "KT"], 0.5,
                             visited_categories=("CR", "KT", "PA"))
    assert by_nodes["all"].positives == 1 and by_nodes["all"].recall_at_1 == 1.0
    assert fused["all"].positives == 2 and fused["all"].recall_at_1 == 0.5


def test_node_ate_against_the_inputs_plain_and_node_weighted():
    """A 5-node map at 0.1 m fused with a 20-node map at 0.3 m into a map at 0.25 m: above the plain mean
    (0.2 m) by 1.25, below the node-weighted RMS √((5·0.01 + 20·0.09)/25) = 0.272 m."""
    fusion = FusionEvaluation(2, 0, 0, None, 0, 0, None, 0, 0, None, 0)
    ev = against_inputs(fusion, 0.25, [5, 20], [0.1, 0.3])
    assert ev.ate_over_inputs_mean == pytest.approx(1.25)
    assert ev.ate_over_inputs_weighted == pytest.approx(0.25 / np.sqrt((5 * 0.01 + 20 * 0.09) / 25))
    assert (ev.input_nodes, ev.input_node_ate_m) == ((5, 20), (0.1, 0.3))
    unknown = against_inputs(fusion, 0.25, [5, 20], [0.1, None])
    assert unknown.ate_over_inputs_mean is None and unknown.ate_over_inputs_weighted is None
    assert unknown.input_node_ate_m == (0.1, None)
    assert against_inputs(fusion, None, [5, 20], [0.1, 0.3]).ate_over_inputs_mean is None
    with pytest.raises(ShapeError):
        against_inputs(fusion, 0.25, [5], [0.1, 0.3])
