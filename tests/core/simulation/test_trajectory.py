import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vtslam_cli.core.geometry import compose, wrap_angle
from vtslam_cli.core.simulation.office import generate_office
from vtslam_cli.core.simulation.scene import scene_from_office
from vtslam_cli.core.simulation.trajectory import (
    Motion,
    generate_route,
    revisits,
    to_trajectory_frame,
    trajectory_to_map,
    visits,
)
from vtslam_cli.errors import ShapeError


@pytest.fixture(scope="module", params=[0, 1, 3])
def office_route(request: pytest.FixtureRequest):
    office = generate_office(request.param)
    return office, generate_route(office, seed=request.param)


def test_route_stays_in_free_space(office_route) -> None:
    office, route = office_route
    scene = scene_from_office(office, style_seed=0)
    xy = route.pose_map[:, :2]
    assert scene.is_free(xy).all()
    # consecutive frames never step through a wall
    assert not office.plan.segment_hits_wall(xy[:-1:7], xy[1::7]).any()


def test_route_visits_every_room_and_comes_back(office_route) -> None:
    office, route = office_route
    seen = {r for r in office.plan.room_of(route.pose_map[:, :2]) if r is not None}
    assert seen == {r.outline_id for r in office.rooms} | {c.outline_id for c in office.corridors}
    rooms = [r for r in office.plan.room_of(route.pose_map[:, :2]) if r is not None]
    visit_count = len({(v, r) for v, r in zip(visits(rooms), rooms, strict=True)})
    assert visit_count >= 2 * len(office.rooms) + 3  # in and out of every room, plus revisits
    assert np.linalg.norm(route.pose_map[-1, :2] - route.pose_map[0, :2]) < 0.5


def test_cold_like_motion(office_route) -> None:
    _, route = office_route
    dt = np.diff(route.timestamp_s)
    assert np.allclose(dt, 0.2)
    step = np.linalg.norm(np.diff(route.pose_map[:, :2], axis=0), axis=1)
    turn = np.abs(wrap_angle(np.diff(route.pose_map[:, 2])))
    assert step.max() <= 0.3 * 1.1 * 0.2 + 1e-9
    assert 0.2 < step[step > 1e-6].mean() / 0.2 / 0.3 < 1.1
    # turns on the spot: frames that turn much hardly move
    turning = turn > 0.05
    assert turning.any() and np.median(step[turning]) < 0.02


def test_frames_cut_or_extend_the_route() -> None:
    office = generate_office(2)
    full = generate_route(office, seed=2)
    short = generate_route(office, seed=2, frames=100)
    long = generate_route(office, seed=2, frames=len(full) + 500)
    assert len(short) == 100 and np.array_equal(short.pose_map, full.pose_map[:100])
    assert len(long) == len(full) + 500
    scene = scene_from_office(office, style_seed=0)
    assert scene.is_free(long.pose_map[:, :2]).all()


def test_variants_and_seeds_give_other_routes() -> None:
    office = generate_office(2)
    a = generate_route(office, seed=2)
    b = generate_route(office, seed=2, variant=1)
    assert np.array_equal(a.pose_map, generate_route(office, seed=2).pose_map)
    assert np.linalg.norm(a.pose_map[0, :2] - b.pose_map[0, :2]) > 5.0  # odd variants start at the far end


def test_motion_is_checked() -> None:
    with pytest.raises(ShapeError, match="speed_m_s"):
        Motion(speed_m_s=0.0)
    with pytest.raises(ShapeError, match="frames"):
        generate_route(generate_office(0), seed=0, frames=-1)


@settings(max_examples=50, deadline=None)
@given(st.floats(-20, 20), st.floats(-20, 20), st.floats(-math.pi, math.pi),
       st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-3, 3)), min_size=1, max_size=5))
def test_trajectory_frame_inverts_traj_to_map(x: float, y: float, theta: float, rel: list) -> None:
    start = np.array([x, y, theta])
    transform = trajectory_to_map(start)
    local = np.array(rel)
    pose_map = compose(np.broadcast_to(start, local.shape), local)
    np.testing.assert_allclose(to_trajectory_frame(pose_map, transform)[:, :2], local[:, :2], atol=1e-9)
    np.testing.assert_allclose(to_trajectory_frame(start[None, :], transform), [[0.0, 0.0, 0.0]], atol=1e-12)


class TestRevisits:
    def test_out_and_back(self) -> None:
        # along x to 5 m and back, one room: the way back revisits the way out
        x = np.concatenate([np.linspace(0, 5, 51), np.linspace(5, 0, 51)[1:]])
        xy = np.column_stack([x, np.zeros_like(x)])
        lists = revisits(xy, ["CR-A"] * len(x), radius_m=0.5, min_path_m=3.0)
        assert lists[10].size == 0 and lists[60].size == 0  # frame 60 is 1 m of path after the turn
        last = lists[-1]  # back at the origin, 10 m of path later
        assert last.size and last.max() < 20 and np.all(np.abs(x[last]) <= 0.5 + 1e-9)

    def test_other_rooms_and_unknown_rooms_are_not_revisits(self) -> None:
        xy = np.zeros((6, 2))
        xy[:, 0] = [0, 2, 4, 4, 2, 0]
        rooms = ["A", "A", "A", None, "B", "B"]
        lists = revisits(xy, rooms, radius_m=0.5, min_path_m=1.0)
        assert all(r.size == 0 for r in lists)

    def test_chunks_agree_with_the_whole(self) -> None:
        rng = np.random.default_rng(0)
        xy = np.cumsum(rng.normal(0, 0.3, (300, 2)), axis=0)
        rooms = ["A" if i % 50 < 30 else "B" for i in range(300)]
        whole = revisits(xy, rooms)
        parts = revisits(xy, rooms, start=0, stop=120) + revisits(xy, rooms, start=120)
        assert all(np.array_equal(a, b) for a, b in zip(whole, parts, strict=True))
        for i, r in enumerate(whole):
            assert np.all(r < i)
            assert all(rooms[j] == rooms[i] for j in r)
            assert np.all(np.linalg.norm(xy[r] - xy[i], axis=1) <= 1.5)

    def test_matches_brute_force(self) -> None:
        rng = np.random.default_rng(1)
        xy = np.cumsum(rng.normal(0, 0.3, (400, 2)), axis=0)
        xy[100] = xy[99]  # a frame that did not move
        rooms = [None if i % 97 == 0 else "A" if i % 70 < 40 else "B" for i in range(400)]
        path = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
        got = revisits(xy, rooms)
        for i in range(400):
            expected = [j for j in range(i) if rooms[i] is not None and rooms[j] == rooms[i]
                        and np.linalg.norm(xy[j] - xy[i]) <= 1.5 and path[i] - path[j] >= 3.0]
            assert got[i].tolist() == expected

    def test_rejects_mismatched_input(self) -> None:
        with pytest.raises(ShapeError):
            revisits(np.zeros((3, 2)), ["A", "A"])


def test_visits_count_entries() -> None:
    assert visits(["A", "A", None, "A", "B", "B", "A"]).tolist() == [0, 0, -1, 1, 2, 2, 3]
