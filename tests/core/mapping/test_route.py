import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vtslam_cli.core.mapping.route import nearest_node, shortest_route
from vtslam_cli.errors import NoMatchError, ShapeError

#   10 -- 20 -- 30
#    |           |
#   40 --------- 50      60 (isolated)
IDS = np.array([10, 20, 30, 40, 50, 60])
U = np.array([10, 20, 10, 40, 30])
V = np.array([20, 30, 40, 50, 50])
L = np.array([1.0, 1.0, 1.0, 5.0, 1.0])


def test_shortest_path_and_length() -> None:
    route = shortest_route(IDS, U, V, L, 40, [50])
    assert route.nodes == (40, 10, 20, 30, 50)
    assert route.length_m == pytest.approx(4.0)
    assert route.leg_length_m == (1.0, 1.0, 1.0, 1.0)


def test_nearest_goal_by_path_wins() -> None:
    assert shortest_route(IDS, U, V, L, 10, [50, 20]).nodes == (10, 20)
    assert shortest_route(IDS, U, V, L, 10, [10]).nodes == (10,)


def test_undirected_and_parallel_edges_keep_shortest() -> None:
    route = shortest_route(IDS, np.r_[U, 50], np.r_[V, 40], np.r_[L, 0.5], 40, [50])
    assert route.nodes == (40, 50) and route.length_m == pytest.approx(0.5)


def test_zero_length_edge() -> None:
    route = shortest_route(np.array([1, 2]), np.array([1]), np.array([2]), np.array([0.0]), 1, [2])
    assert route.nodes == (1, 2) and route.length_m == 0.0


def test_unreachable_and_bad_input() -> None:
    with pytest.raises(NoMatchError):
        shortest_route(IDS, U, V, L, 10, [60])
    with pytest.raises(ShapeError):
        shortest_route(IDS, U, V, L, 99, [10])
    with pytest.raises(ShapeError):
        shortest_route(IDS, U, V, -L, 10, [20])
    with pytest.raises(ShapeError):
        shortest_route(IDS, U, V[:2], L, 10, [20])


def test_nearest_node() -> None:
    xy = np.array([[0.0, 0.0], [5.0, 0.0]])
    assert nearest_node(np.array([7, 8]), xy, (4.0, 1.0)) == 8
    with pytest.raises(ShapeError):
        nearest_node(np.array([7, 8]), xy, (1.0,))


@settings(max_examples=30, deadline=None)
@given(st.integers(3, 12), st.integers(0, 10_000))
def test_route_length_is_sum_of_legs_and_no_longer_than_direct_edges(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    ids = np.arange(n) * 3
    # a ring plus random chords: always connected
    u = np.r_[np.arange(n), rng.integers(0, n, n)]
    v = np.r_[(np.arange(n) + 1) % n, rng.integers(0, n, n)]
    length = rng.uniform(0.1, 5.0, len(u))
    start, goal = ids[0], ids[n // 2]
    route = shortest_route(ids, ids[u], ids[v], length, start, [goal])
    assert route.nodes[0] == start and route.nodes[-1] == goal
    assert route.length_m == pytest.approx(sum(route.leg_length_m))
    direct = [w for a, b, w in zip(ids[u], ids[v], length, strict=True) if {a, b} == {start, goal}]
    if direct:
        assert route.length_m <= min(direct) + 1e-9
    back = shortest_route(ids, ids[u], ids[v], length, goal, [start])
    assert back.length_m == pytest.approx(route.length_m)
