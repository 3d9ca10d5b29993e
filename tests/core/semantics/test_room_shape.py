import numpy as np
import pytest

from vtslam_cli.core.semantics.config import LabelConfig, RoomType
from vtslam_cli.core.semantics.presence import presence_from_detections
from vtslam_cli.core.semantics.room_shape import CorridorShape, PlaceShape, corridor_shaped, place_shapes
from vtslam_cli.core.semantics.semantic import build_vocabulary
from vtslam_cli.errors import ShapeError


def _line(length: float, width: float, n: int = 50, angle: float = 0.7) -> np.ndarray:
    t = np.linspace(0, length, n)
    pos = np.c_[t, width * np.sin(np.linspace(0, 12, n)) / 2]
    c, s = np.cos(angle), np.sin(angle)
    return pos @ np.array([[c, s], [-s, c]]) + [3.0, -1.0]


def test_a_long_narrow_hub_is_a_corridor_a_room_is_not() -> None:
    # node 0: 8 m long, 0.6 m wide, linked to 1, 2, 3; node 1: a 3 m x 2.5 m room; 2, 3: leaves
    shapes = place_shapes(np.array([0, 1, 2, 3]), np.array([0, 0, 0, 1]), np.array([1, 2, 3, 1]),
                          [_line(8, 0.6), np.random.default_rng(0).uniform([0, 0], [3, 2.5], (60, 2)),
                           _line(8, 0.6), np.zeros((1, 2))])
    assert shapes[0].neighbours == 3 and shapes[1].neighbours == 1 and shapes[3].length_m == 0.0
    assert 6.5 < shapes[0].length_m < 8.0 and shapes[0].elongation > 5
    assert [corridor_shaped(s) for s in shapes] == [True, False, False, False]  # node 2: long but a dead end
    assert corridor_shaped(shapes[2], CorridorShape(min_neighbours=1))


def test_rotation_does_not_change_the_shape() -> None:
    a = place_shapes(np.array([0]), np.array([], int), np.array([], int), [_line(6, 1, angle=0.0)])[0]
    b = place_shapes(np.array([0]), np.array([], int), np.array([], int), [_line(6, 1, angle=2.1)])[0]
    assert a.length_m == pytest.approx(b.length_m) and a.width_m == pytest.approx(b.width_m)


def test_one_position_list_per_node() -> None:
    with pytest.raises(ShapeError):
        place_shapes(np.array([0, 1]), np.array([0]), np.array([1]), [np.zeros((3, 2))])


def test_corridor_shape_wins_over_a_plant_and_empty_places_stay_unknown() -> None:
    rooms = (RoomType("corridor", objects=("potted plant", "bench", "clock")),
             RoomType("stairs", objects=("potted plant",)), RoomType("office", objects=("chair", "tv")))
    conf = LabelConfig(rooms=rooms, room_prior_share=0.0)
    vocabulary = build_vocabulary(rooms)
    detections = [[[("potted plant", 1.0)]] * 4, [[]] * 4, [[]] * 4]
    plain = presence_from_detections([0, 1, 2], detections, conf, vocabulary)
    assert plain.room_affinity[0].argmax() == 1 and plain.room_affinity[1].sum() == 0  # stairs; unknown
    shaped = presence_from_detections([0, 1, 2], detections, conf, vocabulary, corridor=[True, True, False])
    assert shaped.room_affinity[0].argmax() == 0 and shaped.room_affinity[1].tolist() == [1.0, 0.0, 0.0]
    assert shaped.room_affinity[2].sum() == 0
    assert PlaceShape(4.0, 0.0, 3).elongation == 16.0
