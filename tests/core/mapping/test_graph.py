"""Edge paths of the graph: built from the traversal, moved with their nodes, followed by routes."""

import dataclasses

import numpy as np
import pytest

from vtslam_cli.core.mapping.graph import Decision, DecisionKind, EdgeKind, Graph, PoseFrame, further_visits
from vtslam_cli.core.mapping.graph_build.edge_paths import LinkCertainty, traversal_paths
from vtslam_cli.errors import ShapeError


def l_shaped_run() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """30 frames along x (0…2.9 m), then 30 up y at x = 2.9; three segments of 20 frames, one node each."""
    xy = np.vstack([np.column_stack([np.arange(30) * 0.1, np.zeros(30)]),
                    np.column_stack([np.full(30, 2.9), np.arange(1, 31) * 0.1])])
    opt = np.column_stack([xy, np.zeros(60)])
    frame_node = np.repeat(np.arange(3), 20)
    rep = np.array([10, 30, 50])
    return opt, frame_node, rep


def test_edges_follow_the_traversal_and_unsupported_ones_go() -> None:
    opt, frame_node, rep = l_shaped_run()
    node_pose = opt[rep]
    edges = {(0, 1): EdgeKind.SEQUENTIAL, (1, 2): EdgeKind.SEQUENTIAL, (0, 2): EdgeKind.LOOP}
    kept, paths = traversal_paths(edges, np.arange(3), rep, frame_node, rep[frame_node], opt, node_pose, 0.3)
    assert set(kept) == {(0, 1), (1, 2)}  # nodes 0 and 2 never come within 0.3 m: no traversal, no edge
    path = paths[(0, 1)]
    np.testing.assert_allclose(path[0], node_pose[0, :2])
    np.testing.assert_allclose(path[-1], node_pose[1, :2])
    # the path turns the corner the robot drove, not the straight cut across it
    assert np.any(np.all(np.isclose(path, [2.9, 0.0], atol=0.06), axis=1))
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() == pytest.approx(1.9 + 0.1, abs=0.05)


def test_a_passing_close_edge_runs_through_where_the_robot_passed() -> None:
    opt, frame_node, rep = l_shaped_run()
    edges = {(0, 1): EdgeKind.SEQUENTIAL, (1, 2): EdgeKind.SEQUENTIAL, (0, 2): EdgeKind.LOOP}
    opt = opt.copy()
    opt[55:, :2] = [[2.0 - 0.1 * i, 0.2] for i in range(5)]  # node 2's last frames come back near node 0's
    kept, paths = traversal_paths(edges, np.arange(3), rep, frame_node, rep[frame_node], opt, opt[rep], 0.3)
    assert (0, 2) in kept
    assert np.abs(paths[(0, 2)][:, 1]).max() <= 3.1  # along the driven frames, not off the run


def drift_growing_with_frames(variance_per_frame_m2: float):
    """A drift model: each frame between two adds ``variance_per_frame_m2`` to their relative position's variance."""
    def drift_covs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        cov = np.zeros((len(a), 3, 3))
        cov[:, 0, 0] = cov[:, 1, 1] = variance_per_frame_m2 * (np.asarray(b) - np.asarray(a))
        return cov
    return drift_covs


def test_a_passing_close_edge_stands_only_where_the_two_frames_are_known_together() -> None:
    """Node 2's last frames (55–59) come back near node 0's (frames 0–19). By odometry alone, 40 frames of drift
    lie between: σ 0.63 m at 0.01 m² a frame, too uncertain for 0.5 m; a loop tying frames 18 and 57 makes them
    known to 0.2 m, and the edge stands again."""
    opt, frame_node, rep = l_shaped_run()
    edges = {(0, 1): EdgeKind.SEQUENTIAL, (1, 2): EdgeKind.SEQUENTIAL, (0, 2): EdgeKind.LOOP}
    opt = opt.copy()
    opt[55:, :2] = [[2.0 - 0.1 * i, 0.2] for i in range(5)]
    drift = drift_growing_with_frames(0.01)
    args = (edges, np.arange(3), rep, frame_node, rep[frame_node], opt, opt[rep], 0.3)
    unknown = traversal_paths(*args, LinkCertainty(drift, np.zeros((0, 2), np.int64), 0.01), 0.5)[0]
    assert (0, 2) not in unknown and {(0, 1), (1, 2)} <= set(unknown)  # the passages stand whatever the drift
    tied = traversal_paths(*args, LinkCertainty(drift, np.array([[57, 18]]), 0.01), 0.5)[0]
    assert (0, 2) in tied


def test_link_certainty_takes_the_surest_chain_through_the_loops() -> None:
    drift = drift_growing_with_frames(0.01)
    alone = LinkCertainty(drift, np.zeros((0, 2), np.int64), 0.04)
    assert alone.sigma_m(5, 95) == pytest.approx([np.sqrt(0.9)])
    looped = LinkCertainty(drift, np.array([[90, 10]]), 0.04)  # frame 90 revisits where frame 10 was
    np.testing.assert_allclose(looped.sigma_m(np.array([5, 95, 40]), np.array([95, 5, 45])),
                               np.sqrt([0.05 + 0.04 + 0.05, 0.05 + 0.04 + 0.05, 0.05]))  # close in time: the drift
    chained = LinkCertainty(drift, np.array([[90, 10], [190, 100]]), 0.04)  # 5 → 10 ~ 90 → 100 ~ 190 → 195
    assert chained.sigma_m(5, 195) == pytest.approx([np.sqrt(0.05 + 0.04 + 0.1 + 0.04 + 0.05)])


def graph_with_paths() -> Graph:
    pose = np.array([[0.0, 0.0, 0.0], [2.0, 2.0, 0.0], [4.0, 0.0, 0.0]])
    return Graph(
        node_id=np.array([3, 5, 9]), pose=pose, cov=np.stack([np.eye(3) * 0.01] * 3), keyframes=((0,), (1,), (2,)),
        keyframe_images=(("a",), ("b",), ("c",)), segments=((0,), (1,), (2,)), gt_xy=pose[:, :2],
        room=("A", "B", "C"), category=("A", "B", "C"), edge_u=np.array([3, 9]), edge_v=np.array([5, 5]),
        edge_kind=(EdgeKind.SEQUENTIAL, EdgeKind.SEQUENTIAL), edge_length_m=np.zeros(2),
        descriptors=np.eye(3, dtype=np.float32), descriptor_node=np.array([3, 5, 9]),
        descriptor_frame=np.arange(3), pose_frame=PoseFrame.ODOMETRY,
        edge_path=(np.array([[0.0, 0.0], [0.0, 2.0], [2.0, 2.0]]), np.array([[4.0, 0.0], [4.0, 2.0], [2.0, 2.0]])),
    )


def test_route_path_follows_the_edge_paths_in_route_order() -> None:
    graph = graph_with_paths()
    np.testing.assert_allclose(graph.route_path([3, 5, 9]),
                               [[0, 0], [0, 2], [2, 2], [4, 2], [4, 0]])
    np.testing.assert_allclose(graph.edge_path_length_m, [4.0, 4.0])
    with pytest.raises(ShapeError, match="no edge"):
        graph.route_path([3, 9])


def test_paths_move_with_their_nodes() -> None:
    graph = graph_with_paths()
    moved = graph.with_poses(graph.pose + [[1.0, 0.0, 0.0]] * 3)
    for before, after in zip(graph.edge_path, moved.edge_path, strict=True):
        np.testing.assert_allclose(after, before + np.array([1.0, 0.0]))
    bent = graph.with_poses(np.array([[0.0, 0.0, 0.0], [2.0, 3.0, 0.0], [4.0, 0.0, 0.0]]))
    np.testing.assert_allclose(bent.edge_path[0][0], [0.0, 0.0])  # ends stay on their nodes
    np.testing.assert_allclose(bent.edge_path[0][-1], [2.0, 3.0])


def test_one_path_per_edge() -> None:
    with pytest.raises(ShapeError, match="one per edge"):
        dataclasses.replace(graph_with_paths(), edge_path=(np.zeros((2, 2)),))


def _decision(segment: int, node: int, kind: DecisionKind) -> Decision:
    nan = float("nan")
    return Decision(segment, node, (), -1, nan, nan, nan, kind in (DecisionKind.LOOP, DecisionKind.TIE), kind, "")


def test_further_visits_are_stays_and_ties_that_stayed() -> None:
    """A stay, and a tie whose segment ended up in the node of the segment before it, joined the place just
    left; a tie that became a new place, a fusion and a new place did not."""
    kinds = [(0, DecisionKind.FIRST), (1, DecisionKind.NEW), (1, DecisionKind.STAY), (1, DecisionKind.TIE),
             (2, DecisionKind.TIE), (0, DecisionKind.LOOP), (3, DecisionKind.NEW), (3, DecisionKind.LOOP)]
    decisions = [_decision(seg, node, kind) for seg, (node, kind) in enumerate(kinds)]
    assert further_visits(decisions) == {2, 3}
    assert further_visits([]) == set()
