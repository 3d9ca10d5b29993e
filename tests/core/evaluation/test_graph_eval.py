import dataclasses

import numpy as np
import pytest

from tests.support.graph_world import make_world
from vtslam_cli.core.evaluation.graph_eval import (
    ate_m,
    evaluate_map,
    point_polygon_distance,
    room_visits,
    segment_revisits,
)
from vtslam_cli.core.floorplan import FREE, OCCUPIED, Floorplan, Room
from vtslam_cli.core.mapping.graph import Decision, DecisionKind, EdgeKind, Graph, PoseFrame, Trajectory
from vtslam_cli.core.mapping.graph_build import GraphConfig, build_graph
from vtslam_cli.errors import ShapeError


class TestAte:
    def test_ate_of_a_rigid_motion_is_zero(self) -> None:
        src = np.random.default_rng(4).uniform(-10, 10, (12, 2))
        c, s = np.cos(0.7), np.sin(0.7)
        dst = src @ np.array([[c, -s], [s, c]]).T + np.array([3.0, -2.0])
        assert ate_m(src, dst) == pytest.approx(0.0, abs=1e-8)

    def test_ate_of_an_offset(self) -> None:
        src = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]])
        noisy = src + np.array([[0.1, 0.0], [-0.1, 0.0], [0.1, 0.0], [-0.1, 0.0]])
        assert ate_m(noisy, src) == pytest.approx(0.1, rel=0.05)


class TestHelpers:
    def test_point_polygon_distance(self) -> None:
        square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
        got = point_polygon_distance(np.array([[1.0, 1.0], [3.0, 1.0], [3.0, 3.0]]), square)
        np.testing.assert_allclose(got, [0.0, 1.0, np.sqrt(2.0)])

    def test_room_visits(self) -> None:
        np.testing.assert_array_equal(room_visits(["A", "A", "B", None, "A"]), [0, 0, 1, -1, 3])

    def test_revisits_need_a_round_trip(self) -> None:
        # out along x and back: frames of segment 1 (the way back) revisit segment 0
        x = np.concatenate([np.linspace(0, 6, 60), np.linspace(6, 0, 60)])
        xy = np.column_stack([x, np.zeros_like(x)])
        seg = np.repeat([0, 1], 60)
        pairs = segment_revisits(xy, ["A"] * 120, seg)
        assert pairs == {(1, 0)}
        assert segment_revisits(xy, ["A"] * 60 + ["B"] * 60, seg) == set()  # another room is no revisit
        assert segment_revisits(xy[:60], ["A"] * 60, np.zeros(60, dtype=np.int64)) == set()

    def test_same_facing_revisits_need_the_heading(self) -> None:
        # out along x and back the other way: a revisit, but facing away; turning round first faces the same way
        x = np.concatenate([np.linspace(0, 6, 60), np.linspace(6, 0, 60)])
        xy = np.column_stack([x, np.zeros_like(x)])
        seg = np.repeat([0, 1], 60)
        back = np.concatenate([np.zeros(60), np.full(60, np.pi)])
        assert segment_revisits(xy, ["A"] * 120, seg, gt_theta=back, max_dtheta_rad=np.pi / 4) == set()
        assert segment_revisits(xy, ["A"] * 120, seg, gt_theta=back) == {(1, 0)}  # default: any heading
        reversing = np.zeros(120)  # drives back in reverse, still facing +x; -π and π are one heading
        assert segment_revisits(xy, ["A"] * 120, seg, gt_theta=reversing, max_dtheta_rad=0.1) == {(1, 0)}
        wrapped = np.concatenate([np.full(60, -np.pi + 0.01), np.full(60, np.pi - 0.01)])
        assert segment_revisits(xy, ["A"] * 120, seg, gt_theta=wrapped, max_dtheta_rad=0.1) == {(1, 0)}
        with pytest.raises(ShapeError, match="gt_theta"):
            segment_revisits(xy, ["A"] * 120, seg, gt_theta=np.zeros(3))


def line_graph(poses: np.ndarray, gt_xy: np.ndarray, rooms: list[str], frame: PoseFrame) -> Graph:
    k = len(poses)
    return Graph(
        node_id=np.arange(k), pose=poses, cov=np.tile(np.eye(3) * 0.01, (k, 1, 1)),
        keyframes=tuple((i,) for i in range(k)), keyframe_images=tuple(("x",) for _ in range(k)),
        segments=tuple((i,) for i in range(k)), gt_xy=gt_xy, room=tuple(rooms), category=tuple(rooms),
        edge_u=np.arange(k - 1), edge_v=np.arange(1, k), edge_kind=(EdgeKind.SEQUENTIAL,) * (k - 1),
        edge_length_m=np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1),
        descriptors=np.eye(k, dtype=np.float32), descriptor_node=np.arange(k), descriptor_frame=np.arange(k),
        pose_frame=frame,
    )


class TestWalls:
    def test_edge_through_a_wall_is_counted(self) -> None:
        grid = np.full((100, 100), FREE, dtype=np.uint8)
        grid[:, 50] = OCCUPIED  # a wall at x = 5 m (resolution 0.1 m, origin 0)
        plan = Floorplan(grid, 0.1, (0.0, 0.0), (Room("1-DW-1", "DW", np.array([[4.5, 4.0], [5.5, 4.0],
                                                                             [5.5, 6.0], [4.5, 6.0]])),))
        poses = np.array([[2.0, 5.0, 0.0], [4.0, 5.0, 0.0], [8.0, 5.0, 0.0]])
        graph = line_graph(poses, poses[:, :2], ["A", "A", "B"], PoseFrame.GT)
        frames = np.array([[2.0, 5.0, 0.0], [4.0, 5.0, 0.0], [5.0, 5.0, 0.0], [8.0, 5.0, 0.0]])  # through the door
        traj = Trajectory(np.arange(4), frames, frames, frames, np.array([0, 1, 1, 2]))
        decisions = [Decision(i, i, (), -1, np.nan, np.nan, np.nan, False,
                              DecisionKind.FIRST if i == 0 else DecisionKind.NEW, "x") for i in range(3)]
        ev = evaluate_map(graph, decisions, traj, np.array([0, 1, 3]), np.array([0, 2, 3]), np.array([0, 1, 3]),
                          ["A", "A", "A", "B"], floorplan=plan)
        assert ev.edges_through_walls == pytest.approx(0.5)
        assert ev.doorways_traversed == 1 and ev.doorway_coverage == 1.0  # node at x = 4 is 0.5 m from the box
        assert ev.rooms_covered == 1.0 and ev.node_purity == 1.0 and ev.nodes_per_room_instance == 1.5
        assert ev.lc_precision is None and ev.loop_closures == 0


class TestOnABuild:
    def test_perfect_map_scores_and_a_wrong_closure_costs_precision(self) -> None:
        world = make_world(rooms_per_side=2, laps=2, seed=5)
        result = build_graph(world.inputs(PoseFrame.GT), GraphConfig())
        args = (result.trajectory, world.seg_start, world.seg_end, world.seg_rep, world.frames.room)
        ev = evaluate_map(result.graph, result.decisions, *args, in_doorway=world.frames.in_doorway)
        assert ev.loop_closures > 0 and ev.lc_true_positives <= ev.loop_closures
        assert ev.lc_f1 is not None and 0 < ev.lc_f1 <= 1
        assert ev.doorways_traversed > 0 and ev.doorway_coverage is not None
        assert ev.ate_raw_m == pytest.approx(0.0, abs=1e-9)
        assert ev.revisit_segments_same_facing is not None and ev.same_facing_share is not None
        assert 0 < ev.revisit_segments_same_facing <= ev.revisit_segments
        assert ev.same_facing_share == pytest.approx(ev.revisit_segments_same_facing / ev.revisit_segments)
        strict = evaluate_map(result.graph, result.decisions, *args, same_facing_dtheta_rad=0.0)
        assert strict.revisit_segments_same_facing is not None
        assert strict.revisit_segments_same_facing <= ev.revisit_segments_same_facing
        # relabel one accepted closure to a node of another room: precision and false merges must react
        decisions = list(result.decisions)
        i = next(i for i, d in enumerate(decisions) if d.accepted)
        other = next(n for n, r in zip(result.graph.node_id.tolist(), result.graph.room, strict=True)
                     if r != result.graph.room[result.graph.index_of(decisions[i].node)])
        decisions[i] = Decision(**{**decisions[i].__dict__, "node": other})
        worse = evaluate_map(result.graph, decisions, *args)
        assert worse.lc_true_positives_segments == ev.lc_true_positives_segments - 1
        assert worse.false_merge_rate is not None and worse.false_merge_rate > 0
        # the matched frames judge the closure: move the old frame far from the new one
        decisions = list(result.decisions)
        d = decisions[i]
        xy = result.trajectory.gt[:, :2]
        far = int(np.argmax(np.linalg.norm(xy - xy[d.frame_new], axis=1)))
        decisions[i] = Decision(**{**d.__dict__, "frame_old": far})
        moved = evaluate_map(result.graph, decisions, *args)
        assert ev.lc_true_positives == ev.loop_closures  # every closure's matched frames coincide here
        assert moved.lc_true_positives == ev.lc_true_positives - 1
        assert moved.lc_true_positives_segments == ev.lc_true_positives_segments

    def test_room_list_must_match_frames(self) -> None:
        world = make_world(rooms_per_side=2, laps=1, seed=5)
        result = build_graph(world.inputs(PoseFrame.GT), GraphConfig())
        with pytest.raises(ShapeError, match="one per frame"):
            evaluate_map(result.graph, result.decisions, result.trajectory, world.seg_start, world.seg_end,
                         world.seg_rep, world.frames.room[:-3])


def corridor_case(frame_old: int) -> tuple[Graph, list[Decision], Trajectory, tuple[np.ndarray, ...], list[str]]:
    """Segment 0 walks x = 0..4 m, segment 1 goes elsewhere, segment 2 walks x = 0..4 m again and closes into
    node 0 with matched frames (10, ``frame_old``)."""
    seg0 = np.column_stack([np.arange(5.0), np.zeros(5)])
    seg1 = np.array([[4.0, 3.0], [5.0, 4.0], [6.0, 5.0], [7.0, 6.0], [8.0, 7.0]])
    seg2 = seg0 + np.array([0.0, 0.1])
    xy = np.vstack([seg0, seg1, seg2])  # (15, 2)
    poses = np.column_stack([xy, np.zeros(15)])
    rooms = ["A"] * 5 + ["B"] * 5 + ["A"] * 5
    graph = Graph(
        node_id=np.arange(2), pose=poses[[2, 7]], cov=np.tile(np.eye(3) * 0.01, (2, 1, 1)),
        keyframes=((2, 12), (7,)), keyframe_images=(("a", "c"), ("b",)), segments=((0, 2), (1,)),
        gt_xy=xy[[2, 7]], room=("A", "B"), category=("A", "B"), edge_u=np.array([0]), edge_v=np.array([1]),
        edge_kind=(EdgeKind.SEQUENTIAL,), edge_length_m=np.array([5.0]), descriptors=np.eye(3, dtype=np.float32),
        descriptor_node=np.array([0, 0, 1]), descriptor_frame=np.array([2, 12, 7]), pose_frame=PoseFrame.GT,
    )
    traj = Trajectory(np.arange(15), poses, poses, poses, np.repeat([0, 1, 0], 5))
    decisions = [
        Decision(0, 0, (), -1, np.nan, np.nan, np.nan, False, DecisionKind.FIRST, "x"),
        Decision(1, 1, (), -1, np.nan, np.nan, np.nan, False, DecisionKind.NEW, "x"),
        Decision(2, 0, (0,), 0, np.nan, 0.9, np.nan, True, DecisionKind.LOOP, "x", frame_new=10, frame_old=frame_old),
    ]
    segs = (np.array([0, 5, 10]), np.array([4, 9, 14]), np.array([2, 7, 12]))
    return graph, decisions, traj, segs, rooms


class TestMatchedFrameTruth:
    def test_a_closure_whose_frames_coincide_is_correct(self) -> None:
        graph, decisions, traj, segs, rooms = corridor_case(frame_old=0)
        ev = evaluate_map(graph, decisions, traj, *segs, rooms)
        assert ev.loop_closures == 1 and ev.revisit_segments == 1
        assert ev.lc_precision == 1.0 and ev.lc_recall == 1.0 and ev.lc_precision_segments == 1.0
        assert ev.lc_pair_gt_distance_median_m == pytest.approx(0.1)

    def test_far_apart_frames_are_wrong_while_the_segments_overlap(self) -> None:
        graph, decisions, traj, segs, rooms = corridor_case(frame_old=4)
        ev = evaluate_map(graph, decisions, traj, *segs, rooms)
        assert ev.lc_true_positives == 0 and ev.lc_precision == 0.0 and ev.lc_recall == 0.0
        assert ev.lc_true_positives_segments == 1 and ev.lc_precision_segments == 1.0
        assert ev.lc_recall_segments == 1.0
        assert ev.lc_pair_gt_distance_max_m == pytest.approx(np.hypot(4.0, 0.1))

    def test_where_the_frames_are_judges_the_pair_not_the_revisit_lists(self) -> None:
        revisits = [np.zeros(0, np.int64)] * 10 + [np.array([i]) for i in range(5)]  # frame 10 + i revisits i
        # frame 10 lies 0.1 m from frame 0, 1.0 m from frame 1 (one room: correct), 4 m from frame 4 (wrong)
        for frame_old, correct in ((0, 1), (1, 1), (4, 0)):
            graph, decisions, traj, segs, rooms = corridor_case(frame_old)
            ev = evaluate_map(graph, decisions, traj, *segs, rooms, frame_revisits=revisits)
            assert ev.revisit_truth == "revisits.parquet"
            assert ev.lc_true_positives == correct and ev.lc_true_positives_segments == 1

    def test_a_measured_offset_is_judged_by_where_it_puts_the_newer_frame(self) -> None:
        graph, decisions, traj, segs, rooms = corridor_case(frame_old=4)  # frame 10 lies 4 m behind frame 4
        for offset, correct in (((-4.0, 0.1, 0.0), 1), ((-3.0, 0.0, 0.0), 1), ((-2.0, 0.0, 0.0), 0)):
            measured = [*decisions[:2], dataclasses.replace(decisions[2], loop_offset=offset)]
            ev = evaluate_map(graph, measured, traj, *segs, rooms)
            assert ev.lc_true_positives == correct, offset
            assert ev.lc_pair_gt_distance_max_m == pytest.approx(np.hypot(4.0, 0.1))  # still where the frames are

    def test_without_rooms_the_revisit_lists_judge_the_pair(self) -> None:
        revisits = [np.zeros(0, np.int64)] * 10 + [np.array([i]) for i in range(5)]
        for frame_old, correct in ((0, 1), (1, 0)):
            graph, decisions, traj, segs, _ = corridor_case(frame_old)
            ev = evaluate_map(graph, decisions, traj, *segs, [], frame_revisits=revisits)
            assert ev.lc_true_positives == correct

    def test_a_re_observation_after_little_travel_is_correct(self) -> None:
        """Frames 0.04 m apart in one room, the robot having driven 1 m between them: a correct closure (it used
        to count as false because the robot drove less than 3 m)."""
        xy = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.5], [0.04, 0.0]])
        poses = np.column_stack([xy, np.zeros(4)])
        graph = Graph(
            node_id=np.arange(1), pose=poses[[0]], cov=np.eye(3)[None] * 0.01, keyframes=((0, 3),),
            keyframe_images=(("a", "b"),), segments=((0, 1),), gt_xy=xy[[0]], room=("A",), category=("A",),
            edge_u=np.zeros(0), edge_v=np.zeros(0), edge_kind=(), edge_length_m=np.zeros(0),
            descriptors=np.eye(2, dtype=np.float32), descriptor_node=np.zeros(2), descriptor_frame=np.array([0, 3]),
            pose_frame=PoseFrame.GT,
        )
        traj = Trajectory(np.arange(4), poses, poses, poses, np.zeros(4, np.int64))
        decisions = [Decision(0, 0, (), -1, np.nan, np.nan, np.nan, False, DecisionKind.FIRST, "x"),
                     Decision(1, 0, (0,), 0, np.nan, 0.9, np.nan, True, DecisionKind.LOOP, "x", frame_new=3,
                              frame_old=0)]
        ev = evaluate_map(graph, decisions, traj, np.array([0, 2]), np.array([1, 3]), np.array([0, 3]), ["A"] * 4)
        assert ev.loop_closures == 1 and ev.lc_true_positives == 1 and ev.lc_precision == 1.0

    def test_a_closure_without_matched_frames_is_judged_by_its_segments(self) -> None:
        graph, decisions, traj, segs, rooms = corridor_case(frame_old=-1)
        ev = evaluate_map(graph, decisions, traj, *segs, rooms)
        assert ev.loop_closures_unpaired == 1 and ev.lc_true_positives == 1
        assert ev.lc_pair_gt_distance_median_m is None
