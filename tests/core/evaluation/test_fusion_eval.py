"""Fused-map figures: fusion precision and recall, edges with no traversal behind them."""

import numpy as np

from vtslam_cli.core.evaluation.fusion_eval import FUSION_REASON, evaluate_fusion, undriven_edges
from vtslam_cli.core.mapping.graph import Decision, DecisionKind, EdgeKind, Graph, PoseFrame, Trajectory


def _graph(gt: np.ndarray, edges: list[tuple[int, int]], segments: list[tuple[int, ...]]) -> Graph:
    k = len(gt)
    return Graph(
        node_id=np.arange(k), pose=np.column_stack([gt, np.zeros(k)]), cov=np.tile(np.eye(3), (k, 1, 1)),
        keyframes=tuple(() for _ in range(k)), keyframe_images=tuple(() for _ in range(k)),
        segments=tuple(segments), gt_xy=gt, room=tuple("R-A" for _ in range(k)), category=tuple("R" for _ in range(k)),
        edge_u=np.array([u for u, _ in edges]), edge_v=np.array([v for _, v in edges]),
        edge_kind=tuple(EdgeKind.SEQUENTIAL for _ in edges), edge_length_m=np.ones(len(edges)),
        descriptors=np.zeros((0, 4), np.float32), descriptor_node=np.zeros(0), descriptor_frame=np.zeros(0),
        pose_frame=PoseFrame.ALIGNED,
    )


def _corridor_frames() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Recording 0 drives KT (0, 0) → next (6, 0), 0.5 m a frame; recording 1 drives (3, 16) → PA (3, 12.2)."""
    a = np.column_stack([np.arange(0.0, 6.5, 0.5), np.zeros(13)])
    b = np.column_stack([np.full(8, 3.0), np.linspace(16.0, 12.2, 8)])
    node = np.concatenate([np.where(a[:, 0] < 3.0, 0, 1), np.where(b[:, 1] > 14.0, 2, 3)])
    return np.vstack([a, b]), node, np.repeat([0, 1], [13, 8])


def test_an_edge_between_places_no_recording_drove_between_is_counted():
    """KT ↔ PA: 12.2 m apart in truth, joined by a 3 m edge in the map; nobody drove it."""
    gt_frames, node, recording = _corridor_frames()
    nodes = np.array([[0.0, 0.0], [6.0, 0.0], [3.0, 16.0], [3.0, 12.2]])
    graph = _graph(nodes, [(0, 1), (2, 3), (0, 3)], [(0,), (1,), (2,), (3,)])
    assert undriven_edges(graph, node, gt_frames, recording) == [2]


def test_a_place_on_the_way_supports_a_rerouted_edge():
    """Recording 0 drove KT → next past (3, 0.2), where recording 1 has a place: KT ↔ that place was driven."""
    gt_frames, node, recording = _corridor_frames()
    nodes = np.array([[0.0, 0.0], [6.0, 0.0], [3.0, 16.0], [3.0, 0.2]])
    graph = _graph(nodes, [(0, 3), (3, 1), (2, 3)], [(0,), (1,), (2,), (3,)])
    assert undriven_edges(graph, node, gt_frames, recording) == []


def test_fusion_precision_and_recall():
    """Two recordings of one corridor (segments 0–1 and 2–3); segments 0 and 2 are one spot, 1 and 3 too.
    One fusion ties the right frames (0 ↔ 2), one ties frames 6 m apart (1 ↔ 2): precision 1/2; one of the
    two cross-recording revisits ends up in one node: recall 1/2."""
    gt = np.array([[0.0, 0.0, 0.0], [6.0, 0.0, 0.0], [0.2, 0.0, 0.0], [6.1, 0.0, 0.0]])
    traj = Trajectory(np.arange(4), gt.copy(), gt.copy(), gt, np.array([0, 1, 0, 1]))
    graph = _graph(gt[:2, :2], [(0, 1)], [(0, 2), (1,)])

    def fusion(new: int, old: int) -> Decision:
        return Decision(segment=new, node=0, candidates=(0,), best_candidate=0, mahalanobis=np.nan,
                        visual_similarity=np.nan, margin=np.nan, accepted=True, kind=DecisionKind.LOOP,
                        reason=FUSION_REASON + "b fused into a place of a", frame_new=new, frame_old=old)

    ev = evaluate_fusion(graph, [fusion(2, 0), fusion(2, 1)], traj, np.arange(4), ["R-A"] * 4, np.array([0, 0, 1, 1]))
    assert (ev.fusions, ev.fusion_true, ev.fusion_precision) == (2, 1, 0.5)
    assert (ev.cross_revisits, ev.cross_revisits_fused, ev.fusion_recall) == (2, 1, 0.5)
    assert ev.edges_without_traversal == 0 and ev.recordings == 2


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
