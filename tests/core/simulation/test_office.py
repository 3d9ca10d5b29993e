import numpy as np
import pytest

from vtslam_cli.core.floorplan import FREE, OCCUPIED, UNKNOWN
from vtslam_cli.core.places import parse_place
from vtslam_cli.core.semantics.config import COCO_CLASSES
from vtslam_cli.core.simulation.furnish import ROOM_OBJECTS
from vtslam_cli.core.simulation.office import OFFICE_CATEGORIES, generate_office, place_names_for
from vtslam_cli.errors import ShapeError

SEEDS = [0, 1, 4, 6]


@pytest.fixture(scope="module", params=SEEDS)
def office(request: pytest.FixtureRequest):
    return generate_office(request.param)


def test_room_count_categories_and_names(office) -> None:
    assert 6 <= len(office.rooms) <= 15
    assert 1 <= len(office.corridors) <= 2
    for room in office.rooms:
        assert room.category in OFFICE_CATEGORIES
        instance, category = parse_place(room.place)
        assert instance == room.place and category == room.category
        assert room.outline_id.split("-")[1] == room.category
    places = [r.place for r in office.rooms] + [c.place for c in office.corridors]
    assert len(set(places)) == len(places)
    assert office.place_names == {**{c.outline_id: c.place for c in office.corridors},
                                  **{r.outline_id: r.place for r in office.rooms}}


def test_every_room_has_a_doorway_onto_free_space(office) -> None:
    plan = office.plan
    assert len(plan.doorways) == len(office.rooms)
    for room in office.rooms:
        door = np.array([room.door_m])
        assert plan.in_doorway(door)[0]
        assert plan.cell_values(door)[0] == FREE
        inside = door + 0.5 * np.array(room.inward)
        outside = door - 0.5 * np.array(room.inward)
        assert plan.room_of(inside) == [room.outline_id]
        assert plan.cell_values(np.vstack([inside, outside])).tolist() == [FREE, FREE]


def test_occupancy_has_cold_values_and_closed_walls(office) -> None:
    values = set(np.unique(office.plan.occupancy).tolist())
    assert values == {OCCUPIED, UNKNOWN, FREE}
    # no free cell touches the unknown outside: the building is closed
    free = np.flipud(office.plan.occupancy) == FREE
    unknown = np.flipud(office.plan.occupancy) == UNKNOWN
    touching = (free[1:, :] & unknown[:-1, :]) | (free[:-1, :] & unknown[1:, :])
    touching |= (free[:, 1:] & unknown[:, :-1]).any() | (free[:, :-1] & unknown[:, 1:]).any()
    assert not touching.any()


def test_room_outlines_do_not_overlap(office) -> None:
    rects = [r.rect_m for r in office.rooms] + [c.rect_m for c in office.corridors]
    for i, a in enumerate(rects):
        for b in rects[i + 1:]:
            overlap_x = min(a[2], b[2]) - max(a[0], b[0])
            overlap_y = min(a[3], b[3]) - max(a[1], b[1])
            assert overlap_x <= 1e-9 or overlap_y <= 1e-9


def test_objects_are_coco_and_stand_in_their_room(office) -> None:
    assert set().union(*ROOM_OBJECTS.values()) <= set(COCO_CLASSES)  # names the detectors report
    rects = {r.place: r.rect_m for r in office.rooms} | {c.place: c.rect_m for c in office.corridors}
    categories = {r.place: r.category for r in office.rooms} | {c.place: "CR" for c in office.corridors}
    assert office.objects
    for obj in office.objects:
        x0, y0, x1, y1 = rects[obj.room]
        assert x0 - 0.01 <= obj.x_m <= x1 + 0.01 and y0 - 0.01 <= obj.y_m <= y1 + 0.01
        assert obj.category in ROOM_OBJECTS[categories[obj.room]]
        assert obj.z1_m > obj.z0_m >= 0


def test_layers_match_the_grid(office) -> None:
    shape = office.plan.occupancy.shape
    assert office.material.shape == office.top_m.shape == office.lintel.shape == shape
    solid = np.flipud(office.plan.occupancy) == OCCUPIED
    assert np.array_equal(solid, office.material != 0)
    assert office.lintel.any()


def test_same_seed_same_office_other_seed_other() -> None:
    a, b, c = generate_office(5), generate_office(5), generate_office(6)
    assert np.array_equal(a.plan.occupancy, b.plan.occupancy) and a.objects == b.objects
    assert a.plan.occupancy.shape != c.plan.occupancy.shape or not np.array_equal(a.plan.occupancy,
                                                                                 c.plan.occupancy)


def test_bounds_are_respected() -> None:
    office = generate_office(2, rooms_min=7, rooms_max=7, corridors_max=1)
    assert len(office.rooms) == 7 and len(office.corridors) == 1


@pytest.mark.parametrize("kwargs", [{"rooms_min": 5, "rooms_max": 4}, {"corridors_max": 3},
                                    {"resolution_m": 0.5}])
def test_rejects_bad_arguments(kwargs: dict) -> None:
    with pytest.raises(ShapeError, match="got"):
        generate_office(0, **kwargs)


def test_place_names_number_repeated_categories() -> None:
    names = place_names_for([("1-CR-1", "CR"), ("1-1PO-1", "1PO"), ("1-1PO-2", "1PO"), ("1-KT-1", "KT")])
    assert names == {"1-CR-1": "CR-A", "1-1PO-1": "1PO1-A", "1-1PO-2": "1PO2-A", "1-KT-1": "KT-A"}
    assert [parse_place(n)[1] for n in names.values()] == ["CR", "1PO", "1PO", "KT"]
