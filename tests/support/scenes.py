"""A walled test room and objects for the renderer's tests."""

from __future__ import annotations

import math

import numpy as np

from vtslam_cli.core.simulation.render import Material, Scene, SceneObject, Shape, room_look

RES = 0.05
HALF = 2.0  # the test room spans [-2, 2] m in x and y (inside faces of its walls)


def box_scene(objects: tuple[SceneObject, ...] = (), *, inner_wall_x: float | None = None) -> Scene:
    """A 4 m × 4 m room walled by one-cell walls, centred on the origin; optionally a wall at x."""
    n = round(2 * HALF / RES) + 2  # one wall cell each side
    material = np.full((n, n), Material.WALL, np.uint8)
    material[1:-1, 1:-1] = Material.FREE
    if inner_wall_x is not None:
        col = math.floor((inner_wall_x + HALF + RES) / RES)
        material[1:-1, col] = Material.WALL
    top = np.where(material != Material.FREE, 2.6, 0.0).astype(np.float32)
    room = np.zeros((n, n), np.int16)
    look = room_look("1PO", "1PO-A", 0)
    return Scene(RES, (-HALF - RES, -HALF - RES), material, top, np.zeros((n, n), bool), room, (look,), objects)


def chair(x: float, y: float) -> SceneObject:
    """A red chair at (x, y) m in the test room."""
    return SceneObject("chair", x, y, 0.0, 0.9, 0.5, (0.9, 0.1, 0.1), Shape.CHAIR, "1PO-A")
