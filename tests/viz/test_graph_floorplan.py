"""The map figure shows the floor plan in full, not cropped to the trajectory."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from tests.support.synthetic_maps import make_recording, make_world, snake_route
from vtslam_cli.core.floorplan import UNKNOWN, Floorplan, Room
from vtslam_cli.viz.graph import plot_map


def _plan() -> Floorplan:
    """A 40 × 30 m known area inside a larger unknown grid, and a room outline reaching beyond it."""
    grid = np.full((400, 500), UNKNOWN, np.uint8)
    grid[50:350, 50:450] = 254  # rows 50..349, cols 50..449 at 0.1 m: x 5..45 m, y 5..35 m (origin 0, 0)
    room = Room("1-1PO-1", "1PO", np.array([[44.0, 10.0], [48.0, 10.0], [48.0, 14.0], [44.0, 14.0]]))
    return Floorplan(grid, 0.1, (0.0, 0.0), (room,), (0.0, 0.0, 0.0))


def test_bounds_hold_the_known_cells_and_every_outline() -> None:
    lo, hi = _plan().bounds_m()
    np.testing.assert_allclose(lo, [5.0, 5.0])
    np.testing.assert_allclose(hi, [48.0, 35.0])
    assert Floorplan(np.full((4, 4), UNKNOWN, np.uint8), 1.0, (0.0, 0.0), ()).bounds_m() is None


def test_map_window_holds_the_whole_floor_plan() -> None:
    world = make_world()
    graph = make_recording(world, snake_route(world, "rows"), seed=1, sequence="a").graph
    fig, ax = plt.subplots()
    try:
        plot_map(ax, graph, floorplan=_plan())
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    finally:
        plt.close(fig)
    assert x0 <= 5.0 and x1 >= 48.0 and y0 <= 5.0 and y1 >= 35.0
