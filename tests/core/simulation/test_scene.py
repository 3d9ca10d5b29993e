from pathlib import Path

import numpy as np
import pytest

from tests.support.shared_data import COLD_PART_A_WITH_FLOORPLAN
from vtslam_cli.core.floorplan import FREE, OCCUPIED, UNKNOWN, Floorplan, Room
from vtslam_cli.core.places import normalise_category, parse_place
from vtslam_cli.core.simulation.office import ROOM_OBJECTS
from vtslam_cli.core.simulation.render import Material
from vtslam_cli.core.simulation.scene import room_grid, scene_from_floorplan
from vtslam_cli.core.simulation.simulation import majority_places
from vtslam_cli.errors import ShapeError
from vtslam_cli.io.datasets import read_dataset
from vtslam_cli.io.floorplan import read_floorplan


def rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def leaky_plan() -> Floorplan:
    """Two rooms side by side with no wall between them in the laser map (a leak), one doorway box."""
    res = 0.02
    grid = np.full((400, 400), UNKNOWN, np.uint8)  # 8 m × 8 m, origin (-1, -1)
    inner = slice(50, 350)  # cells of [0, 6] m
    grid[inner, inner] = OCCUPIED
    grid[55:345, 55:345] = FREE
    grid[290:300, 140:150] = OCCUPIED  # a 0.2 m island at about (1.9, 1.1): furniture
    grid[100:150, 345:390] = FREE  # laser spill through glass in the outer wall at x = 6 m, y in [4, 5] m
    rooms = (
        Room("1-1PO-1", "1PO", rect(0, 0, 3, 6)),
        Room("1-KT-1", "KT", rect(3, 0, 6, 6)),
        Room("1-DW-1", "DW", rect(2.5, 2.5, 3.5, 3.5)),
    )
    return Floorplan(grid, res, (-1.0, -1.0), rooms)


class TestSceneFromFloorplan:
    def setup_method(self) -> None:
        self.plan = leaky_plan()
        self.scene = scene_from_floorplan(self.plan, {"1-1PO-1": "1PO-A", "1-KT-1": "KT-A"}, margin_m=0.5)

    def material_at(self, x: float, y: float) -> int:
        ix, iy = self.scene.cell_of(np.array([[x, y]]))[0]
        return int(self.scene.material[iy, ix])

    def test_outlines_close_the_leak_except_at_the_doorway(self) -> None:
        assert self.plan.cell_values(np.array([[3.0, 1.0]]))[0] == FREE  # the laser map leaks here
        assert self.material_at(3.01, 1.0) == Material.WALL
        assert self.material_at(3.01, 5.0) == Material.WALL
        assert self.material_at(3.01, 3.0) == Material.FREE
        ix, iy = self.scene.cell_of(np.array([[3.01, 3.0]]))[0]
        assert self.scene.lintel[iy, ix]

    def test_unknown_and_occupied_cells_are_walls(self) -> None:
        assert self.material_at(-0.4, 2.0) == Material.WALL  # unknown outside
        assert self.material_at(0.03, 2.0) == Material.WALL  # occupied wall of the map
        assert self.material_at(1.5, 4.0) == Material.FREE

    def test_leaks_to_the_outside_are_windows(self) -> None:
        assert self.plan.cell_values(np.array([[6.0, 4.5]]))[0] == FREE
        assert self.material_at(6.01, 4.5) == Material.WINDOW
        assert self.material_at(6.01, 2.0) == Material.WALL

    def test_small_islands_are_furniture(self) -> None:
        assert self.material_at(1.9, 1.1) == Material.FURNITURE
        ix, iy = self.scene.cell_of(np.array([[1.9, 1.1]]))[0]
        assert self.scene.top_m[iy, ix] < self.scene.wall_height_m

    def test_rooms_and_their_objects(self) -> None:
        assert self.scene.room[tuple(self.scene.cell_of(np.array([[1.0, 4.0]]))[0][::-1])] == 0
        assert self.scene.room[tuple(self.scene.cell_of(np.array([[5.0, 4.0]]))[0][::-1])] == 1
        kitchen = [o for o in self.scene.objects if o.room == "KT-A"]
        assert kitchen and all(o.category in ROOM_OBJECTS["KT"] for o in kitchen)
        assert self.scene.is_free(np.array([[o.x_m, o.y_m] for o in self.scene.objects])).all()

    def test_objects_keep_clear_of_the_path(self) -> None:
        path = np.column_stack([np.full(50, 0.4), np.linspace(0.5, 5.5, 50)])
        scene = scene_from_floorplan(self.plan, {}, avoid_xy_m=path)
        for obj in scene.objects:
            assert np.min(np.linalg.norm(path - [obj.x_m, obj.y_m], axis=1)) > 0.55

    def test_rejects_finer_grid_than_the_map(self) -> None:
        with pytest.raises(ShapeError, match="resolution"):
            scene_from_floorplan(self.plan, {}, resolution_m=0.01)


def test_room_grid_first_outline_wins() -> None:
    outlines = (Room("a", "KT", rect(0, 0, 6, 6)), Room("b", "TL", rect(4, 4, 10, 10)))
    grid = room_grid((10, 10), (0.0, 0.0), 1.0, outlines)
    assert grid[1, 1] == 0 and grid[5, 5] == 0 and grid[8, 8] == 1 and grid[1, 8] == -1


def test_majority_places() -> None:
    assert majority_places(["a", "a", "a", None, "b"], ["CR-A", "CR-A", "KT-A", "KT-A", None]) == {"a": "CR-A"}


@pytest.mark.parametrize("sequence", COLD_PART_A_WITH_FLOORPLAN)
def test_real_trajectories_in_free_space_and_rooms_agree(cold_dir: Path, sequence: str) -> None:
    """Every part-A trajectory lies in free space of its map, and rooms.json agrees with places.lst."""
    plan = read_floorplan(cold_dir / sequence / "floorplan")
    frames = read_dataset(cold_dir / sequence)
    xy = plan.to_map(frames.pose_gt[:, :2])
    assert np.mean(plan.cell_values(xy) == FREE) >= 0.99
    outlines = plan.room_of(xy)
    agree = [o is not None and normalise_category(o.split("-")[1]) == parse_place(label)[1]
             for o, label in zip(outlines, frames.room, strict=True)]
    assert np.mean(agree) >= 0.9


@pytest.mark.parametrize("sequence", COLD_PART_A_WITH_FLOORPLAN[:1])
def test_real_map_scene_keeps_the_trajectory_free(cold_dir: Path, sequence: str) -> None:
    plan = read_floorplan(cold_dir / sequence / "floorplan")
    frames = read_dataset(cold_dir / sequence)
    xy = plan.to_map(frames.pose_gt[:, :2])
    scene = scene_from_floorplan(plan, majority_places(plan.room_of(xy), frames.room), avoid_xy_m=xy)
    assert scene.is_free(xy).mean() >= 0.99
    assert scene.material.size < 2_000_000  # cropped and coarse: not the 25 M-cell map
