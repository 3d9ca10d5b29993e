import dataclasses
import itertools

import numpy as np
import pytest

from tests.support.graph_world import World, make_world
from vtslam_cli.core.evaluation.graph_eval import MapEvaluation, evaluate_map
from vtslam_cli.core.geometry import compose, relative
from vtslam_cli.core.mapping.graph import DecisionKind, EdgeKind, PoseFrame
from vtslam_cli.core.mapping.graph_build import (
    BuildResult,
    Evidence,
    GraphConfig,
    GraphInputs,
    build_graph,
    combined_score,
    visual_similarity,
)
from vtslam_cli.core.mapping.pose_graph import Solver
from vtslam_cli.core.mapping.view_pose import ViewPose
from vtslam_cli.core.simulation.odometry import OdometryNoise
from vtslam_cli.errors import ConfigError, ShapeError


def build_and_score(world: World, pose_frame: PoseFrame, conf: GraphConfig | None = None
                    ) -> tuple[BuildResult, MapEvaluation]:
    result = build_graph(world.inputs(pose_frame), conf or GraphConfig())
    ev = evaluate_map(result.graph, result.decisions, result.trajectory, world.seg_start, world.seg_end,
                      world.seg_rep, world.frames.room, in_doorway=world.frames.in_doorway)
    return result, ev


@pytest.fixture(scope="module")
def world() -> World:
    return make_world(rooms_per_side=3, laps=3, seed=1)


@pytest.fixture(scope="module")
def odometry_build(world: World) -> tuple[BuildResult, MapEvaluation]:
    return build_and_score(world, PoseFrame.ODOMETRY)


class TestQuality:
    """The levels the issue asks for, held on a seeded synthetic building with drifting odometry."""

    def test_odometry_loop_closure_precision_recall(self, odometry_build: tuple[BuildResult, MapEvaluation]) -> None:
        _, ev = odometry_build
        assert ev.lc_precision is not None and ev.lc_precision >= 0.95, ev
        assert ev.lc_recall is not None and ev.lc_recall >= 0.6, ev
        assert ev.false_merge_rate == 0.0

    def test_rooms_and_purity(self, odometry_build: tuple[BuildResult, MapEvaluation]) -> None:
        _, ev = odometry_build
        assert ev.rooms_covered is not None and ev.rooms_covered >= 0.9
        assert ev.node_purity is not None and ev.node_purity >= 0.9

    def test_optimisation_halves_the_drift(self, odometry_build: tuple[BuildResult, MapEvaluation]) -> None:
        _, ev = odometry_build
        assert ev.ate_raw_m is not None and ev.ate_opt_m is not None
        assert ev.ate_raw_m > 0.5  # the odometry did drift
        assert ev.ate_opt_m <= 0.5 * ev.ate_raw_m, ev

    def test_ground_truth_poses(self, world: World) -> None:
        result, ev = build_and_score(world, PoseFrame.GT)
        assert result.graph.pose_frame is PoseFrame.GT
        assert ev.lc_precision is not None and ev.lc_precision >= 0.95
        assert ev.lc_recall is not None and ev.lc_recall >= 0.6
        for d in result.decisions:
            assert np.isnan(d.mahalanobis)
            assert all(dist <= GraphConfig().fusion_distance_m for dist in [d.distance_m] if np.isfinite(dist))

    def test_lm_solver_reaches_the_same_level(self, world: World,
                                              odometry_build: tuple[BuildResult, MapEvaluation]) -> None:
        _, ev = build_and_score(world, PoseFrame.ODOMETRY, GraphConfig(solver=Solver.LM))
        assert ev.lc_precision is not None and ev.lc_precision >= 0.95
        assert ev.ate_opt_m is not None and ev.ate_opt_m <= 0.5 * ev.ate_raw_m



class TestDecisionsAndEdges:
    def test_one_decision_per_segment(self, world: World, odometry_build: tuple[BuildResult, MapEvaluation]) -> None:
        result, _ = odometry_build
        assert [d.segment for d in result.decisions] == list(range(len(world.seg_start)))
        assert result.decisions[0].kind is DecisionKind.FIRST
        for d in result.decisions:
            assert d.accepted == (d.kind in (DecisionKind.LOOP, DecisionKind.REVISIT))
            assert len(d.candidate_similarity) == len(d.candidates) == len(d.candidate_score)
            if d.kind is DecisionKind.LOOP:
                assert d.visual_similarity >= GraphConfig().min_similarity and d.node == d.best_candidate
                assert np.isnan(d.margin) or d.margin >= GraphConfig().min_margin
                assert d.mahalanobis ** 2 <= GraphConfig().gate_chi2
            if d.kind is DecisionKind.REVISIT:  # by geometry: the pair lies within revisit_radius_m in the map
                assert d.node == d.best_candidate and d.distance_m <= GraphConfig().revisit_radius_m
                assert "by geometry" in d.reason
            assert d.reason
        assert result.loop_closures == sum(d.accepted for d in result.decisions)

    def test_every_segment_belongs_to_its_decision_node(self, odometry_build: tuple[BuildResult, MapEvaluation]
                                                        ) -> None:
        result, _ = odometry_build
        graph = result.graph
        for d in result.decisions:
            assert d.segment in graph.segments[graph.index_of(d.node)]
        fused = [s for s in graph.segments if len(s) > 1]
        assert fused  # some places were revisited and kept every visit's keyframes
        for row in range(graph.num_nodes):
            assert len(graph.descriptors_of(int(graph.node_id[row]))) == len(graph.keyframes[row])

    def test_edges_are_simple_and_measured(self, odometry_build: tuple[BuildResult, MapEvaluation]) -> None:
        graph = odometry_build[0].graph
        pairs = {(min(u, v), max(u, v)) for u, v in zip(graph.edge_u.tolist(), graph.edge_v.tolist(), strict=True)}
        assert len(pairs) == graph.num_edges and all(u != v for u, v in pairs)
        rows_u, rows_v = graph.rows_of(graph.edge_u), graph.rows_of(graph.edge_v)
        np.testing.assert_allclose(graph.edge_length_m, np.linalg.norm(graph.pose[rows_u, :2] - graph.pose[rows_v, :2],
                                                                       axis=1))
        assert EdgeKind.LOOP in graph.edge_kind or EdgeKind.REWIRED in graph.edge_kind

    def test_trajectory_passes_through_the_optimised_representatives(
            self, world: World, odometry_build: tuple[BuildResult, MapEvaluation]) -> None:
        result, _ = odometry_build
        np.testing.assert_allclose(result.trajectory.opt[world.seg_rep], result.segment_pose_opt, atol=1e-9)
        np.testing.assert_array_equal(result.trajectory.odom, world.frames.pose_odom)

    def test_inputs_are_not_mutated(self, world: World) -> None:
        inputs = world.inputs(PoseFrame.ODOMETRY)
        poses, desc = inputs.poses.copy(), inputs.descriptors.copy()
        build_graph(inputs, GraphConfig())
        np.testing.assert_array_equal(inputs.poses, poses)
        np.testing.assert_array_equal(inputs.descriptors, desc)

    def test_progress_reaches_the_end(self, world: World) -> None:
        seen: list[tuple[int, int | None]] = []
        build_graph(world.inputs(PoseFrame.GT), GraphConfig(), progress=lambda d, t, note="": seen.append((d, t)))
        assert seen[-1] == (len(world.seg_start), len(world.seg_start))


def hand_made(positions: list[tuple[float, float]], frames_per_segment: int = 10,
              path: dict[int, np.ndarray] | None = None) -> GraphInputs:
    """Segments standing at ``positions`` (ground-truth poses), each with its own orthogonal descriptor.

    ``path`` replaces the frames of a segment with a walk (F, 2)."""
    poses, start, keyframes = [], [], []
    for s, (x, y) in enumerate(positions):
        walk = path.get(s) if path else None
        pts = walk if walk is not None else np.tile([x, y], (frames_per_segment, 1))
        start.append(len(poses))
        poses.extend([[px, py, 0.0] for px, py in pts])
    start_arr = np.array(start)
    end = np.append(start_arr[1:] - 1, len(poses) - 1)
    rep = (start_arr + end) // 2
    seg_of = np.repeat(np.arange(len(positions)), np.diff(np.append(start_arr, len(poses))))
    desc = np.eye(max(len(positions), 2), dtype=np.float32)[seg_of]
    keyframes = tuple(np.array([r]) for r in rep)
    return GraphInputs(poses=np.array(poses), pose_frame=PoseFrame.GT, descriptors=desc, seg_start=start_arr,
                       seg_end=end, seg_representative=rep, seg_keyframes=keyframes)


class TestRules:
    def test_rewiring_splits_an_edge_a_new_place_lies_on(self) -> None:
        result = build_graph(hand_made([(0.0, 0.0), (6.0, 0.0), (3.0, 0.5)]), GraphConfig())
        graph = result.graph
        kinds = {(min(u, v), max(u, v)): k for u, v, k in zip(graph.edge_u.tolist(), graph.edge_v.tolist(),
                                                              graph.edge_kind, strict=True)}
        assert (0, 1) not in kinds
        assert kinds[(0, 2)] is EdgeKind.REWIRED and (1, 2) in kinds

    def test_no_rewiring_when_the_detour_is_long(self) -> None:
        conf = GraphConfig(rewire_max_detour=1.01)
        graph = build_graph(hand_made([(0.0, 0.0), (6.0, 0.0), (3.0, 1.5)]), conf).graph
        assert EdgeKind.REWIRED not in graph.edge_kind

    def test_passing_close_links_to_an_existing_place(self) -> None:
        walk = np.vstack([np.linspace([4.0, 3.0], [0.3, 0.3], 10), np.linspace([0.3, 0.3], [-6.0, 4.0], 30)])
        inputs = hand_made([(0.0, 0.0), (5.0, 0.0), (-4.0, 3.0)], path={2: walk})
        graph = build_graph(inputs, GraphConfig()).graph
        kinds = {(min(u, v), max(u, v)): k for u, v, k in zip(graph.edge_u.tolist(), graph.edge_v.tolist(),
                                                              graph.edge_kind, strict=True)}
        assert kinds.get((0, 2)) is EdgeKind.PROXIMITY

    def test_two_look_alike_places_make_the_match_ambiguous(self) -> None:
        inputs = hand_made([(0.0, 0.0), (3.0, -3.0), (6.0, 0.0), (3.0, 3.0), (3.0, 0.3)])
        desc = inputs.descriptors.copy()
        seg_of = np.repeat(np.arange(5), 10)
        desc[seg_of == 2] = desc[seg_of == 0]  # places 0 and 2 look the same
        desc[seg_of == 4] = desc[seg_of == 0]  # and so does the new place between them
        result = build_graph(dataclasses.replace(inputs, descriptors=desc), GraphConfig())
        last = result.decisions[-1]
        assert set(last.candidates) >= {0, 2}  # both looked alike: before, "ambiguous" (margin 0.002)
        assert not last.accepted and "ambiguous" in last.reason and last.margin == pytest.approx(0.0, abs=1e-6)

    def test_a_closure_the_pose_graph_disagrees_with_is_undone(self) -> None:
        inputs = hand_made([(0.0, 0.0), (3.0, 0.0), (0.0, 3.0)])  # the last place is 3 m from the first
        desc = inputs.descriptors.copy()
        seg_of = np.repeat(np.arange(3), 10)
        desc[seg_of == 2] = desc[seg_of == 0]  # ... but looks exactly like it
        inputs = dataclasses.replace(inputs, descriptors=desc)
        result = build_graph(inputs, GraphConfig())
        last = result.decisions[-1]
        assert not last.accepted and "rejected by the pose graph" in last.reason
        assert result.loop_closures == 0 and result.graph.num_nodes == 3
        np.testing.assert_allclose(result.segment_pose_opt[:, :2], [[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]], atol=1e-3)
        kept = build_graph(inputs, GraphConfig(min_loop_weight=0.0))  # without the check it is fused
        assert kept.decisions[-1].accepted and kept.graph.num_nodes == 2

    def test_a_different_looking_place_in_the_gate_is_a_new_node(self) -> None:
        result = build_graph(hand_made([(0.0, 0.0), (5.0, 0.0), (1.5, 0.0)]), GraphConfig())
        last = result.decisions[-1]
        assert last.candidates and not last.accepted and "looks alike" in last.reason
        assert result.graph.num_nodes == 3


class TestScore:
    def test_heading_difference_is_wrapped(self) -> None:
        near_pi = combined_score(1.0, 0.5, np.deg2rad(179.0))
        assert combined_score(1.0, 0.5, np.deg2rad(-179.0)) == pytest.approx(near_pi)
        assert combined_score(1.0, 0.5, np.deg2rad(358.0)) == pytest.approx(combined_score(1.0, 0.5, np.deg2rad(2.0)))

    def test_weights(self) -> None:
        assert combined_score(2.0, 0.1, np.pi) == pytest.approx(2.0)  # w = 0: position only
        assert combined_score(2.0, 0.1, 0.0) == pytest.approx(0.5 * 2.0 + 0.5 * 0.9)  # w = 0.5
        assert combined_score(2.0, 0.1, 0.0, position_scale_m=2.0) == pytest.approx(0.5 + 0.45)

    def test_visual_similarity_best_match_per_query(self) -> None:
        place = np.eye(3, dtype=np.float32)
        query = np.array([[1.0, 0.0, 0.0], [0.0, 0.6, 0.8]], dtype=np.float32)
        sim, qi, pj = visual_similarity(query, place)
        assert sim == pytest.approx((1.0 + 0.8) / 2) and (qi, pj) == (0, 0)


class TestChecks:
    def test_segments_out_of_order(self, world: World) -> None:
        inputs = world.inputs(PoseFrame.GT)
        with pytest.raises(ShapeError, match="time order"):
            dataclasses.replace(inputs, seg_start=inputs.seg_start[::-1].copy(), seg_end=inputs.seg_end[::-1].copy(),
                                seg_representative=inputs.seg_representative[::-1].copy())

    def test_keyframe_outside_its_segment(self, world: World) -> None:
        inputs = world.inputs(PoseFrame.GT)
        keyframes = list(inputs.seg_keyframes)
        keyframes[3] = np.array([int(inputs.seg_end[3]) + 5])
        with pytest.raises(ShapeError, match="segment 3"):
            dataclasses.replace(inputs, seg_keyframes=tuple(keyframes))

    def test_descriptor_rows(self, world: World) -> None:
        inputs = world.inputs(PoseFrame.GT)
        with pytest.raises(ShapeError, match="descriptors"):
            dataclasses.replace(inputs, descriptors=inputs.descriptors[:-1])

    def test_config_values(self) -> None:
        with pytest.raises(ConfigError, match="gate_chi2"):
            GraphConfig(gate_chi2=0.0)
        with pytest.raises(ConfigError, match="rewire_max_detour"):
            GraphConfig(rewire_max_detour=0.9)
        with pytest.raises(ConfigError, match="sequence_frames"):
            GraphConfig(sequence_frames=4)
        with pytest.raises(ConfigError, match="evidence_gate_m"):
            GraphConfig(evidence_gate_m=0.0)
        with pytest.raises(ConfigError, match="view_pairs"):
            GraphConfig(view_pairs=0)
        with pytest.raises(ConfigError, match="view_pair_max_sigma_m"):
            GraphConfig(view_pair_max_sigma_m=0.0)
        with pytest.raises(ConfigError, match="compass_min_matches"):
            GraphConfig(compass_min_matches=-1)


def corridor_walk(passes: list[int], seed: int = 0) -> GraphInputs:
    """Ground-truth walk along a 6 m corridor, one segment per pass: +1 faces +x, -1 faces -x.

    A frame's descriptor depends on where it is and which way it faces (a forward camera): the
    two travel directions look unalike, the same spot seen the same way looks alike.
    """
    rng = np.random.default_rng(seed)
    codes = rng.normal(size=(2, 13, 32))  # (direction, 0.5 m cell, D)
    poses, desc, bounds = [], [], []
    for direction in passes:
        x = np.linspace(0.0, 6.0, 61) if direction > 0 else np.linspace(6.0, 0.0, 61)
        theta = 0.0 if direction > 0 else np.pi
        bounds.append(len(poses))
        for xi in x:
            poses.append((xi, 0.0, theta))
            desc.append(codes[int(direction < 0), round(xi * 2)] + 0.1 * rng.normal(size=32))
    d = np.asarray(desc, dtype=np.float32)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    start = np.array(bounds, dtype=np.int64)
    end = np.append(start[1:] - 1, len(poses) - 1)
    p = np.asarray(poses)
    return GraphInputs(poses=p, pose_frame=PoseFrame.GT, descriptors=d, seg_start=start, seg_end=end,
                       seg_representative=(start + end) // 2,
                       seg_keyframes=tuple(np.array([a, (a + b) // 2, b]) for a, b in zip(start, end, strict=True)),
                       gt=p)


class TestFrameEvidence:
    def test_same_facing_revisit_closes_opposite_does_not(self) -> None:
        # out, back (faces the other way: no closure), out again (same frames, same way: closes with pass 0); the
        # passes' representatives all stand mid-corridor, which would make each a further visit of the last
        result = build_graph(corridor_walk([1, -1, 1]), GraphConfig(evidence=Evidence.FRAMES, same_place_m=0.0))
        kinds = [d.kind for d in result.decisions]
        assert kinds == [DecisionKind.FIRST, DecisionKind.NEW, DecisionKind.LOOP], [d.reason for d in result.decisions]
        assert result.decisions[2].node == 0 and result.graph.num_nodes == 2
        assert "same-facing" in result.decisions[1].reason

    def test_previous_place_once_left(self) -> None:
        # a second pass the same way round revisits the previous place (6 m of travel between the frames)
        result = build_graph(corridor_walk([1, 1]), GraphConfig(evidence=Evidence.FRAMES))
        assert result.decisions[1].kind is DecisionKind.LOOP and result.decisions[1].node == 0

    def test_segments_never_compare_the_previous_place(self) -> None:
        gt = corridor_walk([1, 1])
        assert build_graph(gt, GraphConfig()).loop_closures == 0  # the default compares segments
        odo = dataclasses.replace(gt, pose_frame=PoseFrame.ODOMETRY)
        frames = build_graph(odo, GraphConfig(evidence=Evidence.FRAMES))
        assert frames.loop_closures == 1 and frames.decisions[1].node == 0


def panoramic_walk(seed: int = 0) -> tuple[GraphInputs, np.ndarray]:
    """Odometry walk out along a 6 m corridor facing +x and back facing −x, one segment per pass.

    A frame's descriptor depends only on where it is (a rotation-invariant panorama descriptor),
    so the way back matches the way out frame for frame, facing the opposite way. Returns the
    inputs and the true heading (rad) of every frame.
    """
    rng = np.random.default_rng(seed)
    codes = rng.normal(size=(61, 32))  # (0.1 m step, D)
    x = np.concatenate([np.linspace(0.0, 6.0, 61), np.linspace(6.0, 0.0, 61)])
    theta = np.concatenate([np.zeros(61), np.full(61, np.pi)])
    poses = np.column_stack([x, np.full(len(x), 0.5), theta])
    desc = (codes[np.round(x * 10).astype(int)] + 0.01 * rng.normal(size=(len(x), 32))).astype(np.float32)
    desc /= np.linalg.norm(desc, axis=1, keepdims=True)
    start, end = np.array([0, 61]), np.array([60, 121])
    inputs = GraphInputs(poses=poses, pose_frame=PoseFrame.ODOMETRY, descriptors=desc, seg_start=start,
                         seg_end=end, seg_representative=np.array([20, 90]),
                         seg_keyframes=(np.array([10, 20, 30]), np.array([80, 90, 100])))
    return inputs, theta


class TestPanoramaHeading:
    """A panorama matches a revisit facing the other way; the loop factor must carry that turn."""

    conf = GraphConfig(evidence=Evidence.FRAMES, evidence_max_dtheta_rad=np.pi, sequence_frames=1)

    def test_opposite_facing_revisit_closes_with_the_true_relative_pose(self) -> None:
        inputs, theta = panoramic_walk()
        asked: list[tuple[int, int]] = []

        def compass(a: int, b: int) -> tuple[float, float]:
            asked.append((a, b))
            return float(np.angle(np.exp(1j * (theta[a] - theta[b])))), 0.9

        result = build_graph(dataclasses.replace(inputs, compass=compass), self.conf)
        last = result.decisions[1]
        assert last.kind is DecisionKind.LOOP, last.reason
        assert set(asked) == {(last.frame_new, last.frame_old)}  # once per pass (a calibrated one too)
        assert inputs.poses[last.frame_new, 0] == pytest.approx(inputs.poses[last.frame_old, 0])  # one spot
        assert "heading from the images +180° (compass agreement 0.90)" in last.reason
        # the odometry was exact: the closed graph keeps the true relative pose of the two visits
        opt, raw = result.segment_pose_opt, inputs.poses[inputs.seg_representative]
        np.testing.assert_allclose(relative(opt[0], opt[1]), relative(raw[0], raw[1]), atol=1e-4)

    def test_taken_as_same_facing_the_pose_graph_rejects_it(self) -> None:
        inputs, _ = panoramic_walk()
        result = build_graph(inputs, self.conf)
        last = result.decisions[1]
        assert not last.accepted and "rejected by the pose graph" in last.reason, last.reason
        assert "heading" not in last.reason and result.loop_closures == 0

    def test_panoramas_that_line_up_at_no_turn_are_refused(self) -> None:
        inputs, theta = panoramic_walk()
        inputs = dataclasses.replace(inputs, compass=lambda a, b: (float(theta[a] - theta[b]), 0.3))
        last = build_graph(inputs, self.conf).decisions[1]
        assert last.kind is DecisionKind.NEW and "compass agreement 0.30 < 0.36" in last.reason, last.reason
        kept = build_graph(inputs, dataclasses.replace(self.conf, min_compass_agreement=0.2)).decisions[1]
        assert kept.kind is DecisionKind.LOOP

    def test_a_turn_that_is_not_a_number_is_refused(self) -> None:
        inputs, _ = panoramic_walk()
        with pytest.raises(ShapeError, match="compass"):
            build_graph(dataclasses.replace(inputs, compass=lambda a, b: (float("nan"), 1.0)), self.conf)
        with pytest.raises(ConfigError, match="min_compass_agreement"):
            GraphConfig(min_compass_agreement=1.5)


def forward_revisit(lag_m: float = 2.0, seed: int = 0) -> GraphInputs:
    """Exact odometry: out along a 6 m corridor facing +x, back along a parallel one, out along the first again.

    Forward views change slowly along a corridor (descriptors interpolate codes 24 m apart), and on the
    second pass each frame looks most like the first pass's frame ``lag_m`` further on (the views of a
    few metres down a corridor look alike), so the best-looking pair is not the pair at one spot.
    """
    rng = np.random.default_rng(seed)
    x = np.linspace(0.0, 6.0, 61)

    def views(at: np.ndarray, codes: np.ndarray) -> np.ndarray:
        knots = np.arange(len(codes)) * 24.0
        d = np.column_stack([np.interp(at, knots, codes[:, k]) for k in range(codes.shape[1])])
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    corridor, other = rng.normal(size=(4, 32)), rng.normal(size=(4, 32))
    poses = np.vstack([np.column_stack([x, np.full(61, 0.5), np.zeros(61)]),
                       np.column_stack([x[::-1], np.full(61, 4.0), np.full(61, np.pi)]),
                       np.column_stack([x, np.full(61, 0.5), np.zeros(61)])])
    desc = np.vstack([views(x, corridor), views(x, other), views(np.minimum(x + lag_m, 9.0), corridor)])
    start, end = np.array([0, 61, 122]), np.array([60, 121, 182])
    return GraphInputs(poses=poses, pose_frame=PoseFrame.ODOMETRY, descriptors=desc.astype(np.float32),
                       seg_start=start, seg_end=end, seg_representative=np.array([30, 91, 152]),
                       seg_keyframes=(np.array([20, 30, 40]), np.array([81, 91, 101]), np.array([142, 152, 162])))


class TestForwardPair:
    """A forward camera's best-looking revisit pair lies along the track; the map decides where along it."""

    conf = GraphConfig(evidence=Evidence.FRAMES, sequence_frames=1, pair_tolerance=0.03)

    def test_the_pair_tied_is_the_nearest_that_looks_as_alike(self) -> None:
        inputs = forward_revisit()
        last = build_graph(inputs, self.conf).decisions[2]
        assert last.kind is DecisionKind.LOOP, last.reason
        gap = abs(inputs.poses[last.frame_new, 0] - inputs.poses[last.frame_old, 0])
        assert gap <= 0.3, (last.frame_new, last.frame_old)

    def test_without_it_the_best_looking_pair_lies_metres_apart(self) -> None:
        inputs = forward_revisit()
        last = build_graph(inputs, dataclasses.replace(self.conf, pair_tolerance=0.0)).decisions[2]
        assert abs(inputs.poses[last.frame_new, 0] - inputs.poses[last.frame_old, 0]) >= 1.5, last.reason

    def test_a_panorama_keeps_the_pair_its_compass_was_asked_about(self) -> None:
        inputs = dataclasses.replace(forward_revisit(), compass=lambda a, b: (0.0, 0.9))
        last = build_graph(inputs, self.conf).decisions[2]
        assert abs(inputs.poses[last.frame_new, 0] - inputs.poses[last.frame_old, 0]) >= 1.5, last.reason


class TestViewLoops:
    """Two perspective views measure where the newer camera stood: the loop factor ties that, not one spot."""

    conf = GraphConfig(evidence=Evidence.FRAMES, sequence_frames=1)

    @staticmethod
    def exact_views(inputs: GraphInputs, inliers: int = 120, asked: list | None = None):
        def view_pose(a: int, b: int) -> ViewPose | None:
            if asked is not None:
                asked.append((a, b))
            return ViewPose(relative(inputs.poses[b], inputs.poses[a]), inliers, 30)
        return view_pose

    def test_the_factor_ties_the_measured_offset_from_the_frame_passed_nearest(self) -> None:
        inputs = forward_revisit()
        asked: list[tuple[int, int]] = []
        result = build_graph(dataclasses.replace(inputs, view_pose=self.exact_views(inputs, asked=asked)), self.conf)
        last = result.decisions[2]
        assert last.kind is DecisionKind.LOOP and "matches agree" in last.reason, last.reason
        first_old = asked[0][1]
        assert abs(inputs.poses[last.frame_new, 0] - inputs.poses[first_old, 0]) >= 1.5  # the best-looking pair
        assert abs(inputs.poses[last.frame_new, 0] - inputs.poses[last.frame_old, 0]) <= 0.1  # the pair tied
        np.testing.assert_allclose(last.loop_offset, relative(inputs.poses[last.frame_old],
                                                              inputs.poses[last.frame_new]), atol=1e-9)
        # exact odometry and an exact measurement: the closed graph keeps the true relative pose of the visits
        opt, raw = result.segment_pose_opt, inputs.poses[inputs.seg_representative]
        np.testing.assert_allclose(relative(opt[0], opt[2]), relative(raw[0], raw[2]), atol=1e-4)

    def test_views_that_do_not_see_one_scene_are_refused(self) -> None:
        inputs = forward_revisit()
        few = build_graph(dataclasses.replace(inputs, view_pose=self.exact_views(inputs, inliers=20)), self.conf)
        assert few.loop_closures == 0
        assert "only 20 matches agree with their two-view geometry (< 30)" in few.decisions[2].reason
        none = build_graph(dataclasses.replace(inputs, view_pose=lambda a, b: None), self.conf)
        assert none.loop_closures == 0 and "too few matches" in none.decisions[2].reason
        kept = build_graph(dataclasses.replace(inputs, view_pose=self.exact_views(inputs, inliers=20)),
                           dataclasses.replace(self.conf, min_view_inliers=15))
        assert kept.loop_closures == 1

    def test_frames_around_a_pair_whose_views_do_not_match_are_tried(self) -> None:
        """The best-looking pair lies 2 m apart along the corridor, too far for its views to match; a frame
        of the earlier visit nearer the spot matches, and the closure ties the spot."""
        inputs = forward_revisit()
        exact = self.exact_views(inputs)
        asked: list[tuple[int, int]] = []

        def near_only(a: int, b: int) -> ViewPose | None:
            asked.append((a, b))
            return exact(a, b) if abs(inputs.poses[a, 0] - inputs.poses[b, 0]) <= 1.0 else None

        retried = build_graph(dataclasses.replace(inputs, view_pose=near_only), self.conf)
        last = retried.decisions[2]
        assert retried.loop_closures == 1, last.reason
        assert abs(inputs.poses[last.frame_new, 0] - inputs.poses[last.frame_old, 0]) <= 0.1
        assert len({b for _, b in asked}) > 2  # the best-looking frame, the ones around it, the nearest
        once = build_graph(dataclasses.replace(inputs, view_pose=near_only),
                           dataclasses.replace(self.conf, view_retry_spacing_m=0.0, view_pairs=1))
        assert once.loop_closures == 0 and "too few matches" in once.decisions[2].reason
        # where the odometry drifts too far to tell a spot from one 3 m off, only the best-looking pair counts
        loose = build_graph(dataclasses.replace(inputs, view_pose=near_only),
                            dataclasses.replace(self.conf, view_odometry_noise=OdometryNoise.PROTOCOL, view_pairs=1))
        assert loose.loop_closures == 0

    def test_other_pairs_are_checked_where_the_best_looking_one_does_not_match(self) -> None:
        """Without the retries around the best-looking pair, the other pairs that look alike (the nearest in
        the map among them) are checked: one taken at the spot matches. Where the odometry drifts too far to
        tell a spot from a look-alike a few metres off, only the best-looking pair counts."""
        inputs = forward_revisit()
        exact = self.exact_views(inputs)

        def near_only(a: int, b: int) -> ViewPose | None:
            return exact(a, b) if abs(inputs.poses[a, 0] - inputs.poses[b, 0]) <= 1.0 else None

        one = dataclasses.replace(self.conf, view_retry_spacing_m=0.0, view_pairs=1)
        views = dataclasses.replace(inputs, view_pose=near_only)
        assert build_graph(views, one).loop_closures == 0
        more = build_graph(views, dataclasses.replace(one, view_pairs=4))
        last = more.decisions[2]
        assert more.loop_closures == 1, last.reason
        assert abs(inputs.poses[last.frame_new, 0] - inputs.poses[last.frame_old, 0]) <= 1.0
        loose = dataclasses.replace(one, view_pairs=4, view_odometry_noise=OdometryNoise.PROTOCOL)
        assert build_graph(views, loose).loop_closures == 0

    def test_the_pairs_checked_start_with_the_best_looking_and_lie_apart(self) -> None:
        from vtslam_cli.core.mapping.graph_build.builder import _Builder

        inputs = forward_revisit()
        conf = dataclasses.replace(self.conf, view_pairs=4)
        builder = _Builder(dataclasses.replace(inputs, view_pose=self.exact_views(inputs)), conf)
        for seg in range(2):
            builder.step(seg)
        builder.add_variable(2)
        scored = builder.frame_candidates(2)
        best = next(row for row in scored if row[1] == 0)
        options = builder.pair_options[0]
        assert 2 <= len(options) <= 4 and options[0][:2] == (best[6], best[7])
        assert all(sim >= conf.frame_min_similarity for *_, sim in options)
        path = builder.path_m
        for i, (a_new, a_old, _) in enumerate(options):
            for b_new, b_old, _ in options[:i]:
                assert (abs(path[a_new] - path[b_new]) >= conf.view_retry_spacing_m
                        or abs(path[a_old] - path[b_old]) >= conf.view_retry_spacing_m)
        gaps = [abs(inputs.poses[n, 0] - inputs.poses[o, 0]) for n, o, _ in options]
        assert gaps[0] >= 1.5 and min(gaps) <= 0.3  # the best-looking pair lies metres apart, a later one at the spot

    def test_retries_ask_only_the_frames_of_the_candidate_place(self) -> None:
        """Around the end of the first corridor (node 0) the robot drove on into the next place; a match
        with one of its frames would say the robot saw that place, not node 0."""
        from vtslam_cli.core.mapping.graph_build.builder import _Builder

        asked: list[int] = []

        def record(a: int, b: int) -> ViewPose | None:
            asked.append(b)
            return None

        corridor = forward_revisit()
        inputs = dataclasses.replace(  # the first corridor in two places: frames 0-40 and 41-60
            corridor, view_pose=record, seg_start=np.array([0, 41, 61, 122]), seg_end=np.array([40, 60, 121, 182]),
            seg_representative=np.array([20, 50, 91, 152]),
            seg_keyframes=(np.array([10, 20, 30]), np.array([45, 50, 55]), *corridor.seg_keyframes[1:]))
        builder = _Builder(inputs, self.conf)
        for seg in range(3):
            builder.step(seg)
        assert builder.view_from_nearby(0, 175, 38) is None
        assert max(builder.frames_around(175, 38)) > 40  # the next place lies within 3 m of travel
        assert asked and max(asked) <= 40

    def test_a_look_alike_spot_the_odometry_puts_metres_away_is_refused(self) -> None:
        """Views of a corridor whose walls repeat a pattern say "one spot" for frames 2 m apart (and, here,
        nothing for the frames at the spot); the odometry, which drifts some centimetres over the 12 m between
        them, says otherwise."""
        inputs = forward_revisit()

        def look_alike(a: int, b: int) -> ViewPose | None:
            return ViewPose(np.zeros(3), 120, 30) if abs(inputs.poses[a, 0] - inputs.poses[b, 0]) >= 1.5 else None

        one_spot = dataclasses.replace(inputs, view_pose=look_alike)
        refused = build_graph(one_spot, self.conf)
        assert refused.loop_closures == 0
        assert "from where the odometry has it, more than its drift allows" in refused.decisions[2].reason
        unchecked = build_graph(one_spot, dataclasses.replace(self.conf, view_odometry_chi2=0.0))
        assert unchecked.loop_closures == 1
        # the protocol's motion model drifts far more: 2 m is within what it allows
        loose = build_graph(one_spot, dataclasses.replace(self.conf, view_odometry_noise=OdometryNoise.PROTOCOL))
        assert loose.loop_closures == 1
        with pytest.raises(ConfigError, match="view_odometry_chi2"):
            GraphConfig(view_odometry_chi2=-1.0)

    def test_where_the_odometry_drifts_metres_the_views_alone_must_tell_look_alikes_apart(self) -> None:
        """45 agreeing matches close the loop where the odometry knows the pair's offset to centimetres; where it
        drifts metres (the protocol's motion model over the 12 m between the visits) they do not: views of two
        look-alike places share that many."""
        inputs = forward_revisit()
        views = dataclasses.replace(inputs, view_pose=self.exact_views(inputs, inliers=45))
        assert build_graph(views, self.conf).loop_closures == 1
        protocol = dataclasses.replace(self.conf, view_odometry_noise=OdometryNoise.PROTOCOL)
        refused = build_graph(views, protocol)
        assert refused.loop_closures == 0
        assert "too far to tell a look-alike spot; that needs 56" in refused.decisions[2].reason
        assert build_graph(dataclasses.replace(inputs, view_pose=self.exact_views(inputs, inliers=60)),
                           protocol).loop_closures == 1
        assert build_graph(views, dataclasses.replace(protocol, min_view_inliers_drifted=45)).loop_closures == 1
        with pytest.raises(ConfigError, match="min_view_inliers_drifted"):
            GraphConfig(min_view_inliers_drifted=20)

    @staticmethod
    def drive_in(off_m: float, converge_m: float | None) -> GraphInputs:
        """:func:`forward_revisit` with its third pass starting ``off_m`` beside the first corridor and, with
        ``converge_m``, driving onto it by x = ``converge_m`` (else parallel to it); the frames off the track
        look the most like the first pass, as a forward camera sees a place before it is in it."""
        inputs = forward_revisit()
        x = np.linspace(0.0, 6.0, 61)
        if converge_m is None:
            y, heading = np.full(61, 0.5 + off_m), np.zeros(61)
        else:
            y = 0.5 + off_m * np.clip(1.0 - x / converge_m, 0.0, None)
            heading = np.where(x < converge_m, np.arctan2(-off_m, converge_m), 0.0)
        poses = inputs.poses.copy()
        poses[122:] = np.column_stack([x, y, heading])
        desc = inputs.descriptors.astype(np.float64).copy()
        rng = np.random.default_rng(3)
        on_track = np.flatnonzero(x >= 1.0) + 122
        desc[on_track] += rng.normal(scale=0.15, size=(len(on_track), desc.shape[1]))
        desc /= np.linalg.norm(desc, axis=1, keepdims=True)
        return dataclasses.replace(inputs, poses=poses, descriptors=desc.astype(np.float32))

    def test_the_pair_where_the_newer_track_passed_near_is_tied(self) -> None:
        """The best-looking frame stands 2 m off the first corridor, too far for a revisit; further on, its
        segment drives along the corridor, and the closure ties a pair there, measured from its own views.
        Only the best-looking pair is checked (no retries around it, no other pairs): it alone decides."""
        one = dataclasses.replace(self.conf, view_pairs=1, view_retry_spacing_m=0.0)

        def build(inputs: GraphInputs, view_pose=None):
            return build_graph(dataclasses.replace(inputs, view_pose=view_pose or self.exact_views(inputs)),
                               one).decisions[2]

        converging = self.drive_in(2.0, converge_m=3.0)
        asked: list[tuple[int, int]] = []
        last = build(converging, self.exact_views(converging, asked=asked))
        assert last.accepted, last.reason
        first_new = asked[0][0]
        assert converging.poses[first_new, 1] - 0.5 > 1.5  # the pair first measured lies off the track
        new, old = last.frame_new, last.frame_old
        assert np.hypot(*(converging.poses[new, :2] - converging.poses[old, :2])) <= 1.5
        assert (new, old) in asked  # measured from its own views
        np.testing.assert_allclose(last.loop_offset, relative(converging.poses[old], converging.poses[new]),
                                   atol=1e-9)

        parallel = self.drive_in(2.0, converge_m=None)
        refused = build(parallel)
        assert not refused.accepted and "off the earlier visit's path (> 1.50 m)" in refused.reason

        exact = self.exact_views(converging)

        def first_only(a: int, b: int) -> ViewPose | None:  # only the pair first asked sees one scene
            return exact(a, b) if a == first_new else None

        unseen = build(converging, first_only)
        assert not unseen.accepted and "where its track passed within 1.50 m, see one scene" in unseen.reason

    @staticmethod
    def bent_corridors(turn_rad_m: float) -> tuple[GraphInputs, np.ndarray]:
        """:func:`forward_revisit` with its third pass in two segments, each closing a loop with the first
        corridor, and odometry that turns ``turn_rad_m`` per metre too far left (a wheel-base error), the views
        exact; and the true poses."""
        truth = forward_revisit()
        steps = np.array([relative(truth.poses[i], truth.poses[i + 1]) for i in range(len(truth.poses) - 1)])
        steps[:, 2] += turn_rad_m * np.hypot(steps[:, 0], steps[:, 1])
        raw = [truth.poses[0]]
        for step in steps:
            raw.append(compose(raw[-1], step))
        inputs = dataclasses.replace(
            truth, poses=np.array(raw), view_pose=TestViewLoops.exact_views(truth),
            seg_start=np.array([0, 61, 122, 152]), seg_end=np.array([60, 121, 151, 182]),
            seg_representative=np.array([30, 91, 137, 167]),
            seg_keyframes=(np.array([20, 30, 40]), np.array([81, 91, 101]), np.array([127, 137, 147]),
                           np.array([157, 167, 177])))
        return inputs, truth.poses

    def test_the_final_solve_ties_each_loop_between_its_own_frames(self) -> None:
        """With the wheel error calibrated away, the final solve (variables at the matched frames) keeps each
        pair where its views put it; where no calibration removed that error, the odometry at its own noise
        level disagrees with the tight loops, the solve would undo a closure the online graph kept, and the map
        keeps the online graph."""
        inputs, truth = self.bent_corridors(0.02)
        timed = build_graph(inputs, self.conf)
        online = build_graph(inputs, dataclasses.replace(self.conf, pair_loop_sigma_m=None))
        assert timed.loop_closures == 2 and timed.calibration is not None
        opt = timed.trajectory.opt
        for d in (d for d in timed.decisions if d.kind in (DecisionKind.LOOP, DecisionKind.TIE)):
            assert np.linalg.norm(relative(opt[d.frame_old], opt[d.frame_new])[:2] - d.loop_offset[:2]) < 0.05
        assert np.abs(timed.graph.pose[:, :2] - online.graph.pose[:, :2]).max() > 1e-4  # a solve of its own
        assert np.linalg.norm(opt[:, :2] - truth[:, :2], axis=1).max() < 0.5 * np.linalg.norm(
            inputs.poses[:, :2] - truth[:, :2], axis=1).max()
        uncalibrated = dataclasses.replace(self.conf, calibrate_odometry=False)
        kept = build_graph(inputs, uncalibrated)
        assert kept.loop_closures == 2 and kept.calibration is None
        np.testing.assert_array_equal(
            kept.segment_pose_opt, build_graph(inputs, dataclasses.replace(uncalibrated, pair_loop_sigma_m=None)
                                               ).segment_pose_opt)
        with pytest.raises(ConfigError, match="pair_loop_sigma"):
            GraphConfig(pair_loop_sigma_rad=0.0)

    def test_a_build_takes_a_compass_or_views_not_both(self) -> None:
        inputs = forward_revisit()
        with pytest.raises(ShapeError, match="not both"):
            dataclasses.replace(inputs, view_pose=self.exact_views(inputs), compass=lambda a, b: (0.0, 1.0))
        with pytest.raises(ConfigError, match="min_view_inliers"):
            GraphConfig(min_view_inliers=3)
        with pytest.raises(ConfigError, match="view_candidates"):
            GraphConfig(view_candidates=0)

    @staticmethod
    def lap_and_again() -> GraphInputs:
        """A lap of a 6 m × 2 m block in one segment, then its first side again in the next."""
        rng = np.random.default_rng(1)
        side = np.linspace(0.0, 6.0, 61)
        lap = np.vstack([np.column_stack([side, np.zeros(61), np.zeros(61)]),
                         np.column_stack([np.full(21, 6.0), np.linspace(0, 2, 21), np.full(21, np.pi / 2)]),
                         np.column_stack([side[::-1], np.full(61, 2.0), np.full(61, np.pi)]),
                         np.column_stack([np.zeros(21), np.linspace(2, 0, 21), np.full(21, -np.pi / 2)])])
        again = np.column_stack([side, np.zeros(61), np.zeros(61)])
        codes = rng.normal(size=(61, 32))
        desc = np.vstack([codes, rng.normal(size=(103, 32)), codes + 0.01 * rng.normal(size=(61, 32))])
        desc = (desc / np.linalg.norm(desc, axis=1, keepdims=True)).astype(np.float32)
        return GraphInputs(poses=np.vstack([lap, again]), pose_frame=PoseFrame.ODOMETRY, descriptors=desc,
                           seg_start=np.array([0, 164]), seg_end=np.array([163, 224]),
                           seg_representative=np.array([30, 194]),
                           seg_keyframes=(np.array([20, 30, 40]), np.array([184, 194, 204])))

    @staticmethod
    def second_segment_candidates(inputs: GraphInputs, conf: GraphConfig) -> list:
        """The frame-evidence candidates of segment 1, after segment 0 made the first place."""
        from vtslam_cli.core.mapping.graph_build.builder import _Builder

        builder = _Builder(inputs, conf)
        builder.step(0)
        builder.add_variable(1)
        return builder.frame_candidates(1)

    def test_the_place_just_left_closes_a_loop_the_robot_drove_round(self) -> None:
        """Round the block (16 m of travel) and back to where it began: a revisit of the place just left, tied
        to it and not fused (the segment would go on into whatever lies beyond)."""
        inputs = self.lap_and_again()
        views = dataclasses.replace(inputs, view_pose=self.exact_views(inputs))
        result = build_graph(views, dataclasses.replace(self.conf, same_place_m=0.0))
        assert result.loop_closures == 1
        last = result.decisions[1]
        assert last.kind is DecisionKind.TIE and "loop closed with node 0" in last.reason
        assert "tied, not fused: the place just left" in last.reason and len(result.graph.node_id) == 2
        # both representatives stand on one spot, and the lap's odometry knows them to be: one place, tied
        on_spot = build_graph(views, self.conf)
        last = on_spot.decisions[1]
        assert last.kind is DecisionKind.TIE and on_spot.loop_closures == 1 and len(on_spot.graph.node_id) == 1
        assert "on the spot the last segment stood" in last.reason and tuple(on_spot.segment_node) == (0, 0)
        never = build_graph(dataclasses.replace(inputs, view_pose=self.exact_views(inputs)),
                            dataclasses.replace(self.conf, return_path_ratio=None))
        assert never.loop_closures == 0
        assert "no same-facing frame within the gate" in never.decisions[1].reason
        with pytest.raises(ConfigError, match="return_path_ratio"):
            GraphConfig(return_path_ratio=0.5)

    def test_driving_straight_on_does_not_return_to_the_place_just_left(self) -> None:
        """Down a corridor and on past a doorway, 0.3 m to the side: the first metres beyond it look like the
        corridor 2.8 m before, as two segments meeting at a doorway do. The robot drove hardly farther than the
        frames lie apart (1.07 times), so it did not come back: the corridor is no candidate. At a ratio of 1
        the look-alike frames would be its evidence."""
        rng = np.random.default_rng(2)
        x = np.linspace(0.0, 12.0, 121)
        codes = rng.normal(size=(121, 32))
        codes[61:81] = codes[33:53] + 0.01 * rng.normal(size=(20, 32))
        desc = (codes / np.linalg.norm(codes, axis=1, keepdims=True)).astype(np.float32)
        poses = np.column_stack([x, np.where(x > 6.0, 0.3, 0.0), np.zeros(121)])
        inputs = GraphInputs(poses=poses, pose_frame=PoseFrame.ODOMETRY, descriptors=desc,
                             seg_start=np.array([0, 61]), seg_end=np.array([60, 120]),
                             seg_representative=np.array([30, 90]),
                             seg_keyframes=(np.array([20, 30, 40]), np.array([80, 90, 100])))
        views = dataclasses.replace(inputs, view_pose=self.exact_views(inputs))
        assert build_graph(views, self.conf).loop_closures == 0

        assert self.second_segment_candidates(views, self.conf) == []
        (row,) = self.second_segment_candidates(views, dataclasses.replace(self.conf, return_path_ratio=1.0))
        assert row[1] == 0 and row[5] > 0.99 and 61 <= row[6] <= 80 and row[7] == row[6] - 28

    def test_odometry_that_jitters_on_the_spot_has_not_gone_round_a_loop(self) -> None:
        """Three metres down a corridor, then 40 odometry steps back and forth by 0.2 m at its end (8 m of
        path the robot never drove), then on: the frames just beyond look like the corridor 0.5 m before.
        The path is 17 times the frames' distance, yet the robot never went farther than 0.5 m from the older
        frame: no loop, and the look-alike frames are no evidence. Were half of ``min_revisit_path_m`` below
        that, they would be."""
        rng = np.random.default_rng(3)
        x = np.concatenate([np.linspace(0.0, 3.0, 31), np.tile([3.2, 3.0], 20), np.linspace(3.2, 4.2, 11)])
        codes = rng.normal(size=(len(x), 32))
        codes[71:76] = codes[26:31] + 0.01 * rng.normal(size=(5, 32))  # x 3.2-3.6 look like x 2.6-3.0
        desc = (codes / np.linalg.norm(codes, axis=1, keepdims=True)).astype(np.float32)
        inputs = GraphInputs(poses=np.column_stack([x, np.zeros(len(x)), np.zeros(len(x))]),
                             pose_frame=PoseFrame.ODOMETRY, descriptors=desc,
                             seg_start=np.array([0, 71]), seg_end=np.array([70, 81]),
                             seg_representative=np.array([15, 76]),
                             seg_keyframes=(np.array([10, 15, 20]), np.array([73, 76, 79])))
        views = dataclasses.replace(inputs, view_pose=self.exact_views(inputs))

        # frames farther on pass, unlike ones
        assert all(row[5] < 0.9 for row in self.second_segment_candidates(views, self.conf))
        (row,) = self.second_segment_candidates(views, dataclasses.replace(self.conf, min_revisit_path_m=0.5))
        assert row[1] == 0 and row[5] > 0.99 and 71 <= row[6] <= 75


def into_a_room_and_out(back_rep_x: float | None = None, noise: OdometryNoise | None = None,
                        depth_m: float = 3.0) -> GraphInputs:
    """Exact odometry of a robot that drives ``depth_m`` into a dead-end room facing +x (a frame per 0.1 m),
    turns on the spot at its end and drives back out, one segment each way; a forward camera's two directions
    look unalike. The first segment's representative stands half-way in, the second's at ``back_rep_x``
    (default: the same spot)."""
    rng = np.random.default_rng(4)
    steps = round(depth_m * 10) + 1
    x = np.linspace(0.0, depth_m, steps)
    turn = np.linspace(0.0, np.pi, 11)[1:-1]
    poses = np.vstack([np.column_stack([x, np.zeros(steps), np.zeros(steps)]),
                       np.column_stack([np.full(9, depth_m), np.zeros(9), turn]),
                       np.column_stack([x[::-1], np.zeros(steps), np.full(steps, np.pi)])])
    desc = rng.normal(size=(len(poses), 32))
    desc = (desc / np.linalg.norm(desc, axis=1, keepdims=True)).astype(np.float32)
    rep = steps // 2
    back = steps + 9
    back_rep = back + int(np.argmin(np.abs(x[::-1] - (x[rep] if back_rep_x is None else back_rep_x))))
    return GraphInputs(poses=poses, pose_frame=PoseFrame.ODOMETRY, descriptors=desc,
                       seg_start=np.array([0, back]), seg_end=np.array([back - 1, len(poses) - 1]),
                       seg_representative=np.array([rep, back_rep]),
                       seg_keyframes=(np.array([rep - 10, rep, rep + 10]), back_rep + np.array([-5, 0, 5])),
                       gt=poses, room=["office"] * len(poses), odometry_noise=noise)


class TestSameSpot:
    """A segment whose representative stands where the previous one's did, as the odometry knows, is a further
    visit of that place: the way into a room and the way back out past the same spot are one place."""

    conf = GraphConfig(evidence=Evidence.FRAMES, sequence_frames=1, calibrate_odometry=False)

    def test_the_way_back_out_is_the_place_of_the_way_in(self) -> None:
        inputs = into_a_room_and_out()
        result = build_graph(inputs, self.conf)
        last = result.decisions[1]
        assert last.kind is DecisionKind.STAY and not last.accepted and last.node == 0, last.reason
        assert "on the spot the last segment stood (0.00 m from it" in last.reason
        assert result.graph.num_nodes == 1 and tuple(result.segment_node) == (0, 0)
        assert result.graph.keyframes[0] == (5, 15, 25, 50, 55, 60)  # the node keeps the views of both ways
        assert len(result.graph.edge_u) == 0 and result.loop_closures == 0
        ev = evaluate_map(result.graph, result.decisions, result.trajectory, inputs.seg_start, inputs.seg_end,
                          inputs.seg_representative, inputs.room)
        assert (ev.nodes, ev.loop_closures, ev.nodes_per_room_instance) == (1, 0, 1.0)
        never = build_graph(inputs, dataclasses.replace(self.conf, same_place_m=0.0))
        assert never.decisions[1].kind is DecisionKind.NEW and never.graph.num_nodes == 2

    def test_a_spot_farther_than_same_place_m_is_a_new_place(self) -> None:
        """0.8 m apart, as consecutive segments of two rooms meeting at a doorway lie at the least (the path
        rule, below, left out)."""
        spot_only = dataclasses.replace(self.conf, same_path_share=0.0)
        result = build_graph(into_a_room_and_out(back_rep_x=0.7), spot_only)
        assert result.decisions[1].kind is DecisionKind.NEW and result.graph.num_nodes == 2
        assert build_graph(into_a_room_and_out(back_rep_x=0.7), dataclasses.replace(spot_only, same_place_m=1.0)
                           ).decisions[1].kind is DecisionKind.STAY

    def test_the_way_back_over_the_same_ground_is_the_place_of_the_way_in(self) -> None:
        """The representatives 0.8 m apart, but the way back runs over the ground of the way in: a stay."""
        inputs = into_a_room_and_out(back_rep_x=0.7)
        result = build_graph(inputs, self.conf)
        last = result.decisions[1]
        assert last.kind is DecisionKind.STAY and last.node == 0 and result.graph.num_nodes == 1, last.reason
        assert "on the last segment's path (90% of its frames within 0.50 m of it)" in last.reason
        # 90 % of its frames: those of the turn, and the way back as far as the odometry knows the way (σ ≤ 0.25 m)
        assert build_graph(inputs, dataclasses.replace(self.conf, same_path_share=0.95)
                           ).decisions[1].kind is DecisionKind.NEW

    def test_new_ground_beyond_a_doorway_is_a_new_place(self) -> None:
        """3 m east, then through a doorway 3 m north: the second segment begins beside the first's end but
        drives ground the first never covered, and its representative stands 2 m away."""
        east = np.column_stack([np.linspace(0, 3, 31), np.zeros(31), np.zeros(31)])
        north = np.column_stack([np.full(31, 3.0), np.linspace(0.1, 3.1, 31), np.full(31, np.pi / 2)])
        poses = np.vstack([east, north])
        desc = np.random.default_rng(5).normal(size=(62, 32))
        desc = (desc / np.linalg.norm(desc, axis=1, keepdims=True)).astype(np.float32)
        inputs = GraphInputs(poses=poses, pose_frame=PoseFrame.ODOMETRY, descriptors=desc,
                             seg_start=np.array([0, 31]), seg_end=np.array([30, 61]),
                             seg_representative=np.array([15, 51]),
                             seg_keyframes=(np.array([5, 15, 25]), np.array([41, 51, 56])), gt=poses)
        result = build_graph(inputs, self.conf)
        assert result.decisions[1].kind is DecisionKind.NEW and result.graph.num_nodes == 2, result.decisions[1].reason
        assert build_graph(inputs, dataclasses.replace(self.conf, same_path_share=0.1)
                           ).decisions[1].kind is DecisionKind.STAY  # its first frames do lie by the first's end

    def test_odometry_that_does_not_know_the_way_back_makes_a_new_place(self) -> None:
        """5 m into the room and back: a real robot's odometry knows the spot to 0.23 m (1 σ), the protocol's,
        whose half-turn at the room's end is far noisier, not to half of ``same_place_m``; 8 m in and back, not
        even a real robot's. Where the odometry does not know the way back, the spot could be another's."""
        assert build_graph(into_a_room_and_out(depth_m=5.0), self.conf).decisions[1].kind is DecisionKind.STAY
        for inputs in (into_a_room_and_out(depth_m=5.0, noise=OdometryNoise.PROTOCOL),
                       into_a_room_and_out(depth_m=8.0)):
            result = build_graph(inputs, self.conf)
            assert result.decisions[1].kind is DecisionKind.NEW and result.graph.num_nodes == 2

    def test_config_value(self) -> None:
        with pytest.raises(ConfigError, match="same_place_m"):
            GraphConfig(same_place_m=-0.5)
        for share in (-0.1, 1.1):
            with pytest.raises(ConfigError, match="same_path_share"):
                GraphConfig(same_path_share=share)


def down_and_back(length_m: float = 4.0, aside_m: float = 0.0, noise: OdometryNoise | None = None) -> GraphInputs:
    """Exact odometry (a frame per 0.1 m) of a robot that drives ``length_m`` east along a corridor, 2.5 m
    north into a room and back out, and west along the corridor again ``aside_m`` to the side: four segments
    (east, north, south, west) whose views never look alike (a forward camera, the other way)."""
    n = round(length_m * 10) + 1
    x = np.linspace(0.0, length_m, n)
    poses = np.vstack([np.column_stack([x, np.zeros(n), np.zeros(n)]),
                       np.column_stack([np.full(26, length_m), np.linspace(0.1, 2.6, 26), np.full(26, np.pi / 2)]),
                       np.column_stack([np.full(21, length_m + 0.05), np.linspace(2.5, 0.5, 21),
                                        np.full(21, -np.pi / 2)]),
                       np.column_stack([x[::-1], np.full(n, aside_m), np.full(n, np.pi)])])
    start = np.cumsum([0, n, 26, 21])
    end = np.append(start[1:], len(poses)) - 1
    rep = (start + end) // 2
    desc = np.random.default_rng(6).normal(size=(len(poses), 32))
    desc = (desc / np.linalg.norm(desc, axis=1, keepdims=True)).astype(np.float32)
    return GraphInputs(poses=poses, pose_frame=PoseFrame.ODOMETRY, descriptors=desc, seg_start=start, seg_end=end,
                       seg_representative=rep, seg_keyframes=tuple(np.array([a, r, b]) for a, r, b in
                                                                    zip(start, rep, end, strict=True)),
                       gt=poses, room=["corridor"] * len(poses), odometry_noise=noise)


class TestRevisitByGeometry:
    """A segment that drives an older place's ground again joins it where the map knows the way between them
    well enough; the views alone (a forward camera facing the other way) could not say so."""

    conf = GraphConfig(evidence=Evidence.FRAMES, sequence_frames=1, calibrate_odometry=False)

    def test_the_way_back_along_the_corridor_joins_the_way_out(self) -> None:
        inputs = down_and_back()
        result = build_graph(inputs, self.conf)
        kinds = [d.kind for d in result.decisions]
        assert kinds == [DecisionKind.FIRST, DecisionKind.NEW, DecisionKind.STAY, DecisionKind.REVISIT]
        last = result.decisions[3]
        assert last.accepted and last.node == last.best_candidate == 0, last.reason
        assert "fused with node 0 by geometry: 90% of its frames lie within 0.50 m" in last.reason
        assert "known to σ ≤ 0.50 m" in last.reason
        assert last.distance_m <= 0.5 and abs(last.loop_offset[2]) > 3.0  # one spot, facing the other way
        assert result.graph.num_nodes == 2 and tuple(result.segment_node) == (0, 1, 1, 0)
        assert result.loop_closures == 1 and len(result.loop_weights) == 0  # no factor: nothing was measured
        assert {(int(u), int(v)) for u, v in zip(result.graph.edge_u, result.graph.edge_v, strict=True)} == {(0, 1)}
        ev = evaluate_map(result.graph, result.decisions, result.trajectory, inputs.seg_start, inputs.seg_end,
                          inputs.seg_representative, inputs.room)
        assert (ev.loop_closures, ev.loop_revisits, ev.lc_true_positives) == (1, 1, 1)
        never = build_graph(inputs, dataclasses.replace(self.conf, revisit_max_sigma_m=None))
        assert never.decisions[3].kind is DecisionKind.NEW and never.graph.num_nodes == 3

    def test_a_wider_radius_takes_the_way_back_along_the_other_side_of_the_corridor(self) -> None:
        """0.8 m to the side is other ground at ``revisit_radius_m`` 0.5, the same corridor at 1.0."""
        assert build_graph(down_and_back(aside_m=0.8), self.conf).decisions[3].kind is DecisionKind.NEW
        wide = build_graph(down_and_back(aside_m=0.8), dataclasses.replace(self.conf, revisit_radius_m=1.0))
        assert wide.decisions[3].kind is DecisionKind.REVISIT, wide.decisions[3].reason
        assert "lie within 1.00 m of the place's in the map" in wide.decisions[3].reason

    def test_no_fusion_where_the_map_is_not_sure_or_the_ground_is_new(self) -> None:
        """6 m down the corridor a real robot's odometry no longer knows the way back to 0.5 m, the protocol's
        not even over 4 m; 0.8 m to the side is other ground."""
        for inputs in (down_and_back(length_m=6.0), down_and_back(noise=OdometryNoise.PROTOCOL),
                       down_and_back(aside_m=0.8)):
            result = build_graph(inputs, self.conf)
            assert result.decisions[3].kind is DecisionKind.NEW, result.decisions[3].reason
            assert all(d.kind is not DecisionKind.REVISIT for d in result.decisions)

    def test_config_value(self) -> None:
        with pytest.raises(ConfigError, match="revisit_max_sigma_m"):
            GraphConfig(revisit_max_sigma_m=0.0)
        with pytest.raises(ConfigError, match="revisit_radius_m"):
            GraphConfig(revisit_radius_m=-1.0)


def meeting_walk(shift_y: float = 0.0, seed: int = 0) -> GraphInputs:
    """Two passes along a 6 m corridor facing +x, one segment each, with odometry (exact but for ``shift_y``,
    m sideways on the second pass). The second pass looks like the first over its first 2 m only, then sees
    a room beyond: the two places meet there, they are not one place."""
    rng = np.random.default_rng(seed)
    codes = rng.normal(size=(2, 13, 32))  # (which place, 0.5 m cell, D)
    x = np.linspace(0.0, 6.0, 61)
    cell = np.round(x * 2).astype(int)
    second = np.where((x <= 2.0)[:, None], codes[0, cell], codes[1, cell])
    desc = (np.vstack([codes[0, cell], second]) + 0.1 * rng.normal(size=(122, 32))).astype(np.float32)
    desc /= np.linalg.norm(desc, axis=1, keepdims=True)
    gt = np.column_stack([np.tile(x, 2), np.zeros(122), np.zeros(122)])
    odo = gt.copy()
    odo[61:, 1] = shift_y
    start, end = np.array([0, 61]), np.array([60, 121])
    return GraphInputs(poses=odo, pose_frame=PoseFrame.ODOMETRY, descriptors=desc, seg_start=start, seg_end=end,
                       seg_representative=np.array([30, 91]),
                       seg_keyframes=(np.array([10, 30, 50]), np.array([71, 91, 111])), gt=gt)


class TestTies:
    """A closure fuses two places only where they look alike as wholes; where they only meet it ties them."""

    # the second pass begins again where the first began, so that its representative stands on the first's spot;
    # its odometry jumps sideways there, as no wheel odometry does, so the online graph alone says what a tie does
    conf = GraphConfig(evidence=Evidence.FRAMES, sequence_frames=1, min_loop_weight=0.0, calibrate_odometry=False,
                       fuse_min_place_similarity=None, same_place_m=0.0, pair_loop_sigma_m=None)

    def test_places_that_only_meet_are_tied_not_fused(self) -> None:
        inputs = meeting_walk()
        fused = build_graph(inputs, self.conf)
        assert fused.decisions[1].kind is DecisionKind.LOOP and fused.graph.num_nodes == 1
        tied = build_graph(inputs, dataclasses.replace(self.conf, fuse_min_place_similarity=0.9))
        last = tied.decisions[1]
        assert last.kind is DecisionKind.TIE and last.accepted, last.reason
        assert (last.node, last.best_candidate) == (1, 0) and tied.graph.num_nodes == 2
        assert "tied, not fused: the places look alike as wholes at" in last.reason
        assert tied.loop_closures == 1 and len(tied.loop_weights) == 1
        assert inputs.poses[last.frame_new, 0] <= 2.0  # the pair lies where the places meet
        assert tuple(tied.segment_node) == (0, 1)

    def test_a_tie_corrects_the_drift_as_a_fusion_does(self) -> None:
        inputs = meeting_walk(shift_y=0.5)
        tied = build_graph(inputs, dataclasses.replace(self.conf, fuse_min_place_similarity=0.9))
        fused = build_graph(inputs, self.conf)
        assert tied.decisions[1].kind is DecisionKind.TIE
        # the factor pulls the second pass back towards the first, by as much as the fusion's
        assert abs(tied.segment_pose_opt[1, 1]) < 0.25
        assert tied.segment_pose_opt[1, 1] == pytest.approx(fused.segment_pose_opt[1, 1], abs=1e-6)

    def test_places_alike_as_wholes_still_fuse(self) -> None:
        conf = GraphConfig(evidence=Evidence.FRAMES, fuse_min_place_similarity=0.9)
        result = build_graph(corridor_walk([1, 1]), conf)
        assert result.decisions[1].kind is DecisionKind.LOOP and result.graph.num_nodes == 1

    def test_evaluation_counts_a_tie_as_a_closure_and_no_merge(self) -> None:
        inputs = meeting_walk()
        result = build_graph(inputs, dataclasses.replace(self.conf, fuse_min_place_similarity=0.9))
        room = ["corridor"] * 122
        ev = evaluate_map(result.graph, result.decisions, result.trajectory, inputs.seg_start, inputs.seg_end,
                          inputs.seg_representative, room)
        assert (ev.loop_closures, ev.loop_ties, ev.lc_true_positives, ev.lc_true_positives_segments) == (1, 1, 1, 1)
        assert ev.false_merge_rate == 0.0 and ev.nodes == 2

    def test_config_values(self) -> None:
        with pytest.raises(ConfigError, match="fuse_min_place_similarity"):
            GraphConfig(fuse_min_place_similarity=1.5)


def one_spot_twice_drawn(seed: int = 0) -> GraphInputs:
    """Ground-truth walk whose last segment comes back to a spot that two places share.

    Segment 0 runs along a corridor (x 0 → 8); segment 1 goes round (up, left); segment 2 comes down and
    back along the corridor to x = 1, matching segment 0 over its last metre only (a place tied to it, its
    centre 5 m from segment 0's); segment 3 goes down and comes back to x 0.4 → 1, the spot both share.
    A frame's descriptor depends on where it is (a panorama), and on which part of the walk it is in."""
    rng = np.random.default_rng(seed)
    corridor = rng.normal(size=(41, 32))  # the corridor's 0.2 m cells, x 0..8

    def walk(*corners: tuple[float, float]) -> np.ndarray:
        pts = [np.array(corners[0], float)]
        for a, b in itertools.pairwise(corners):
            n = max(1, round(np.hypot(b[0] - a[0], b[1] - a[1]) / 0.1))
            pts.extend(np.linspace(a, b, n + 1)[1:])
        return np.array(pts)

    segs = [walk((0, 0), (8, 0)), walk((8, 0.1), (8, 6), (-4, 6)), walk((-4, 5.9), (-4, 0), (1, 0)),
            walk((1, -0.1), (1, -5), (0.4, -5), (0.4, 0), (1, 0))]
    xy = np.vstack(segs)
    on_corridor = (np.abs(xy[:, 1]) < 1e-6) & (xy[:, 0] >= -1e-6)
    desc = rng.normal(size=(len(xy), 32))  # everywhere else a view of its own
    desc[on_corridor] = corridor[np.round(xy[on_corridor, 0] / 0.2).astype(int)]
    desc = (desc + 0.05 * rng.normal(size=desc.shape)).astype(np.float32)
    desc /= np.linalg.norm(desc, axis=1, keepdims=True)
    poses = np.column_stack([xy, np.zeros(len(xy))])
    start = np.cumsum([0] + [len(s) for s in segs[:-1]])
    end = np.append(start[1:] - 1, len(xy) - 1)
    return GraphInputs(poses=poses, pose_frame=PoseFrame.GT, descriptors=desc, seg_start=start, seg_end=end,
                       seg_representative=(start + end) // 2,
                       seg_keyframes=tuple(np.array([a, (a + b) // 2, b]) for a, b in zip(start, end, strict=True)))


class TestRivals:
    conf = GraphConfig(evidence=Evidence.FRAMES, evidence_max_dtheta_rad=np.pi, sequence_frames=1,
                       fuse_min_place_similarity=0.9)

    def test_two_places_matched_at_one_spot_are_no_rivals(self) -> None:
        result = build_graph(one_spot_twice_drawn(), self.conf)
        kinds = [d.kind for d in result.decisions]
        why = [d.reason for d in result.decisions]
        assert kinds[:3] == [DecisionKind.FIRST, DecisionKind.NEW, DecisionKind.TIE], why
        last = result.decisions[3]
        assert last.accepted and last.best_candidate in (0, 2), last.reason
        assert set(last.candidates) >= {0, 2}  # both looked alike: before, "ambiguous" (margin 0.002)
