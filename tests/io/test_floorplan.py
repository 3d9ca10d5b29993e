from pathlib import Path

import numpy as np
import pytest

from tests.support.shared_data import COLD_PART_A_WITH_FLOORPLAN
from vtslam_cli.core.floorplan import FREE, OCCUPIED, Floorplan, Room, points_in_polygon
from vtslam_cli.io.datasets import read_dataset
from vtslam_cli.io.floorplan import read_floorplan, write_floorplan


def test_points_in_polygon_square() -> None:
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    inside = points_in_polygon(np.array([[1, 1], [3, 1], [-0.1, 1], [1.9, 1.9]]), square)
    assert inside.tolist() == [True, False, False, True]


def _plan() -> Floorplan:
    grid = np.full((100, 200), FREE, np.uint8)
    grid[:, 100] = OCCUPIED
    rooms = (
        Room("1-KT-1", "KT", np.array([[0, 0], [1.99, 0], [1.99, 2], [0, 2]], float)),
        Room("1-DW-1", "DW", np.array([[1.8, 0.8], [2.2, 0.8], [2.2, 1.2], [1.8, 1.2]], float)),
    )
    return Floorplan(grid, 0.02, (0.0, 0.0), rooms, (0.1, 0.5, -0.5))


def test_round_trip(tmp_path: Path) -> None:
    plan = _plan()
    back = read_floorplan(write_floorplan(tmp_path / "fp", plan))
    assert np.array_equal(back.occupancy, plan.occupancy)
    assert back.resolution_m == plan.resolution_m and back.origin_m == plan.origin_m
    by_id = {r.room_id: r for r in back.rooms}
    assert set(by_id) == {"1-KT-1", "1-DW-1"} and by_id["1-DW-1"].is_doorway
    assert np.allclose(by_id["1-KT-1"].polygon_m, plan.rooms[0].polygon_m)
    assert back.traj_to_map == plan.traj_to_map


def test_queries() -> None:
    plan = _plan()
    assert plan.room_of(np.array([[1.0, 1.0], [3.0, 1.0]])) == ["1-KT-1", None]
    assert plan.in_doorway(np.array([[2.0, 1.0], [1.0, 1.0]])).tolist() == [True, False]
    hits = plan.segment_hits_wall(np.array([[1.0, 1.0], [0.5, 0.5]]), np.array([[3.0, 1.0], [1.5, 1.5]]))
    assert hits.tolist() == [True, False]
    assert plan.cell_values(np.array([[2.01, 1.0], [50.0, 50.0]])).tolist() == [OCCUPIED, 205]


@pytest.mark.parametrize("sequence", COLD_PART_A_WITH_FLOORPLAN)
def test_real_trajectories_lie_inside_rooms(cold_dir: Path, sequence: str) -> None:
    plan = read_floorplan(cold_dir / sequence / "floorplan")
    frames = read_dataset(cold_dir / sequence)
    xy = plan.to_map(frames.pose_gt[:, :2])
    rooms = plan.room_of(xy)
    inside = np.mean([r is not None for r in rooms])
    assert inside > 0.97
