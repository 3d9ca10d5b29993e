import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.support.synthetic_maps import EITHER_WAY, SPACING_M, loop_route, make_recording, make_world, snake_route
from vtslam_cli.core.geometry import apply_se2, fit_se2, wrap_angle
from vtslam_cli.core.mapping.align import (
    AlignConfig,
    AlignResult,
    OdometryChain,
    Views,
    align_graphs,
    mutual_descriptor_matches,
    mutual_matches,
    node_similarity,
    offset_frames,
    processing_order,
    ransac_se2,
    shared_views,
    transform_graph,
)
from vtslam_cli.core.mapping.align.associate import consistent_views
from vtslam_cli.core.mapping.align.register import _pair_match
from vtslam_cli.core.mapping.graph import EdgeKind, Graph, PoseFrame
from vtslam_cli.errors import ConfigError, NoMatchError, ShapeError

angles = st.floats(-np.pi, np.pi, allow_nan=False)


def _inverse(transform: np.ndarray) -> np.ndarray:
    theta, tx, ty = transform
    c, s = np.cos(theta), np.sin(theta)
    return np.array([-theta, -(c * tx + s * ty), -(-s * tx + c * ty)])


def _ate_m(graph: Graph) -> float:
    """RMS node position error after an SE(2) fit to ground truth."""
    fit = fit_se2(graph.pose[:, :2], graph.gt_xy)
    return float(np.sqrt(np.mean(np.sum((apply_se2(fit, graph.pose[:, :2]) - graph.gt_xy) ** 2, axis=1))))


def _duplicates_per_room(graph: Graph) -> float:
    """Nodes beyond one per lattice place (the place is the ground truth rounded to the lattice), per room."""
    places = {tuple(p) for p in np.round(graph.gt_xy / SPACING_M).astype(int).tolist()}
    return (graph.num_nodes - len(places)) / len(set(graph.room))


def _positions_by_input_node(result: AlignResult, names: list[str]) -> dict[tuple[str, int], np.ndarray]:
    """Fused position of every input node, keyed by (input sequence, node id)."""
    out = {}
    for row, group in enumerate(result.members):
        for k, node in group:
            out[(names[k], node)] = result.graph.pose[row, :2]
    return out


@pytest.fixture(scope="module")
def world():
    return make_world()


def _three_recordings(world, drift_m: float):
    """Three recordings of one world, each in its own odometry frame."""
    a = make_recording(world, snake_route(world, "rows") + loop_route(world, 1), seed=1, sequence="a", drift_m=drift_m)
    b = make_recording(world, snake_route(world, "cols") + loop_route(world, 1), seed=2, sequence="b",
                       drift_m=drift_m, world_from_frame=(1.0, 5.0, -3.0))
    c = make_recording(world, loop_route(world), seed=3, sequence="c", drift_m=drift_m,
                       world_from_frame=(-2.5, -4.0, 7.0))
    return a, b, c


@pytest.fixture(scope="module")
def three(world):
    """The three recordings at a drift of 0.1 m a step (``_graphs`` makes their frames unique)."""
    return _three_recordings(world, 0.1)


def _graphs(recordings) -> list[Graph]:
    return [offset_frames(r.graph, 100_000 * i) for i, r in enumerate(recordings)]


class TestRansacSe2:
    def test_ignores_outliers(self):
        rng = np.random.default_rng(0)
        src = rng.uniform(-20, 20, size=(40, 2))
        truth = np.array([2.0, 3.0, -1.0])
        dst = apply_se2(truth, src) + rng.normal(scale=0.05, size=src.shape)
        dst[:15] = rng.uniform(-20, 20, size=(15, 2))  # 37 % wrong matches
        got, inliers = ransac_se2(src, dst, iterations=500, inlier_m=0.5, min_baseline_m=1.0, rng=rng)
        assert inliers[15:].all() and inliers[:15].sum() <= 1
        assert np.allclose(got, truth, atol=0.05)

    def test_no_hypothesis_possible(self):
        _, inliers = ransac_se2(np.zeros((3, 2)), np.zeros((3, 2)), iterations=10, inlier_m=0.5,
                                  min_baseline_m=1.0, rng=np.random.default_rng(0))
        assert not inliers.any()


class TestNodeSimilarity:
    @given(st.integers(0, 10_000))
    @settings(max_examples=30)
    def test_equals_best_keyframe_cosine(self, seed):
        rng = np.random.default_rng(seed)
        da = rng.normal(size=(9, 4)).astype(np.float32)
        db = rng.normal(size=(7, 4)).astype(np.float32)
        da /= np.linalg.norm(da, axis=1, keepdims=True)
        db /= np.linalg.norm(db, axis=1, keepdims=True)
        oa, ob = rng.integers(0, 4, size=9), rng.integers(0, 3, size=7)
        got = node_similarity(da, oa, 5, db, ob, 4)
        for i in range(5):
            for j in range(4):
                pairs = [float(da[p] @ db[q]) for p in np.flatnonzero(oa == i) for q in np.flatnonzero(ob == j)]
                assert got[i, j] == pytest.approx(max(pairs) if pairs else -1.0, abs=1e-6)

    def test_dimension_mismatch(self):
        with pytest.raises(ShapeError, match=r"\(1, 3\) and \(1, 4\)"):
            node_similarity(np.ones((1, 3)), [0], 1, np.ones((1, 4)), [0], 1)


class TestMutualMatches:
    @given(st.integers(0, 10_000))
    @settings(max_examples=30)
    def test_symmetric(self, seed):
        sim = np.random.default_rng(seed).uniform(-1, 1, size=(6, 8))
        forward = {tuple(p) for p in mutual_matches(sim, 0.0)}
        backward = {tuple(p[::-1]) for p in mutual_matches(sim.T, 0.0)}
        assert forward == backward

    def test_threshold(self):
        sim = np.array([[0.9, 0.1], [0.2, 0.4]])
        assert mutual_matches(sim, 0.5).tolist() == [[0, 0]]


class TestMutualDescriptorMatches:
    @given(st.integers(0, 10_000), st.integers(1, 7))
    @settings(max_examples=30)
    def test_equals_mutual_matches_of_the_full_similarity(self, seed, chunk):
        rng = np.random.default_rng(seed)
        da, db = rng.normal(size=(11, 4)).astype(np.float32), rng.normal(size=(9, 4)).astype(np.float32)
        expected = mutual_matches(da @ db.T, 0.1)
        assert np.array_equal(mutual_descriptor_matches(da, db, 0.1, chunk=chunk), expected)


@given(st.integers(0, 10_000), st.integers(1, 6))
@settings(max_examples=30)
def test_pair_match_is_node_similarity_and_mutual_matches_in_one_pass(seed, chunk):
    rng = np.random.default_rng(seed)
    da, db = rng.normal(size=(12, 4)).astype(np.float32), rng.normal(size=(9, 4)).astype(np.float32)
    da /= np.linalg.norm(da, axis=1, keepdims=True)
    db /= np.linalg.norm(db, axis=1, keepdims=True)
    oa, ob = rng.integers(0, 5, size=12), rng.integers(0, 4, size=9)
    got = _pair_match(da, oa, 6, db, ob, 4, chunk=chunk)
    assert np.allclose(got.node_sim, node_similarity(da, oa, 6, db, ob, 4), atol=1e-6)
    expected = mutual_descriptor_matches(da, db, -2.0)
    assert sorted(map(tuple, got.pairs.tolist())) == sorted(map(tuple, expected.tolist()))
    assert np.allclose(got.cosine, np.sum(da[got.pairs[:, 0]] * db[got.pairs[:, 1]], axis=1), atol=1e-6)


class TestAlignGraphs:
    def test_registration_recovers_a_known_transform(self, world):
        """Inverse property: move a map by a known SE(2), register it back onto the original."""
        a = make_recording(world, snake_route(world, "rows"), seed=1, sequence="a", drift_m=0.0, place_noise_m=0.0)
        truth = np.array([2.2, -7.0, 11.0])
        moved = dataclasses.replace(transform_graph(a.graph, truth), sequence="moved")
        result = align_graphs([a.graph, offset_frames(moved, 10_000)], AlignConfig())
        reg = result.registrations[1]
        assert reg.estimated and reg.inliers == len(a.graph.descriptors)  # every keyframe agrees
        assert np.allclose(reg.transform, _inverse(truth), atol=1e-6)
        assert result.graph.num_nodes == a.graph.num_nodes
        assert np.allclose(result.graph.pose[:, :2], a.graph.pose[:, :2], atol=1e-4)

    def test_fused_map_beats_every_single_recording(self, three):
        result = align_graphs(_graphs(three), EITHER_WAY)
        fused = result.graph
        assert fused.pose_frame is PoseFrame.ALIGNED
        assert _ate_m(fused) < min(_ate_m(r.graph) for r in three)
        assert _duplicates_per_room(fused) < min(_duplicates_per_room(r.graph) for r in three)
        rooms = set(fused.room)
        assert all(set(r.graph.room) <= rooms for r in three)
        assert result.fused_nodes > 0.8 * max(r.graph.num_nodes for r in three)

    def test_edges_of_every_recording_survive(self, three):
        graphs = _graphs(three)
        result = align_graphs(graphs, AlignConfig())
        fused_row = {}
        for row, group in enumerate(result.members):
            for k, node in group:
                fused_row[(k, node)] = row
        links = {(min(u, v), max(u, v)) for u, v in zip(result.graph.edge_u, result.graph.edge_v, strict=True)}
        for k, g in enumerate(graphs):
            for u, v in zip(g.edge_u, g.edge_v, strict=True):
                a, b = fused_row[(k, int(u))], fused_row[(k, int(v))]
                if a == b or (min(a, b), max(a, b)) in links:
                    continue
                # A re-routed edge: the way through the inserted node joins its ends.
                via = [n for n in range(result.graph.num_nodes)
                       if (min(a, n), max(a, n)) in links and (min(n, b), max(n, b)) in links]
                assert via, f"edge {u}-{v} of input {k} was lost"

    def test_incremental_equals_all_at_once(self, three):
        graphs = _graphs(three)
        names = [g.sequence for g in graphs]
        once = align_graphs(graphs, AlignConfig())
        first = align_graphs(graphs[:2], AlignConfig())
        then = align_graphs([first.graph, graphs[2]], AlignConfig())
        assert abs(then.graph.num_nodes - once.graph.num_nodes) <= 0.05 * once.graph.num_nodes
        # The fused position of every input node; A's and B's through the intermediate map.
        via_first = {(names[k], node): int(first.graph.node_id[row])
                     for row, group in enumerate(first.members) for k, node in group}
        pos_once = _positions_by_input_node(once, names)
        pos_then = _positions_by_input_node(then, ["ab", "c"])
        keys = sorted(pos_once)
        inc = np.array([pos_then[("ab", via_first[key])] if key in via_first else pos_then[key] for key in keys])
        ref = np.array([pos_once[key] for key in keys])
        assert np.sqrt(np.mean(np.sum((inc - ref) ** 2, axis=1))) < 0.3

    def test_independent_of_input_order(self, three):
        graphs = _graphs(three)
        names = [g.sequence for g in graphs]
        forward = align_graphs(graphs, AlignConfig())
        backward = align_graphs(graphs[::-1], AlignConfig())
        assert abs(forward.graph.num_nodes - backward.graph.num_nodes) <= 0.05 * forward.graph.num_nodes
        pos_f = _positions_by_input_node(forward, names)
        pos_b = _positions_by_input_node(backward, names[::-1])
        keys = sorted(pos_f)
        f = np.array([pos_f[key] for key in keys])
        b = np.array([pos_b[key] for key in keys])
        fit = fit_se2(b, f)  # the reference frames differ: compare after one rigid fit
        assert np.sqrt(np.mean(np.sum((apply_se2(fit, b) - f) ** 2, axis=1))) < 0.3
        # The same input nodes fuse together whichever map comes first.
        same_f = np.linalg.norm(f[:, None] - f[None], axis=2) < 1e-9
        same_b = np.linalg.norm(b[:, None] - b[None], axis=2) < 1e-9
        assert np.mean(same_f == same_b) > 0.99

    def test_every_input_order_gives_one_map(self, three):
        """Processing follows the inputs' content, so any order fuses the same places at the same positions
        (up to the frame of the first input, removed by one rigid fit)."""
        import itertools

        graphs = _graphs(three)
        names = [g.sequence for g in graphs]
        forward = align_graphs(graphs, AlignConfig())
        pos_f = _positions_by_input_node(forward, names)
        keys = sorted(pos_f)
        f = np.array([pos_f[key] for key in keys])
        groups_f = {frozenset((names[k], n) for k, n in group) for group in forward.members}
        for perm in itertools.permutations(range(3)):
            other = align_graphs([graphs[k] for k in perm], AlignConfig())
            assert {frozenset((names[perm[k]], n) for k, n in group) for group in other.members} == groups_f
            pos_o = _positions_by_input_node(other, [names[k] for k in perm])
            o = np.array([pos_o[key] for key in keys])
            assert np.sqrt(np.mean(np.sum((apply_se2(fit_se2(o, f), o) - f) ** 2, axis=1))) < 1e-6
            if perm[0] == 0:  # the same first input: the same frame
                assert np.allclose(o, f, atol=1e-6)

    def test_registrations_are_relative_to_the_first_input(self, world):
        """Whichever input processing starts from, input k's registration takes its frame into the first's."""
        a = make_recording(world, snake_route(world, "rows"), seed=1, sequence="b", drift_m=0.0, place_noise_m=0.0)
        truth = np.array([2.2, -7.0, 11.0])
        moved = dataclasses.replace(transform_graph(a.graph, truth), sequence="a")  # "a" is processed first
        result = align_graphs([a.graph, offset_frames(moved, 10_000)], AlignConfig())
        assert not result.registrations[0].estimated and np.allclose(result.registrations[0].transform, 0.0)
        assert result.registrations[1].estimated
        assert np.allclose(result.registrations[1].transform, _inverse(truth), atol=1e-6)
        assert np.allclose(result.graph.pose[:, :2], a.graph.pose[:, :2], atol=1e-4)

    def test_assume_same_frame_skips_registration(self, world):
        a = make_recording(world, snake_route(world, "rows"), seed=1, sequence="a", pose_frame=PoseFrame.GT)
        b = make_recording(world, snake_route(world, "cols"), seed=2, sequence="b", pose_frame=PoseFrame.GT)
        result = align_graphs([a.graph, offset_frames(b.graph, 1000)], EITHER_WAY, assume_same_frame=True)
        assert not result.registrations[1].estimated
        assert np.allclose(result.registrations[1].transform, 0.0)
        assert result.fused_nodes > 0.8 * a.graph.num_nodes

    def test_unrelated_maps_do_not_register(self, world):
        a = make_recording(world, snake_route(world, "rows"), seed=1, sequence="a")
        other = make_recording(make_world(seed=99), snake_route(world, "rows"), seed=2, sequence="elsewhere")
        with pytest.raises(NoMatchError, match="elsewhere"):
            align_graphs([a.graph, offset_frames(other.graph, 1000)], AlignConfig())

    def test_inputs_are_not_mutated(self, three):
        graphs = _graphs(three)
        before = [(g.pose.copy(), g.descriptors.copy(), g.edge_u.copy()) for g in graphs]
        align_graphs(graphs, AlignConfig())
        for g, (pose, desc, eu) in zip(graphs, before, strict=True):
            assert np.array_equal(g.pose, pose) and np.array_equal(g.descriptors, desc)
            assert np.array_equal(g.edge_u, eu)

    def test_keyframes_are_capped(self, three):
        graphs = _graphs(three)
        result = align_graphs(graphs, AlignConfig(max_keyframes_per_node=4))
        g = result.graph
        assert max(len(k) for k in g.keyframes) <= 4
        for row, node in enumerate(g.node_id):
            assert set(g.descriptor_frame[g.descriptor_node == node]) == set(g.keyframes[row])
            assert len(g.keyframe_images[row]) == len(g.keyframes[row])

    def test_deterministic(self, three):
        one = align_graphs(_graphs(three), AlignConfig())
        two = align_graphs(_graphs(three), AlignConfig())
        assert np.array_equal(one.graph.pose, two.graph.pose)

    def test_needs_two_graphs(self, three):
        with pytest.raises(ShapeError, match="got 1"):
            align_graphs([three[0].graph], AlignConfig())

    def test_descriptor_dimensions_must_agree(self, three):
        a = three[0].graph
        b = dataclasses.replace(offset_frames(three[1].graph, 1000),
                                descriptors=np.ones((len(three[1].graph.descriptors), 5), np.float32))
        with pytest.raises(ShapeError, match="dimension"):
            align_graphs([a, b], AlignConfig())


def _line_graph(xy: np.ndarray, sequence: str, frame0: int, appearance: np.ndarray) -> Graph:
    k = len(xy)
    return Graph(
        node_id=np.arange(k), pose=np.column_stack([xy, np.zeros(k)]), cov=np.tile(np.eye(3) * 0.01, (k, 1, 1)),
        keyframes=tuple((frame0 + i,) for i in range(k)), keyframe_images=tuple(("x",) for _ in range(k)),
        segments=tuple((i,) for i in range(k)), gt_xy=xy.copy(), room=tuple("R-A" for _ in range(k)),
        category=tuple("R" for _ in range(k)), edge_u=np.arange(k - 1), edge_v=np.arange(1, k),
        edge_kind=tuple(EdgeKind.SEQUENTIAL for _ in range(k - 1)),
        edge_length_m=np.linalg.norm(np.diff(xy, axis=0), axis=1), descriptors=appearance.astype(np.float32),
        descriptor_node=np.arange(k), descriptor_frame=frame0 + np.arange(k), sequence=sequence,
    )


def _looks(n: int) -> np.ndarray:
    """``n`` views that do not look alike at all (orthogonal descriptors)."""
    return np.eye(8)[:n]


def test_rerouting_splits_an_edge_through_a_node_its_recording_saw():
    """A's corridor has nodes 6 m apart; B passes the middle, and A's frames on the way saw B's middle place
    (a view of node 0 taken at 2.8 m): A's long edge is split through B's node, each half along A's path."""
    look = _looks(4)
    a = _line_graph(np.array([[0.0, 0.0], [6.0, 0.0]]), "a", 0, look[[0, 2]])
    a = dataclasses.replace(a, descriptors=look[[0, 1, 2]].astype(np.float32), descriptor_node=np.array([0, 0, 1]),
                            descriptor_frame=np.array([0, 5, 1]),
                            edge_path=(np.array([[0.0, 0.0], [2.8, 0.1], [6.0, 0.0]]),))
    a_views = np.array([[0.0, 0.0, 0.0], [2.8, 0.1, 0.0], [6.0, 0.0, 0.0]])
    b = _line_graph(np.array([[0.0, 0.3], [3.0, 0.4], [6.0, 0.3], [6.0, 4.0]]), "b", 100, look[[0, 1, 2, 3]])
    result = align_graphs([a, b], AlignConfig(match_distance_m=2.0), assume_same_frame=True,
                          keyframe_pose=[a_views, None])
    g = result.graph
    assert result.rerouted_edges == 1
    middle = int(np.argmin(np.linalg.norm(g.pose[:, :2] - [3.0, 0.4], axis=1)))
    ends = [int(np.argmin(np.linalg.norm(g.pose[:, :2] - xy, axis=1))) for xy in ([0.0, 0.0], [6.0, 0.0])]
    links = {(min(u, v), max(u, v)) for u, v in zip(g.edge_u.tolist(), g.edge_v.tolist(), strict=True)}
    assert (min(ends), max(ends)) not in links  # A's long edge is gone …
    assert all((min(e, middle), max(e, middle)) in links for e in ends)  # … replaced by the way through B's node
    rewired = [g.path_of(e) for e, kind in enumerate(g.edge_kind) if kind is EdgeKind.REWIRED]
    assert len(rewired) == 2 and all(len(p) >= 3 for p in rewired)  # the halves keep A's driven path


def test_no_edge_between_places_no_recording_drove_between():
    """The issue's KT ↔ PA case: B's place PA sits, by B's drift, on A's corridor KT → next (0.4 m off it) but
    lies 12.2 m away in truth; A never saw it. Splitting A's edge there would make a 3 m edge between places
    12 m apart through walls: no edge may join places that no recording drove between."""
    look = _looks(5)
    a = _line_graph(np.array([[0.0, 0.0], [6.0, 0.0]]), "a", 0, look[[0, 2]])  # KT → the next place
    b = _line_graph(np.array([[3.0, 4.0], [3.0, 0.4]]), "b", 100, look[[3, 4]])  # … → PA
    b = dataclasses.replace(b, gt_xy=np.array([[3.0, 16.0], [3.0, 12.2]]))
    config = AlignConfig(match_distance_m=2.0)
    driven = {frozenset(p) for g in (a, b) for p in zip(g.gt_xy[g.edge_u].round(1).tolist(),
                                                          g.gt_xy[g.edge_v].round(1).tolist(), strict=True)
              for p in [tuple(map(tuple, p))]}

    def undriven(result: AlignResult) -> int:
        g = result.graph
        ends = zip(g.gt_xy[g.rows_of(g.edge_u)].round(1).tolist(), g.gt_xy[g.rows_of(g.edge_v)].round(1).tolist(),
                   strict=True)
        return sum(frozenset((tuple(u), tuple(v))) not in driven for u, v in ends)

    assert undriven(align_graphs([a, b], config, assume_same_frame=True)) == 0
    # by position alone (the thesis's rule, and this module's before the fix) the invented edges appear
    by_position = align_graphs([a, b], dataclasses.replace(config, reroute_min_views=0), assume_same_frame=True)
    assert by_position.rerouted_edges == 1 and undriven(by_position) == 2


def test_fused_edges_keep_the_driven_path():
    """An edge whose recording drove round a corner keeps that path in the fused map, moved with its nodes."""
    look = _looks(3)
    a = _line_graph(np.array([[0.0, 0.0], [6.0, 0.0]]), "a", 0, look[[0, 1]])
    a = dataclasses.replace(a, edge_path=(np.array([[0.0, 0.0], [3.0, 2.0], [6.0, 0.0]]),))
    b = _line_graph(np.array([[0.0, 0.1], [6.0, 0.1]]), "b", 100, look[[0, 1]])
    g = align_graphs([a, b], AlignConfig(match_distance_m=2.0), assume_same_frame=True).graph
    assert g.num_edges == 1
    path = g.path_of(0)
    assert len(path) == 3 and abs(path[1, 1] - 2.0) < 0.2  # the corner, not the straight line
    assert g.edge_path_length_m[0] > 7.0


def test_rerouting_respects_the_direction_cosine():
    look = _looks(4)
    a = _line_graph(np.array([[0.0, 0.0], [2.0, 0.0]]), "a", 0, look[[0, 2]])
    # B's middle node is 0.9 m off the edge: u→n and n→v turn by ~84°, cosine ≈ 0.1.
    b = _line_graph(np.array([[0.0, 0.2], [1.0, 0.9], [2.0, 0.2]]), "b", 100, look[[0, 1, 2]])
    result = align_graphs([a, b], AlignConfig(match_distance_m=2.0, reroute_min_views=0), assume_same_frame=True)
    assert result.rerouted_edges == 0
    assert EdgeKind.REWIRED not in result.graph.edge_kind


def test_shared_views_counts_alike_matches_by_place():
    pairs = np.array([[0, 0], [1, 2], [2, 1], [3, 3]])
    cosine = np.array([0.9, 0.7, 0.65, 0.3], dtype=np.float32)  # the last pair does not look alike
    owner_a, owner_b = np.array([0, 0, 1, 1]), np.array([0, 1, 1, 1])
    assert shared_views(pairs, cosine, owner_a, owner_b, 2, 2, 0.6).tolist() == [[1, 1], [0, 1]]


def test_fusion_can_require_shared_views(three):
    """match_min_views: a node fuses into a place only when enough of their views match; the true places still do."""
    graphs = _graphs(three)
    gated = align_graphs(graphs, dataclasses.replace(EITHER_WAY, match_min_views=1))
    assert gated.fused_nodes > 0.8 * max(r.graph.num_nodes for r in three)
    assert align_graphs(graphs, AlignConfig(match_min_views=10**6)).fused_nodes == 0


def test_a_fusion_ties_its_members_most_alike_shared_views(three):
    """Each member beyond a place's first is tied to a member of another recording through their most alike
    shared views (one of each node's keyframes), not through the nodes' own poses, and the result says which
    frames those are; the ties of a place form a tree rooted at its first member."""
    graphs = _graphs(three)
    result = align_graphs(graphs, AlignConfig())
    assert len(result.evidence) == result.merged_input_nodes
    members = {m for group in result.members for m in group[1:]}
    assert {e.member for e in result.evidence} == members
    viewed = [e for e in result.evidence if e.member_frame >= 0]
    assert len(viewed) > 0.8 * len(result.evidence)
    place_of = {m: c for c, group in enumerate(result.members) for m in group}
    for e in viewed:
        member, partner = graphs[e.member[0]], graphs[e.partner[0]]
        assert e.member[0] != e.partner[0] and place_of[e.member] == place_of[e.partner]
        assert e.member_frame in member.descriptor_frame[member.descriptor_node == e.member[1]]
        assert e.partner_frame in partner.descriptor_frame[partner.descriptor_node == e.partner[1]]
    partner_of = {e.member: e.partner for e in result.evidence}
    for group in result.members:
        for member in group[1:]:
            seen = {member}
            while member != group[0]:
                member = partner_of[member]
                assert member not in seen and member in group
                seen.add(member)


def test_two_nodes_of_one_recording_are_tied_through_the_node_whose_views_they_share(three):
    """Where one recording's node shares views with two of another's (a segment that spans two places), both
    join it where their views put them: neither is tied to the other at zero translation, which would draw onto one
    spot two nodes their own map puts apart."""
    result = align_graphs(_graphs(three), AlignConfig())
    evidence = {e.member: e for e in result.evidence}
    doubled = [group for group in result.members if len({k for k, _ in group}) < len(group)]
    assert doubled
    for group in doubled:
        for member in group[1:]:
            tie = evidence[member]
            assert tie.partner[0] != member[0] and tie.member_frame >= 0 and tie.partner_frame >= 0


def test_views_agree_only_where_the_cameras_stood_close_and_faced_one_way():
    """Two cameras 1.2 m apart facing opposite ways (within the offset: aliasing) are no evidence; null turns
    the heading test off (views that are a place's whichever way it is crossed)."""
    here = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.1], [0.0, 0.0, 3.0], [0.0, 0.0, 0.1]])
    there = np.array([[0.5, 0.5, 0.5], [1.2, 0.0, 0.1 + np.pi], [0.0, 0.0, -3.0], [3.0, 0.0, 0.1]])
    assert consistent_views(here, there, AlignConfig()).tolist() == [True, False, True, False]
    assert consistent_views(here, there, EITHER_WAY).tolist() == [True, True, True, False]


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(angles, angles, angles, angles, angles, angles), min_size=1, max_size=8), angles,
       st.floats(-5, 5), st.floats(-5, 5))
def test_view_agreement_is_symmetric_and_frame_free(rows, theta, tx, ty):
    """Whether two views agree depends on neither their order nor the common frame they are drawn in."""
    poses = np.array(rows, dtype=float).reshape(-1, 6)
    a, b = poses[:, :3] * [0.5, 0.5, 1.0], poses[:, 3:] * [0.5, 0.5, 1.0]
    move = np.array([theta, tx, ty])
    conf = AlignConfig()
    near_edge = ((np.abs(np.linalg.norm(a[:, :2] - b[:, :2], axis=1) - conf.fusion_view_offset_m) < 1e-6)
                 | (np.abs(np.abs(wrap_angle(a[:, 2] - b[:, 2])) - conf.appearance_max_turn_rad) < 1e-9))
    agree = consistent_views(a, b, conf)
    assert (agree == consistent_views(b, a, conf)).all()
    moved = consistent_views(apply_se2(move, a), apply_se2(move, b), conf)
    assert (agree == moved)[~near_edge].all()


def test_a_route_driven_backwards_shares_no_view_with_a_forward_camera(world):
    """Places alike in descriptor but passed facing the other way are not a view seen again: with the heading
    test no node fuses by shared views; without it the places fuse."""
    route = snake_route(world, "rows")
    a = make_recording(world, route, seed=1, sequence="a", drift_m=0.0, place_noise_m=0.0)
    b = make_recording(world, route[::-1], seed=2, sequence="b", drift_m=0.0, place_noise_m=0.0)
    graphs = [a.graph, offset_frames(b.graph, 10_000)]
    assert align_graphs(graphs, AlignConfig()).fused_nodes == 0
    either_way = align_graphs(graphs, EITHER_WAY)
    assert either_way.fused_nodes > 0.8 * a.graph.num_nodes


def test_shared_views_fuse_places_that_drift_put_apart(world):
    """A loose 5 m gate with one shared view against position alone (2.5 m) on strongly drifting maps (0.3 m a
    step, protocol-like: their views lie up to 3 m apart after registration, so the view gate is opened to 3 m)."""
    graphs = _graphs(_three_recordings(world, 0.3))
    by_position = align_graphs(graphs, AlignConfig(match_distance_m=2.5, match_min_views=0))
    by_views = align_graphs(graphs, dataclasses.replace(EITHER_WAY, fusion_view_offset_m=3.0))
    assert _duplicates_per_room(by_views.graph) < _duplicates_per_room(by_position.graph)
    assert _ate_m(by_views.graph) < _ate_m(by_position.graph)


def test_config_is_checked():
    with pytest.raises(ConfigError, match="k_nearest"):
        AlignConfig(k_nearest=0)
    with pytest.raises(ConfigError, match="match_min_views"):
        AlignConfig(match_min_views=-1)
    with pytest.raises(ConfigError, match="reroute_cosine"):
        AlignConfig(reroute_cosine=1.5)
    for turn in (0.0, 3.5):
        with pytest.raises(ConfigError, match="appearance_max_turn_rad"):
            AlignConfig(appearance_max_turn_rad=turn)


def test_keyframe_positions_steer_registration(world):
    """Nodes sit at their segment's representative, 1.5 m from where most keyframes were taken."""
    a = make_recording(world, snake_route(world, "rows"), seed=1, sequence="a", drift_m=0.0, place_noise_m=0.0)
    truth = np.array([0.8, 4.0, -2.0])
    b = transform_graph(make_recording(world, snake_route(world, "cols"), seed=2, sequence="b", drift_m=0.0,
                                       place_noise_m=0.0).graph, truth)
    true_kf = [g.pose[g.rows_of(g.descriptor_node)] for g in (a.graph, b)]
    # Move b's nodes (not its keyframes) 1.5 m along its own heading.
    shifted = b.pose.copy()
    shifted[:, 0] += 1.5 * np.cos(b.pose[:, 2])
    shifted[:, 1] += 1.5 * np.sin(b.pose[:, 2])
    b_moved = offset_frames(b.with_poses(shifted), 10_000)
    with_kf = align_graphs([a.graph, b_moved], AlignConfig(), keyframe_pose=true_kf)
    assert np.allclose(with_kf.registrations[1].transform, _inverse(truth), atol=1e-6)
    with pytest.raises(ShapeError, match="keyframe_pose"):
        align_graphs([a.graph, b_moved], AlignConfig(), keyframe_pose=[true_kf[0]])
    with pytest.raises(ShapeError, match=r"keyframe_pose\[1\]"):
        align_graphs([a.graph, b_moved], AlignConfig(), keyframe_pose=[true_kf[0], true_kf[1][:3]])


def test_views_replace_the_keyframes_in_registration(world):
    """Frames given as views steer registration as keyframe poses do (same setting as the test above)."""
    a = make_recording(world, snake_route(world, "rows"), seed=1, sequence="a", drift_m=0.0, place_noise_m=0.0)
    truth = np.array([0.8, 4.0, -2.0])
    b = transform_graph(make_recording(world, snake_route(world, "cols"), seed=2, sequence="b", drift_m=0.0,
                                       place_noise_m=0.0).graph, truth)
    true_kf = b.pose[b.rows_of(b.descriptor_node)]
    shifted = b.pose.copy()
    shifted[:, 0] += 1.5 * np.cos(b.pose[:, 2])
    shifted[:, 1] += 1.5 * np.sin(b.pose[:, 2])
    b_moved = offset_frames(b.with_poses(shifted), 10_000)
    without = align_graphs([a.graph, b_moved], AlignConfig())
    assert not np.allclose(without.registrations[1].transform, _inverse(truth), atol=1e-3)
    views = [None, Views(b.descriptors, b.descriptor_node, true_kf, b_moved.descriptor_frame)]
    with_views = align_graphs([a.graph, b_moved], AlignConfig(), views=views)
    assert np.allclose(with_views.registrations[1].transform, _inverse(truth), atol=1e-6)


class TestViews:
    def test_shapes_are_checked(self, three):
        g = three[0].graph
        with pytest.raises(ShapeError, match="Views needs"):
            Views(g.descriptors, g.descriptor_node[:-1], np.zeros((len(g.descriptors), 3)), g.descriptor_frame)
        with pytest.raises(ShapeError, match="Views needs"):
            Views(g.descriptors, g.descriptor_node, np.zeros((len(g.descriptors), 3)), g.descriptor_frame[:-1])
        with pytest.raises(ShapeError, match="finite"):
            Views(g.descriptors, g.descriptor_node, np.full((len(g.descriptors), 3), np.nan), g.descriptor_frame)

    def test_views_must_fit_their_graph(self, three):
        graphs = _graphs(three)
        g = graphs[1]
        good = Views(g.descriptors, g.descriptor_node, g.pose[g.rows_of(g.descriptor_node)], g.descriptor_frame)
        with pytest.raises(ShapeError, match="one entry per graph"):
            align_graphs(graphs, AlignConfig(), views=[None, good])
        unknown = Views(g.descriptors, g.descriptor_node + 10_000, good.pose, good.frame)
        with pytest.raises(ShapeError, match=r"views\[1\] name nodes"):
            align_graphs(graphs, AlignConfig(), views=[None, unknown, None])
        narrow = Views(g.descriptors[:, :5], g.descriptor_node, good.pose, good.frame)
        with pytest.raises(ShapeError, match=r"views\[1\] descriptors are 5-d"):
            align_graphs(graphs, AlignConfig(), views=[None, narrow, None])

    def test_keyframes_as_views_change_nothing(self, three):
        graphs = _graphs(three)
        views = [Views(g.descriptors, g.descriptor_node, g.pose[g.rows_of(g.descriptor_node)], g.descriptor_frame)
                 for g in graphs]
        plain = align_graphs(graphs, AlignConfig())
        viewed = align_graphs(graphs, AlignConfig(), views=views)
        np.testing.assert_allclose(viewed.graph.pose, plain.graph.pose, atol=1e-9)
        assert viewed.members == plain.members


def _bend(graph: Graph, from_row: int, angle_rad: float) -> Graph:
    """The graph with every node from ``from_row`` on turned about that node (a map a wrong closure bent)."""
    pose = graph.pose.copy()
    pivot = pose[from_row, :2].copy()
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    d = pose[from_row:, :2] - pivot
    pose[from_row:, 0] = pivot[0] + c * d[:, 0] - s * d[:, 1]
    pose[from_row:, 1] = pivot[1] + s * d[:, 0] + c * d[:, 1]
    pose[from_row:, 2] = np.angle(np.exp(1j * (pose[from_row:, 2] + angle_rad)))
    return graph.with_poses(pose)


def _visit_chain(graph: Graph, odom: np.ndarray) -> OdometryChain:
    """One visit per node in creation order, with the given raw odometry and the graph's own estimate."""
    start = np.zeros(graph.num_nodes, bool)
    start[0] = True
    return OdometryChain(graph.node_id.copy(), odom, graph.pose.copy(), start)


class TestOdometryChains:
    def test_the_optimisation_works_from_odometry_not_the_distorted_estimate(self, world):
        a = make_recording(world, snake_route(world, "rows"), seed=1, sequence="a", drift_m=0.02)
        b = make_recording(world, snake_route(world, "cols"), seed=2, sequence="b", drift_m=0.02,
                           world_from_frame=(0.5, 2.0, 1.0))
        # a's estimate is stretched by 25 % (every edge a little, as a wrong closure spreads its error).
        stretched = a.graph.pose.copy()
        stretched[:, :2] *= 1.25
        bent_a = a.graph.with_poses(stretched)
        graphs = [bent_a, offset_frames(b.graph, 10_000)]
        config = dataclasses.replace(EITHER_WAY, fusion_view_offset_m=3.0)  # the stretched estimate: views metres apart
        from_estimate = align_graphs(graphs, config)
        from_odometry = align_graphs(graphs, config, chains=[_visit_chain(bent_a, a.graph.pose),
                                                                    _visit_chain(b.graph, b.graph.pose)])
        assert _ate_m(from_odometry.graph) < 0.5 * _ate_m(from_estimate.graph)
        assert _ate_m(from_odometry.graph) < 0.3

    def test_chain_shapes_are_checked(self, three):
        g = three[0].graph
        with pytest.raises(ShapeError, match="OdometryChain"):
            OdometryChain(g.node_id, g.pose[:-1], g.pose, np.zeros(g.num_nodes, bool))
        with pytest.raises(ShapeError, match="finite"):
            OdometryChain(g.node_id[:1], np.full((1, 3), np.nan), g.pose[:1], np.ones(1, bool))
        stranger = OdometryChain(np.array([123456]), g.pose[:1], g.pose[:1], np.ones(1, bool))
        with pytest.raises(ShapeError, match="does not have"):
            align_graphs(_graphs(three[:2]), AlignConfig(), chains=[stranger, None])
        with pytest.raises(ShapeError, match="chains needs one entry"):
            align_graphs(_graphs(three[:2]), AlignConfig(), chains=[None])


def test_appearance_factors_pull_a_bent_map_onto_the_other(world):
    """Registration can only align the straight part; views that look alike tie the bent part too."""
    a = make_recording(world, snake_route(world, "rows"), seed=1, sequence="a", drift_m=0.02, desc_noise=0.1)
    b = make_recording(world, snake_route(world, "rows"), seed=2, sequence="b", drift_m=0.02, desc_noise=0.1,
                       world_from_frame=(0.5, 2.0, 1.0))
    bent_b = _bend(b.graph, b.graph.num_nodes // 2, 0.35)
    graphs = [a.graph, offset_frames(bent_b, 10_000)]
    chains = [_visit_chain(a.graph, a.graph.pose), _visit_chain(bent_b, bent_b.pose)]
    without = align_graphs(graphs, AlignConfig(appearance_min_similarity=2.0), chains=chains)
    with_views = align_graphs(graphs, AlignConfig(), chains=chains)
    assert with_views.fused_nodes > without.fused_nodes
    assert _ate_m(with_views.graph) < _ate_m(without.graph)


class TestDescriptorGroups:
    """A fused input's keyframes are matched per recording, as if its recordings were aligned separately."""

    def test_each_recording_of_a_fused_input_keeps_its_matches(self, three):
        graphs = _graphs(three)
        first = align_graphs(graphs[:2], AlignConfig())
        groups = (first.graph.descriptor_frame >= 100_000).astype(np.int64)  # b's frames are offset by 100,000
        assert 0 < groups.sum() < len(groups)
        pooled = align_graphs([first.graph, graphs[2]], AlignConfig())
        grouped = align_graphs([first.graph, graphs[2]], AlignConfig(), descriptor_groups=[groups, None])
        separate = align_graphs(graphs, AlignConfig())
        # Mutual matches over the pooled views keep one recording's per view; per recording, both count.
        assert grouped.registrations[1].matches > pooled.registrations[1].matches
        assert grouped.registrations[1].matches == separate.registrations[2].matches
        assert abs(grouped.graph.num_nodes - separate.graph.num_nodes) <= 0.05 * separate.graph.num_nodes

    def test_groups_are_checked(self, three):
        graphs = _graphs(three[:2])
        with pytest.raises(ShapeError, match="descriptor_groups needs one entry"):
            align_graphs(graphs, AlignConfig(), descriptor_groups=[None])
        with pytest.raises(ShapeError, match=r"descriptor_groups\[0\]"):
            align_graphs(graphs, AlignConfig(), descriptor_groups=[np.zeros(3, np.int64), None])


class TestProcessingOrder:
    def test_the_best_connected_input_comes_first_whatever_the_order_given(self, three):
        import itertools

        from vtslam_cli.core.mapping.align.register import _grouped_pair_match

        def order_of(graphs):
            owner = [g.rows_of(g.descriptor_node) for g in graphs]
            matches = {(j, k): _grouped_pair_match(graphs[j].descriptors, owner[j], graphs[j].num_nodes, None,
                                                   graphs[k].descriptors, owner[k], graphs[k].num_nodes, None)
                       for k in range(len(graphs)) for j in range(k)}
            return [graphs[k].sequence for k in processing_order(graphs, matches, AlignConfig())]

        graphs = _graphs(three)
        orders = {tuple(order_of([graphs[k] for k in perm])) for perm in itertools.permutations(range(3))}
        assert len(orders) == 1
        # c walks only the loop, a and b the whole lattice: a and b share the most keyframes.
        assert next(iter(orders))[-1] == "c"
