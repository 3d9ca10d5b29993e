import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vtslam_cli.core.semantics.config import COCO_CLASSES, LabelConfig, QueryConfig, QueryMethod, RoomType
from vtslam_cli.core.semantics.presence import (
    NodeObjects,
    aggregate_node,
    frame_room_affinity,
    node_frames,
    node_presence,
    presence_from_detections,
    prominence_weights,
    room_affinity,
)
from vtslam_cli.core.semantics.semantic import build_vocabulary, describe, rank_nodes, score_queries
from vtslam_cli.errors import ConfigError, ShapeError

ROOMS = (
    RoomType("corridor", ("hallway",), ("potted plant", "bench")),
    RoomType("kitchen", (), ("refrigerator", "microwave", "sink")),
    RoomType("toilet", ("bathroom",), ("toilet", "sink")),
)


class TestAggregateNode:
    def test_counts_confidence_keyframes_and_order(self) -> None:
        dets = [[("sink", 0.9), ("cup", 0.6), ("sink", 0.7)], [("sink", 0.8)], [("toilet", 0.95), ("cup", 0.4)]]
        out = aggregate_node(7, dets, min_confidence=0.5)
        assert out.objects == ("sink", "toilet", "cup")  # seen in 2 keyframes first, then by confidence
        assert out.counts == (3, 1, 1)
        assert out.best_confidence == (0.9, 0.95, 0.6)
        assert out.keyframes_seen == (2, 1, 1)
        assert out.num_keyframes == 3 and out.node == 7
        assert out.best_keyframe == 0  # sink + cup

    def test_min_keyframes_drops_one_off_detections(self) -> None:
        out = aggregate_node(0, [[("sink", 0.9)], [("sink", 0.9), ("dog", 0.9)]], min_keyframes=2)
        assert out.objects == ("sink",)

    def test_empty_node(self) -> None:
        out = aggregate_node(0, [[], []])
        assert out.objects == () and out.best_keyframe == -1 and out.num_keyframes == 2

    @settings(max_examples=40, deadline=None)
    @given(st.lists(st.lists(st.tuples(st.sampled_from(COCO_CLASSES[:8]), st.floats(0, 1)), max_size=5),
                    min_size=1, max_size=6), st.randoms())
    def test_order_of_keyframes_and_detections_does_not_matter(self, dets: list, rnd) -> None:
        shuffled = [list(d) for d in dets]
        rnd.shuffle(shuffled)
        for d in shuffled:
            rnd.shuffle(d)
        a, b = aggregate_node(1, dets), aggregate_node(1, shuffled)
        assert dataclasses.replace(a, best_keyframe=0) == dataclasses.replace(b, best_keyframe=0)


class TestRoomAffinity:
    def test_best_room_is_one(self) -> None:
        aff = room_affinity({"refrigerator": 1.0, "sink": 1.0}, ROOMS, "corridor")
        assert aff[1] == 1.0 and 0 < aff[2] < 1 and aff[0] == 0

    def test_nothing_known_is_the_empty_room(self) -> None:
        np.testing.assert_array_equal(room_affinity({"dog": 1.0}, ROOMS, "corridor"), [1.0, 0.0, 0.0])
        np.testing.assert_array_equal(room_affinity({}, ROOMS, ""), [0.0, 0.0, 0.0])

    def test_sharpness_lowers_look_alikes(self) -> None:
        soft = room_affinity({"sink": 1.0, "toilet": 1.0}, ROOMS, "", 1.0)
        sharp = room_affinity({"sink": 1.0, "toilet": 1.0}, ROOMS, "", 3.0)
        assert sharp[2] == soft[2] == 1.0 and sharp[1] < soft[1]

    def test_required_object_gates_the_room(self) -> None:
        """A node with chairs and a laptop is an office, not a meeting room without its table."""
        rooms = (RoomType("office", (), ("chair", "laptop", "tv", "keyboard", "mouse", "book")),
                 RoomType("meeting room", (), ("chair", "dining table", "tv", "laptop"), ("dining table",)))
        seen = {"chair": 1.0, "laptop": 1.0}
        assert room_affinity(seen, (*rooms[:1], dataclasses.replace(rooms[1], requires=())))[1] == 1.0
        np.testing.assert_array_equal(room_affinity(seen, rooms), [1.0, 0.0])
        assert room_affinity({**seen, "dining table": 0.2}, rooms)[1] == 1.0
        np.testing.assert_array_equal(room_affinity({"dining table": 0.0}, rooms[1:], "meeting room"), [1.0])

    @settings(max_examples=40, deadline=None)
    @given(st.dictionaries(st.sampled_from(COCO_CLASSES), st.floats(0.01, 1.0), max_size=6))
    def test_range(self, weights: dict) -> None:
        aff = room_affinity(weights, ROOMS, "corridor")
        assert np.all((aff >= 0) & (aff <= 1)) and aff.max() == 1.0


class TestFrameRoomAffinity:
    def test_a_corridor_glimpsing_a_toilet_stays_a_corridor(self) -> None:
        """The node-level fit calls it a toilet as much as a corridor; three frames in four say corridor."""
        frames = [[("potted plant", 1.0)], [("bench", 0.9)], [("bench", 1.0), ("potted plant", 0.8)],
                  [("toilet", 1.0), ("sink", 0.7)]]
        aff = frame_room_affinity(frames, ROOMS, "corridor")
        assert aff[0] == pytest.approx(0.75) and aff[2] == pytest.approx(0.25) and aff[0] > aff[2]
        node = room_affinity({"potted plant": 1, "bench": 1, "toilet": 1, "sink": 1}, ROOMS, "corridor")
        assert node[2] == node[0] == 1.0

    def test_empty_and_filtered_frames(self) -> None:
        frames = [[], [("refrigerator", 0.2)], [("dog", 1.0)]]
        np.testing.assert_array_equal(frame_room_affinity(frames, ROOMS, "corridor", min_confidence=0.5), [1, 0, 0])
        assert frame_room_affinity(frames, ROOMS, "corridor")[1] == 1.0
        np.testing.assert_array_equal(frame_room_affinity(frames, ROOMS, "corridor", classes={"dog"}), [1, 0, 0])

    def test_completeness_weighs_partial_frames_less(self) -> None:
        """A lone clock fits corridor and printer area alike, and either only by a third of its objects."""
        rooms = (RoomType("corridor", (), ("potted plant", "bench", "clock")),
                 RoomType("printer area", (), ("book", "clock", "potted plant")))
        lone = [[("clock", 1.0)]]
        full = [[("book", 1.0), ("clock", 1.0), ("potted plant", 1.0)]]
        np.testing.assert_allclose(frame_room_affinity(lone, rooms), [1.0, 1.0])
        np.testing.assert_allclose(frame_room_affinity(full, rooms), [0.5, 1.0])
        np.testing.assert_allclose(frame_room_affinity(lone, rooms, completeness=0.5), [3 ** -0.5] * 2)
        np.testing.assert_allclose(frame_room_affinity(full, rooms, completeness=0.5), [0.5 ** 1.5, 1.0])

    def test_required_object_counts_for_the_node_not_each_frame(self) -> None:
        rooms = (RoomType("office", (), ("chair", "laptop", "tv", "keyboard", "mouse", "book")),
                 RoomType("meeting room", (), ("chair", "dining table", "tv", "laptop"), ("dining table",)))
        meeting = [[("chair", 1.0), ("laptop", 1.0)], [("dining table", 1.0), ("chair", 1.0)]]
        assert frame_room_affinity(meeting, rooms)[1] == 1.0
        assert frame_room_affinity(meeting[:1], rooms)[1] == 0.0

    def test_prior_frames_favour_the_better_seen_room(self) -> None:
        """Two nodes that show a toilet in every labelled frame: the one with more frames is more a toilet."""
        glimpse, visit = [[("toilet", 1.0)]] * 2, [[("toilet", 1.0)]] * 20
        assert frame_room_affinity(glimpse, ROOMS, "corridor")[2] == frame_room_affinity(visit, ROOMS, "corridor")[2]
        short = frame_room_affinity(glimpse, ROOMS, "corridor", prior_frames=3)
        long = frame_room_affinity(visit, ROOMS, "corridor", prior_frames=3)
        assert short[2] == pytest.approx(2 / 5) and long[2] == pytest.approx(20 / 23)
        assert np.argmax(short) == np.argmax(long) == 2  # the room type a node is labelled with does not change
        # nothing seen: corridor, the more surely the more frames saw nothing
        np.testing.assert_allclose(frame_room_affinity([[]], ROOMS, "corridor", prior_frames=3), [0.25, 0, 0])
        assert frame_room_affinity([[]] * 30, ROOMS, "corridor", prior_frames=3)[0] == pytest.approx(30 / 33)
        assert frame_room_affinity([[]], ROOMS, "corridor")[0] == 1.0
        with pytest.raises(ShapeError):
            frame_room_affinity(visit, ROOMS, "corridor", prior_frames=-1)

    @settings(max_examples=30, deadline=None)
    @given(st.lists(st.lists(st.tuples(st.sampled_from(COCO_CLASSES[55:]), st.floats(0.0, 1.0)), max_size=4),
                    max_size=6))
    def test_range_and_order_free(self, frames: list) -> None:
        aff = frame_room_affinity(frames, ROOMS, "corridor")
        assert aff.shape == (3,) and np.all((aff >= 0) & (aff <= 1)) and aff.max() > 0
        np.testing.assert_allclose(frame_room_affinity(frames[::-1], ROOMS, "corridor"), aff)


    def test_evidence_exponent_counts_faint_frames_less(self) -> None:
        frames = [[("toilet", 1.0)], [("toilet", 0.25)]]
        assert frame_room_affinity(frames, ROOMS, "corridor")[2] == 1.0
        assert frame_room_affinity(frames, ROOMS, "corridor", evidence_exponent=0.5)[2] == pytest.approx(0.75)


class TestProminenceWeights:
    def test_the_map_closest_views_are_full_the_far_ones_less(self) -> None:
        detections = [[[("toilet", 1.0)], [("toilet", 0.8), ("sink", 0.9)]], [[("toilet", 1.0)]]]
        areas = [[[0.04], [0.01, 0.003]], [[0.04]]]
        out = prominence_weights(detections, areas, quantile=1.0, exponent=0.5)
        assert out[0][0] == [("toilet", 1.0)] and out[1][0] == [("toilet", 1.0)]
        (toilet, w_toilet), (sink, w_sink) = out[0][1]
        assert toilet == "toilet" and w_toilet == pytest.approx(0.8 * 0.5) and (sink, w_sink) == ("sink", 0.9)

    def test_unknown_areas_and_weak_detections(self) -> None:
        detections = [[[("toilet", 0.9), ("sink", 0.3)]]]
        out = prominence_weights(detections, [[[float("nan"), 0.1]]], min_confidence=0.5)
        assert out == [[[("toilet", 0.9)]]]
        with pytest.raises(ShapeError):
            prominence_weights(detections, [[[0.1]]])
        with pytest.raises(ShapeError):
            prominence_weights(detections, [])

    @settings(max_examples=40, deadline=None)
    @given(st.lists(st.tuples(st.sampled_from(("toilet", "sink", "chair")), st.floats(0.0, 1.0),
                              st.floats(1e-4, 1.0)), min_size=1, max_size=12),
           st.floats(0.0, 1.0), st.floats(0.1, 10.0))
    def test_bounded_and_free_of_the_image_scale(self, seen: list, quantile: float, scale: float) -> None:
        """Weights lie in [floor^exp × confidence, confidence]; scaling every area alike changes nothing."""
        detections = [[[(name, conf)] for name, conf, _ in seen]]
        areas = [[[area] for _, _, area in seen]]
        out = prominence_weights(detections, areas, quantile=quantile, exponent=0.5)
        scaled = prominence_weights(detections, [[[a * scale / 10.0] for [a] in areas[0]]], quantile=quantile,
                                    exponent=0.5)
        for (name, conf, _), [(got, w)], [(_, w_scaled)] in zip(seen, out[0], scaled[0], strict=True):
            assert got == name and 0.1 * conf - 1e-12 <= w <= conf + 1e-12
            assert w_scaled == pytest.approx(w, rel=1e-9, abs=1e-12)


class TestNodeFrames:
    def test_segments_with_stride_and_keyframes(self) -> None:
        assert node_frames((5, 7), [(0, 6)], 3) == (0, 3, 5, 6, 7)
        assert node_frames((12,), [(10, 13), (0, 1)], 1) == (0, 1, 10, 11, 12, 13)
        assert node_frames((4, 2), [], 2) == (2, 4)

    @settings(max_examples=40, deadline=None)
    @given(st.lists(st.tuples(st.integers(0, 50), st.integers(0, 20)), max_size=4),
           st.lists(st.integers(0, 80), max_size=5), st.integers(1, 6))
    def test_covers_keyframes_and_segment_starts(self, ranges: list, keyframes: list, stride: int) -> None:
        ranges = [(start, start + length) for start, length in ranges]
        frames = node_frames(keyframes, ranges, stride)
        assert list(frames) == sorted(set(frames)) and set(keyframes) <= set(frames)
        inside = set(keyframes) | {f for a, b in ranges for f in range(a, b + 1)}
        assert {a for a, _ in ranges} <= set(frames) <= inside
        assert set(node_frames(keyframes, ranges, 1)) == inside

    @pytest.mark.parametrize("ranges, stride", [([(3, 2)], 1), ([(-1, 2)], 1), ([(0, 2)], 0)])
    def test_bad_input(self, ranges: list, stride: int) -> None:
        with pytest.raises(ShapeError):
            node_frames((), ranges, stride)


class TestDescribe:
    def test_sentences(self) -> None:
        assert describe(["refrigerator", "oven", "sink"], "kitchen") == \
            "a kitchen with a refrigerator, an oven and a sink"
        assert describe(["cup"], None) == "a place with a cup"
        assert describe([], "office") == "an office"
        assert describe([], None) == "a place where nothing was recognised"
        assert describe(["a", "b", "c"], None, max_objects=2) == "a place with an a and a b"


class TestVocabularyAndPresence:
    def test_phrases_contiguous_per_concept(self) -> None:
        vocab = build_vocabulary(ROOMS)
        assert vocab.keys[:3] == ("room:corridor", "room:kitchen", "room:toilet")
        assert len(vocab.keys) == 3 + len(COCO_CLASSES)
        assert np.all(np.diff(vocab.phrase_concept) >= 0)
        assert vocab.phrases[:3] == ("the corridor", "the hallway", "the kitchen")
        assert "an apple" in vocab.phrases

    def test_presence(self) -> None:
        vocab = build_vocabulary(ROOMS)
        node = aggregate_node(0, [[("sink", 0.8), ("toilet", 0.9)]])
        presence = node_presence([node], vocab, "corridor")
        assert presence.shape == (1, len(vocab.keys))
        assert presence[0, 2] == 1.0  # toilet room
        assert presence[0, vocab.keys.index("object:sink")] == pytest.approx(0.8)


def _one_hot_world() -> tuple:
    """Embeddings where every concept phrase is an axis, so that queries can be built exactly."""
    vocab = build_vocabulary(ROOMS, classes=("sink", "toilet", "refrigerator"))
    dim = len(vocab.phrases) + 2
    phrase = np.eye(dim)[: len(vocab.phrases)]
    background = np.eye(dim)[len(vocab.phrases):]
    nodes = [aggregate_node(0, [[("refrigerator", 1.0), ("sink", 1.0)]]),
             aggregate_node(1, [[("toilet", 1.0), ("sink", 1.0)]]),
             aggregate_node(2, [[]])]
    presence = node_presence(nodes, vocab, "corridor")
    sentences = np.eye(dim)[:3]
    return vocab, phrase, background, presence, sentences, dim


class TestScoreQueries:
    def test_query_for_a_room_finds_it_and_background_rejects(self) -> None:
        vocab, phrase, background, presence, sentences, _dim = _one_hot_world()
        kitchen = phrase[vocab.phrases.index("the kitchen")]
        elsewhere = background[0]
        scores = score_queries(np.stack([kitchen, elsewhere]), phrase, vocab, background, presence, sentences)
        assert np.argmax(scores.scores[0]) == 0 and scores.best[0] > 0.9
        assert scores.best[1] < 0.1 and scores.background_probability[1] > 0.9
        assert np.all((scores.scores >= 0) & (scores.scores <= 1 + 1e-9))

    def test_inputs_are_not_mutated(self) -> None:
        vocab, phrase, background, presence, sentences, _ = _one_hot_world()
        q = phrase[:2].copy()
        copies = [a.copy() for a in (q, phrase, background, presence, sentences)]
        score_queries(q, phrase, vocab, background, presence, sentences)
        for a, b in zip((q, phrase, background, presence, sentences), copies, strict=True):
            np.testing.assert_array_equal(a, b)

    def test_sentence_method_is_the_cosine(self) -> None:
        vocab, phrase, background, presence, sentences, _ = _one_hot_world()
        q = sentences[1:2]
        out = score_queries(q, phrase, vocab, background, presence, sentences, method=QueryMethod.SENTENCE)
        np.testing.assert_allclose(out.scores, [[0.0, 1.0, 0.0]])

    @pytest.mark.parametrize("case", ["dim", "phrases", "presence", "temperature"])
    def test_bad_shapes(self, case: str) -> None:
        vocab, phrase, background, presence, sentences, dim = _one_hot_world()
        q = phrase[:1]
        kwargs = {}
        if case == "dim":
            q = np.ones((1, dim + 1))
        elif case == "phrases":
            phrase = phrase[:-1]
        elif case == "presence":
            presence = presence[:, :-1]
        else:
            kwargs = {"temperature": 0.0}
        with pytest.raises(ShapeError):
            score_queries(q, phrase, vocab, background, presence, sentences, **kwargs)


def test_rank_nodes_ties() -> None:
    order = rank_nodes(np.array([0.5, 0.9, 0.9, 0.1]), np.array([0.0, 0.1, 0.3, 0.0]), np.array([4, 3, 2, 1]))
    np.testing.assert_array_equal(order, [2, 1, 0, 3])
    order = rank_nodes(np.array([0.9, 0.9]), np.array([0.0, 0.0]), np.array([8, 5]), top_k=1)
    np.testing.assert_array_equal(order, [1])


class TestConfigs:
    def test_rooms_from_mappings(self) -> None:
        conf = LabelConfig(rooms=[{"name": "kitchen", "also": ["kitchenette"], "objects": ["sink"]}],
                           empty_room="kitchen")
        assert conf.rooms[0] == RoomType("kitchen", ("kitchenette",), ("sink",))
        assert LabelConfig(**{f.name: getattr(conf, f.name) for f in dataclasses.fields(conf)}) == conf

    @pytest.mark.parametrize("kwargs", [
        {"rooms": [{"name": "x", "objects": ["unicorn"]}], "empty_room": "x"},
        {"rooms": [{"name": "x", "colour": "red"}], "empty_room": "x"},
        {"rooms": ["kitchen"], "empty_room": ""},
        {"rooms": [{"name": "x"}], "empty_room": "corridor"},
        {"min_confidence": 1.5, "rooms": ()},
        {"object_names": [{"object": "unicorn", "names": ["u"]}], "rooms": ()},
        {"rooms": [{"name": "x", "objects": ["chair"], "requires": ["dining table"]}], "empty_room": "x"},
        {"frames": "panorama", "rooms": ()},
        {"frame_stride": 0, "rooms": ()},
        {"room_completeness": -1.0, "rooms": ()},
        {"room_prior_share": -1.0, "rooms": ()},
        {"object_share": 1.5, "rooms": ()},
        {"prominence_quantile": 1.5, "rooms": ()},
        {"prominence_exponent": -0.5, "rooms": ()},
        {"room_evidence_exponent": -1.0, "rooms": ()},
    ])
    def test_bad_label_config(self, kwargs: dict) -> None:
        with pytest.raises(ConfigError):
            LabelConfig(**kwargs)

    def test_bad_query_config(self) -> None:
        with pytest.raises(ConfigError):
            QueryConfig(temperature=0)
        with pytest.raises(ConfigError):
            QueryConfig(top_k=0)
        with pytest.raises(ConfigError, match="temperature"):
            QueryConfig(temperature=float("inf"))
        with pytest.raises(ConfigError, match="route_margin"):
            QueryConfig(route_margin=-0.1)


def test_presence_from_detections_is_the_label_stage_presence() -> None:
    conf = LabelConfig(rooms=ROOMS, empty_room="corridor", object_share=0.5, room_completeness=0.0,
                       room_prior_share=0.25, consistency_presence=False)  # median 4 frames per node: one prior
    vocabulary = build_vocabulary(ROOMS)
    detections = [[[("toilet", 1.0)], [("sink", 0.8)], [], []], [[("bench", 1.0)]] * 3 + [[("toilet", 0.9)]]]
    nodes = presence_from_detections([7, 9], detections, conf, vocabulary)
    assert [n.node for n in nodes.objects] == [7, 9] and nodes.presence.shape == (2, len(vocabulary.keys))
    toilet = vocabulary.keys.index("object:toilet")
    assert nodes.presence[0, toilet] == pytest.approx(0.5) and nodes.presence[1, toilet] == pytest.approx(0.45)
    assert nodes.support[1, toilet] == pytest.approx(0.225)
    np.testing.assert_allclose(nodes.presence[:, :3], nodes.room_affinity)
    assert nodes.room_affinity[1, 0] == pytest.approx(3 / 5)  # three corridor frames of four, one prior frame
    with pytest.raises(ShapeError):
        presence_from_detections([1], detections, conf, vocabulary)
    consistent = presence_from_detections([7, 9], detections, dataclasses.replace(conf, consistency_presence=True),
                                          vocabulary)
    assert consistent.presence[1, toilet] == pytest.approx(0.5) and consistent.support[1, toilet] == pytest.approx(0.25)
    assert consistent.objects == nodes.objects  # the labels keep the detector's confidences


def test_areas_tell_the_toilet_from_the_doorway_that_looks_at_it() -> None:
    """Both nodes show the toilet in (nearly) every frame; only inside does it show large."""
    conf = LabelConfig(rooms=ROOMS, empty_room="corridor", room_prior_share=0.0, prominence_quantile=0.9)
    vocabulary = build_vocabulary(ROOMS)
    doorway, inside = [[("toilet", 1.0)]] * 20, [[("toilet", 1.0)]] * 15 + [[]] * 3
    areas = [[[0.01]] * 20, [[0.04]] * 15 + [[]] * 3]
    toilet = vocabulary.keys.index("room:toilet")
    plain = presence_from_detections([0, 1], [doorway, inside], conf, vocabulary)
    assert plain.presence[0, toilet] >= plain.presence[1, toilet]
    sized = presence_from_detections([0, 1], [doorway, inside], conf, vocabulary, areas)
    assert sized.presence[1, toilet] > sized.presence[0, toilet]
    assert sized.objects == plain.objects  # what the labels list keeps the detector's confidences
    off = presence_from_detections([0, 1], [doorway, inside], dataclasses.replace(conf, prominence_exponent=0.0),
                                   vocabulary, areas)
    np.testing.assert_array_equal(off.presence, plain.presence)


def test_node_objects_weights() -> None:
    node = NodeObjects(0, ("sink",), (2,), (0.7,), (2,), 3, 0)
    assert node.weights() == {"sink": 0.7}


def test_support_breaks_ties_towards_frequent_sightings() -> None:
    vocab = build_vocabulary(ROOMS, classes=("potted plant",))
    glimpse = aggregate_node(0, [[("potted plant", 1.0)], [], [], []])
    room = aggregate_node(1, [[("potted plant", 1.0)]] * 4)
    presence = node_presence([glimpse, room], vocab, "corridor")
    support = node_presence([glimpse, room], vocab, "corridor", by_frequency=True)
    np.testing.assert_array_equal(presence[0], presence[1])
    assert support[1, -1] == 1.0 and support[0, -1] == 0.25
    order = rank_nodes(np.array([0.7, 0.7]), support[:, -1], np.array([0, 1]), second=np.array([0.9, 0.1]))
    np.testing.assert_array_equal(order, [1, 0])
