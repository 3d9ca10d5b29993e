"""Scenes for the renderer, built from a generated office or from any floor plan (COLD's laser maps).

COLD's maps leak: glass, open doors and laser spill leave free cells beyond walls. So the room
outlines are walls too, open only where a doorway box crosses them, and unknown cells are walls.
Where an outline closes a leak to the outside of every room, it is taken for glass: a window.
The wall grid is built once, at a coarser resolution (0.05 m by default) and cropped to the known
part of the map, so that rendering a 4992×4992 map costs no more than rendering a small office.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from scipy import ndimage

from vtslam_cli.core.floorplan import OCCUPIED, UNKNOWN, Floorplan, Room, points_in_polygon
from vtslam_cli.core.places import parse_place
from vtslam_cli.core.simulation.furnish import OBJECT_SPECS, ROOM_OBJECTS, make_object
from vtslam_cli.core.simulation.office import Office
from vtslam_cli.core.simulation.world import Material, Scene, SceneObject, room_look, stable_hash
from vtslam_cli.errors import ShapeError

__all__ = ["room_grid", "scene_from_floorplan", "scene_from_office"]


def room_grid(shape: tuple[int, int], origin_m: tuple[float, float], resolution_m: float,
              outlines: tuple[Room, ...]) -> np.ndarray:
    """(NY, NX) int16 index of the outline holding each cell centre (first outline wins), −1 outside."""
    grid = np.full(shape, -1, np.int16)
    ny, nx = shape
    for index, room in enumerate(outlines):
        poly = room.polygon_m
        ix0 = max(0, math.floor((poly[:, 0].min() - origin_m[0]) / resolution_m))
        ix1 = min(nx, math.ceil((poly[:, 0].max() - origin_m[0]) / resolution_m) + 1)
        iy0 = max(0, math.floor((poly[:, 1].min() - origin_m[1]) / resolution_m))
        iy1 = min(ny, math.ceil((poly[:, 1].max() - origin_m[1]) / resolution_m) + 1)
        if ix1 <= ix0 or iy1 <= iy0:
            continue
        xs = origin_m[0] + (np.arange(ix0, ix1) + 0.5) * resolution_m
        ys = origin_m[1] + (np.arange(iy0, iy1) + 0.5) * resolution_m
        gx, gy = np.meshgrid(xs, ys)
        inside = points_in_polygon(np.column_stack([gx.ravel(), gy.ravel()]), poly).reshape(gx.shape)
        block = grid[iy0:iy1, ix0:ix1]
        block[inside & (block < 0)] = index
    return grid


def _looks(outlines: tuple[Room, ...], place_names: Mapping[str, str], style_seed: int) -> tuple:
    looks = []
    for room in outlines:
        place = place_names.get(room.room_id, room.room_id)
        try:
            category = parse_place(place)[1]
        except ValueError:
            category = room.category
        looks.append(room_look(category, place, style_seed))
    return tuple(looks)


def scene_from_office(office: Office, *, style_seed: int, wall_height_m: float = 2.6,
                      door_height_m: float = 2.05) -> Scene:
    """The scene of a generated office: its own layers, its objects, a look per room instance."""
    plan = office.plan
    places = plan.places
    rooms = room_grid(office.material.shape, plan.origin_m, plan.resolution_m, places)
    return Scene(plan.resolution_m, plan.origin_m, office.material, office.top_m, office.lintel, rooms,
                 _looks(places, office.place_names, style_seed), office.objects, wall_height_m, door_height_m)


def _rasterise_segments(shape: tuple[int, int], origin: tuple[float, float], res: float,
                        segments: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """(NY, NX) bool cells crossed by the segments (sampled at a quarter cell)."""
    mask = np.zeros(shape, bool)
    ny, nx = shape
    for a, b in segments:
        n = max(2, math.ceil(np.linalg.norm(b - a) / (res / 4)) + 1)
        pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        ix = np.floor((pts[:, 0] - origin[0]) / res).astype(np.int64)
        iy = np.floor((pts[:, 1] - origin[1]) / res).astype(np.int64)
        ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        mask[iy[ok], ix[ok]] = True
    return mask


def scene_from_floorplan(plan: Floorplan, place_names: Mapping[str, str], *, resolution_m: float = 0.05,
                         style_seed: int = 0, wall_height_m: float = 2.6, door_height_m: float = 2.05,
                         avoid_xy_m: np.ndarray | None = None, objects_seed: int = 0,
                         margin_m: float = 1.0) -> Scene:
    """The scene of a floor plan whose only walls are its occupancy grid and its outlines.

    Args:
        plan: occupancy grid (0 occupied, 205 unknown, 254 free) with room and doorway outlines.
        place_names: outline id → place name (decides each room's look; ids are used where absent).
        resolution_m: cell size of the wall grid (m); coarser than the map is faster.
        style_seed: seed of the per-instance looks.
        avoid_xy_m: (N, 2) floor-plan points objects keep clear of (the trajectory).
        objects_seed: seed of the object placement.
        margin_m: margin kept around the known part of the map.
    """
    if resolution_m < plan.resolution_m:
        raise ShapeError(f"resolution_m must be at least the map's {plan.resolution_m} m, got {resolution_m}")
    occ = plan.occupancy
    h, w = occ.shape
    known_rows, known_cols = np.nonzero(occ != UNKNOWN)
    if known_rows.size == 0:
        raise ShapeError("the occupancy grid holds no known cells")
    fine = plan.resolution_m
    # bounding box of the known cells in the floor-plan frame, with a margin
    x_lo = plan.origin_m[0] + known_cols.min() * fine - margin_m
    x_hi = plan.origin_m[0] + (known_cols.max() + 1) * fine + margin_m
    y_lo = plan.origin_m[1] + (h - 1 - known_rows.max()) * fine - margin_m
    y_hi = plan.origin_m[1] + (h - known_rows.min()) * fine + margin_m
    nx = math.ceil((x_hi - x_lo) / resolution_m)
    ny = math.ceil((y_hi - y_lo) / resolution_m)
    origin = (float(x_lo), float(y_lo))
    # fine cells of the crop, counted per coarse cell
    r0, r1 = max(0, known_rows.min() - int(margin_m / fine)), min(h, known_rows.max() + 1 + int(margin_m / fine))
    c0, c1 = max(0, known_cols.min() - int(margin_m / fine)), min(w, known_cols.max() + 1 + int(margin_m / fine))
    crop = occ[r0:r1, c0:c1]
    xs = plan.origin_m[0] + (np.arange(c0, c1) + 0.5) * fine
    ys = plan.origin_m[1] + (h - np.arange(r0, r1) - 0.5) * fine
    cx = np.clip(np.floor((xs - origin[0]) / resolution_m).astype(np.int64), 0, nx - 1)
    cy = np.clip(np.floor((ys - origin[1]) / resolution_m).astype(np.int64), 0, ny - 1)
    index = (cy[:, None] * nx + cx[None, :]).ravel()
    total = np.bincount(index, minlength=nx * ny).reshape(ny, nx)
    occupied = np.bincount(index, weights=(crop == OCCUPIED).ravel(), minlength=nx * ny).reshape(ny, nx)
    unknown = np.bincount(index, weights=(crop == UNKNOWN).ravel(), minlength=nx * ny).reshape(ny, nx)
    unknown = unknown + (total == 0)  # coarse cells outside the crop are unknown
    raw_occupied = occupied >= 1
    raw_unknown = ~raw_occupied & (unknown > 0.5 * np.maximum(total, 1))
    # outlines are walls; doorway boxes open them
    segments = []
    for room in plan.places:
        poly = room.polygon_m
        segments += [(poly[i], poly[(i + 1) % len(poly)]) for i in range(len(poly))]
    outline_wall = _rasterise_segments((ny, nx), origin, resolution_m, segments)
    doorway = np.zeros((ny, nx), bool)
    if plan.doorways:
        doorway = room_grid((ny, nx), origin, resolution_m, plan.doorways) >= 0
    solid = raw_occupied | raw_unknown | outline_wall
    opened = doorway & ~raw_occupied
    lintel = opened & (outline_wall | raw_unknown)
    solid &= ~opened
    material = np.where(solid, Material.WALL, Material.FREE).astype(np.uint8)
    top = np.where(solid, wall_height_m, 0.0).astype(np.float32)
    # small islands of occupied cells away from every wall are furniture (tables, cabinets)
    labels, count = ndimage.label(raw_occupied & ~outline_wall & ~raw_unknown)
    if count:
        sizes = ndimage.sum_labels(np.ones_like(labels), labels, index=np.arange(1, count + 1))
        near_wall = ndimage.binary_dilation(outline_wall | raw_unknown, iterations=2)
        touching = ndimage.maximum(near_wall, labels, index=np.arange(1, count + 1)).astype(bool)
        small = (sizes * resolution_m**2 <= 1.2) & ~touching
        furniture = small[labels - 1] & (labels > 0)
        material[furniture] = Material.FURNITURE
        top[furniture] = 0.75
    # door frames: wall cells next to an opened doorway
    if lintel.any():
        frame = ndimage.binary_dilation(lintel, iterations=2) & (material == Material.WALL)
        material[frame] = Material.FRAME
    places = plan.places
    rooms = room_grid((ny, nx), origin, resolution_m, places)
    # an outline that closes a leak to the outside of every room closes it with glass: a window
    raw_free = ~raw_occupied & ~raw_unknown
    outside = ndimage.binary_dilation(raw_free & (rooms < 0) & ~outline_wall, iterations=2)
    window = outline_wall & raw_free & ~opened & outside & (material == Material.WALL)
    material[window] = Material.WINDOW
    objects = _place_objects(material, rooms, places, place_names, origin, resolution_m, avoid_xy_m, objects_seed)
    return Scene(resolution_m, origin, material, top, lintel, rooms, _looks(places, place_names, style_seed),
                 objects, wall_height_m, door_height_m)


def _place_objects(material: np.ndarray, rooms: np.ndarray, places: tuple[Room, ...],
                   place_names: Mapping[str, str], origin: tuple[float, float], res: float,
                   avoid_xy_m: np.ndarray | None, seed: int) -> tuple[SceneObject, ...]:
    """The COCO objects of each room's category, standing against its walls, clear of ``avoid_xy_m``."""
    free = material == Material.FREE
    clearance = ndimage.distance_transform_edt(free) * res  # (NY, NX) m to the nearest solid
    avoid = None
    if avoid_xy_m is not None and len(avoid_xy_m):
        avoid_cells = np.zeros_like(free)
        ix = np.clip(((avoid_xy_m[:, 0] - origin[0]) / res).astype(np.int64), 0, free.shape[1] - 1)
        iy = np.clip(((avoid_xy_m[:, 1] - origin[1]) / res).astype(np.int64), 0, free.shape[0] - 1)
        avoid_cells[iy, ix] = True
        avoid = ndimage.distance_transform_edt(~avoid_cells) * res
    objects: list[SceneObject] = []
    for index, room in enumerate(places):
        place = place_names.get(room.room_id, room.room_id)
        try:
            category = parse_place(place)[1]
        except ValueError:
            category = room.category
        classes = ROOM_OBJECTS.get(category, ())
        if not classes:
            continue
        rng = np.random.default_rng(stable_hash("room-objects", seed, room.room_id))
        candidates = np.flatnonzero(((rooms == index) & (clearance > 0.15) & (clearance < 0.55)
                                     & (True if avoid is None else avoid > 0.6)).ravel())
        if candidates.size == 0:
            continue
        area = float(np.count_nonzero(rooms == index)) * res * res
        count = int(min(len(classes) + 2, 2 + area // 6))
        chosen: list[np.ndarray] = []
        for k in range(count):
            thing = classes[k % len(classes)]
            for _ in range(20):
                cell = int(rng.choice(candidates))
                iy, ix = divmod(cell, free.shape[1])
                p = np.array([origin[0] + (ix + 0.5) * res, origin[1] + (iy + 0.5) * res])
                if any(np.linalg.norm(p - q) < 0.8 for q in chosen):
                    continue
                support = 0.75 if OBJECT_SPECS[thing][2] < 0.5 and thing not in ("toilet", "bench") else 0.0
                objects.append(make_object(thing, p[0], p[1], support, place, rng))
                chosen.append(p)
                break
    return tuple(objects)
