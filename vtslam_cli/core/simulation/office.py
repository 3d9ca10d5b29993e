"""Procedural office floor plans: corridors lined with rooms of COLD categories, doors, furniture, objects.

:func:`generate_office` lays out one or two corridors (an L when there are two) with 6–15 rooms on
their sides, carves walls, doorways, windows in the exterior walls and furniture into a grid, and
places the COCO objects of each room category on the furniture, the floor and the walls. The
result holds the floor plan in the format of ``../shared/data/cold/*/floorplan`` (occupancy grid,
room and doorway outlines), the render layers (material, heights, lintels) on the same grid, the
place name of every outline and the points a route should visit.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence

import numpy as np

from vtslam_cli.core.floorplan import FREE, OCCUPIED, UNKNOWN, Floorplan, Room
from vtslam_cli.core.simulation.render import Material, SceneObject, Shape, stable_hash
from vtslam_cli.errors import ShapeError

__all__ = [
    "OBJECT_SPECS",
    "OFFICE_CATEGORIES",
    "ROOM_OBJECTS",
    "Corridor",
    "Office",
    "OfficeRoom",
    "generate_office",
    "make_object",
    "place_names_for",
]

#: Room categories the generator uses (COLD codes).
OFFICE_CATEGORIES = ("1PO", "2PO", "KT", "TL", "PA", "ST", "CNR", "LAB")

#: COCO classes found in each room category (ground truth for object labelling).
ROOM_OBJECTS: dict[str, tuple[str, ...]] = {
    "CR": ("potted plant", "bench", "clock"),
    "1PO": ("chair", "laptop", "tv", "keyboard", "mouse", "book", "potted plant"),
    "2PO": ("chair", "laptop", "tv", "keyboard", "mouse", "book", "cup"),
    "LO": ("chair", "laptop", "tv", "keyboard", "book", "potted plant"),
    "KT": ("refrigerator", "microwave", "sink", "oven", "cup", "bottle", "toaster"),
    "TL": ("toilet", "sink"),
    "PA": ("book", "clock", "potted plant"),
    "ST": ("potted plant",),
    "CNR": ("chair", "dining table", "tv", "laptop", "bottle"),
    "LAB": ("chair", "laptop", "tv", "keyboard", "mouse", "bottle"),
    "TR": ("chair", "tv", "keyboard", "mouse"),
    "RL": ("chair", "laptop", "tv", "keyboard", "bottle"),
}

#: COCO class → (width m, bottom m, top m above its support, colour, shape).
OBJECT_SPECS: dict[str, tuple[float, float, float, tuple[float, float, float], Shape]] = {
    "chair": (0.5, 0.0, 0.95, (0.15, 0.18, 0.25), Shape.CHAIR),
    "laptop": (0.34, 0.0, 0.23, (0.55, 0.56, 0.6), Shape.SCREEN),
    "tv": (0.6, 0.0, 0.45, (0.08, 0.08, 0.09), Shape.SCREEN),
    "keyboard": (0.45, 0.0, 0.04, (0.12, 0.12, 0.13), Shape.BOX),
    "mouse": (0.07, 0.0, 0.035, (0.2, 0.2, 0.22), Shape.ROUND),
    "book": (0.22, 0.0, 0.2, (0.7, 0.15, 0.12), Shape.BOX),
    "cup": (0.09, 0.0, 0.1, (0.95, 0.95, 0.92), Shape.BOX),
    "bottle": (0.08, 0.0, 0.28, (0.2, 0.55, 0.3), Shape.BOX),
    "potted plant": (0.45, 0.0, 1.1, (0.2, 0.5, 0.2), Shape.PLANT),
    "bench": (1.2, 0.0, 0.45, (0.5, 0.35, 0.2), Shape.BOX),
    "clock": (0.3, 1.9, 2.2, (0.95, 0.95, 0.9), Shape.ROUND),
    "refrigerator": (0.7, 0.0, 1.8, (0.93, 0.94, 0.95), Shape.BOX),
    "microwave": (0.5, 0.0, 0.3, (0.25, 0.25, 0.27), Shape.SCREEN),
    "sink": (0.6, 0.0, 0.12, (0.8, 0.82, 0.85), Shape.BOX),
    "oven": (0.6, 0.0, 0.9, (0.3, 0.3, 0.32), Shape.SCREEN),
    "toaster": (0.3, 0.0, 0.2, (0.75, 0.1, 0.1), Shape.BOX),
    "toilet": (0.42, 0.0, 0.45, (0.97, 0.97, 0.97), Shape.ROUND),
    "dining table": (1.6, 0.0, 0.75, (0.45, 0.3, 0.18), Shape.BOX),
}

#: Room widths (along the corridor, m) per category.
_WIDTH_M = {"1PO": (2.8, 3.6), "2PO": (3.6, 4.6), "KT": (3.0, 4.2), "TL": (2.4, 3.2), "PA": (2.4, 3.2),
            "ST": (2.8, 3.4), "CNR": (4.6, 6.2), "LAB": (4.6, 6.2)}

#: Furniture per category: (name, width m, depth m, height m, material, where).
_FURNITURE: dict[str, tuple[tuple[str, float, float, float, Material, str], ...]] = {
    "1PO": (("desk", 1.4, 0.7, 0.75, Material.FURNITURE, "wall"),
            ("cabinet", 0.8, 0.45, 1.2, Material.FURNITURE, "wall"),
            ("shelf", 1.0, 0.35, 1.9, Material.FURNITURE, "wall")),
    "2PO": (("desk", 1.4, 0.7, 0.75, Material.FURNITURE, "wall"),
            ("desk", 1.4, 0.7, 0.75, Material.FURNITURE, "wall"),
            ("cabinet", 0.8, 0.45, 1.2, Material.FURNITURE, "wall"),
            ("shelf", 1.0, 0.35, 1.9, Material.FURNITURE, "wall")),
    "KT": (("counter", 2.4, 0.6, 0.9, Material.FURNITURE, "wall"),
           ("fridge", 0.7, 0.7, 1.8, Material.FURNITURE, "wall"),
           ("stove", 0.6, 0.6, 0.9, Material.FURNITURE, "wall"),
           ("table", 1.2, 0.8, 0.75, Material.FURNITURE, "centre")),
    "TL": (("stall", 0.05, 1.3, 2.0, Material.PARTITION, "back"),
           ("stall", 0.05, 1.3, 2.0, Material.PARTITION, "back"),
           ("washstand", 1.2, 0.5, 0.85, Material.FURNITURE, "wall")),
    "PA": (("printer", 1.2, 0.7, 1.0, Material.FURNITURE, "wall"),
           ("cabinet", 1.0, 0.5, 1.3, Material.FURNITURE, "wall"),
           ("cabinet", 1.0, 0.5, 1.3, Material.FURNITURE, "wall")),
    "ST": (("stairs", 0.0, 0.0, 0.0, Material.STAIRS, "stairs"),),
    "CNR": (("meeting table", 2.4, 1.1, 0.75, Material.FURNITURE, "centre"),
            ("cabinet", 1.2, 0.45, 1.0, Material.FURNITURE, "wall")),
    "LAB": (("bench", 2.0, 0.8, 0.9, Material.FURNITURE, "wall"),
            ("bench", 2.0, 0.8, 0.9, Material.FURNITURE, "wall"),
            ("shelf", 1.5, 0.4, 1.9, Material.FURNITURE, "wall")),
}

#: What stands on (or by) each piece of furniture: COCO classes in order of preference.
_ON_FURNITURE = {
    "desk": ("laptop", "tv", "keyboard", "mouse", "book", "cup"),
    "counter": ("microwave", "sink", "toaster", "cup", "bottle"),
    "table": ("cup", "bottle"),
    "washstand": ("sink",),
    "cabinet": ("book",),
    "printer": (),
    "shelf": ("book",),
    "meeting table": ("laptop", "bottle", "laptop"),
    "bench": ("laptop", "tv", "keyboard", "mouse", "bottle"),
}


@dataclasses.dataclass(frozen=True)
class OfficeRoom:
    """A room: outline id and place name, rectangle, door and the points a route visits inside."""

    outline_id: str  # e.g. "1-KT-1"
    place: str  # e.g. "KT-A"
    category: str
    rect_m: tuple[float, float, float, float]  # (x0, y0, x1, y1) along the wall centrelines
    door_m: tuple[float, float]  # centre of the doorway, on the wall
    inward: tuple[float, float]  # unit normal of the door wall, pointing into the room
    approach_m: tuple[float, float]  # corridor centreline point in front of the door
    tour_m: tuple[tuple[float, float], ...]  # points inside to visit, in order
    corridor: int  # index of the corridor the door opens onto


@dataclasses.dataclass(frozen=True)
class Corridor:
    """A corridor: outline id, place name, rectangle and centreline (start, end)."""

    outline_id: str
    place: str
    rect_m: tuple[float, float, float, float]
    centreline_m: tuple[tuple[float, float], tuple[float, float]]


@dataclasses.dataclass(frozen=True)
class Office:
    """A generated office: floor plan, render layers on the same grid, places and objects.

    The layers are indexed ``[iy, ix]`` with row 0 the lowest y (the floor-plan image flipped).
    """

    plan: Floorplan
    material: np.ndarray  # (NY, NX) uint8 Material
    top_m: np.ndarray  # (NY, NX) float32 height of each solid
    lintel: np.ndarray  # (NY, NX) bool doorway cells under a lintel
    rooms: tuple[OfficeRoom, ...]
    corridors: tuple[Corridor, ...]
    objects: tuple[SceneObject, ...]

    @property
    def place_names(self) -> dict[str, str]:
        """Outline id → place name, for every corridor and room outline."""
        names = {c.outline_id: c.place for c in self.corridors}
        names.update({r.outline_id: r.place for r in self.rooms})
        return names


def place_names_for(outlines: list[tuple[str, str]]) -> dict[str, str]:
    """COLD place names for (outline id, category) pairs: ``KT-A`` for a lone kitchen, ``1PO1-A``,
    ``1PO2-A`` … when a category has several instances (as COLD names ``2PO1-A``, ``2PO2-A``)."""
    counts: dict[str, int] = {}
    for _, category in outlines:
        counts[category] = counts.get(category, 0) + 1
    seen: dict[str, int] = {}
    names = {}
    for outline_id, category in outlines:
        seen[category] = seen.get(category, 0) + 1
        names[outline_id] = f"{category}-A" if counts[category] == 1 else f"{category}{seen[category]}-A"
    return names


def make_object(category: str, x_m: float, y_m: float, support_m: float, room: str,
                rng: np.random.Generator) -> SceneObject:
    """An object of COCO class ``category`` at (x, y) standing on a support ``support_m`` high."""
    width, z0, z1, rgb, shape = OBJECT_SPECS[category]
    scale = float(rng.uniform(0.9, 1.1))
    tint = np.clip(np.asarray(rgb) * rng.uniform(0.85, 1.15) + rng.uniform(-0.04, 0.04, 3), 0.02, 0.98)
    return SceneObject(category, float(x_m), float(y_m), support_m + z0, support_m + z0 + (z1 - z0) * scale,
                       width * scale, (float(tint[0]), float(tint[1]), float(tint[2])), shape, room)


class _Grid:
    """Building grid in metres → cells, indexed [iy, ix] with iy growing with y."""

    def __init__(self, x0: float, y0: float, x1: float, y1: float, res: float) -> None:
        self.res = res
        self.origin = (x0, y0)
        self.nx = math.ceil((x1 - x0) / res)
        self.ny = math.ceil((y1 - y0) / res)
        self.occ = np.full((self.ny, self.nx), UNKNOWN, np.uint8)
        self.material = np.zeros((self.ny, self.nx), np.uint8)
        self.top = np.zeros((self.ny, self.nx), np.float32)
        self.lintel = np.zeros((self.ny, self.nx), bool)

    def slices(self, x0: float, y0: float, x1: float, y1: float) -> tuple[slice, slice]:
        ix0 = max(0, round((min(x0, x1) - self.origin[0]) / self.res))
        ix1 = min(self.nx, round((max(x0, x1) - self.origin[0]) / self.res))
        iy0 = max(0, round((min(y0, y1) - self.origin[1]) / self.res))
        iy1 = min(self.ny, round((max(y0, y1) - self.origin[1]) / self.res))
        return slice(iy0, iy1), slice(ix0, ix1)

    def solid(self, rect: tuple[float, float, float, float], material: Material, top_m: float) -> None:
        sl = self.slices(*rect)
        self.occ[sl] = OCCUPIED
        self.material[sl] = material
        self.top[sl] = top_m

    def free(self, rect: tuple[float, float, float, float]) -> None:
        sl = self.slices(*rect)
        self.occ[sl] = FREE
        self.material[sl] = Material.FREE
        self.top[sl] = 0.0


def _choose_categories(n: int, rng: np.random.Generator) -> list[str]:
    """``n`` categories: one each of the common kinds first, then offices and the rarer kinds."""
    must = ["1PO", "2PO", "KT", "TL", "PA"]
    rare = ["ST", "CNR", "LAB"]
    chosen = must[:n]
    rng.shuffle(rare)
    for category in rare:
        if len(chosen) < n and rng.random() < 0.75:
            chosen.append(category)
    while len(chosen) < n:
        chosen.append(str(rng.choice(["1PO", "1PO", "2PO", "2PO", "LAB", "KT", "TL"])))
    order = rng.permutation(len(chosen))
    return [chosen[i] for i in order]


def _rect_distance(rect: tuple[float, float, float, float], p: np.ndarray) -> float:
    """Distance from point p (2,) to an axis-aligned rectangle (0 inside)."""
    x0, y0, x1, y1 = rect
    dx = max(x0 - p[0], 0.0, p[0] - x1)
    dy = max(y0 - p[1], 0.0, p[1] - y1)
    return math.hypot(dx, dy)


def _segment_rect_distance(rect: tuple[float, float, float, float], a: np.ndarray, b: np.ndarray) -> float:
    samples = a + np.linspace(0.0, 1.0, 12)[:, None] * (b - a)
    return min(_rect_distance(rect, s) for s in samples)


def _overlap(a: tuple[float, float, float, float], b: tuple[float, float, float, float], gap: float) -> bool:
    return a[0] < b[2] + gap and b[0] < a[2] + gap and a[1] < b[3] + gap and b[1] < a[3] + gap


Rect = tuple[float, float, float, float]  # x0, y0, x1, y1 (m)

_WALL_M = 0.15  # wall thickness
_DOOR_M = 0.9  # width of a door opening


@dataclasses.dataclass
class _Slot:
    """A room being laid out: rectangle, door wall and the corridor it belongs to."""

    category: str
    rect: Rect
    inward: tuple[float, float]
    corridor: int


@dataclasses.dataclass(frozen=True)
class _Door:
    """A room's door: the centre of the opening in its wall, and whether that wall is one of constant y."""

    position: tuple[float, float]
    horizontal: bool

    def _span(self, across: float) -> Rect:
        """The opening's width along the wall and ``across`` either side of the wall's middle line."""
        x, y = self.position
        if self.horizontal:
            return (x - _DOOR_M / 2, y - across, x + _DOOR_M / 2, y + across)
        return (x - across, y - _DOOR_M / 2, x + across, y + _DOOR_M / 2)

    @property
    def gap(self) -> Rect:
        """The opening cut through the wall (a wall's thickness either side of it)."""
        return self._span(_WALL_M)

    @property
    def lintel(self) -> Rect:
        """The wall above the opening."""
        return self._span(_WALL_M / 2)


def _lay_out(categories: Sequence[str], widths: Sequence[float], two: bool, cw: float, d_top: float, d_bot: float,
             d_side: float) -> tuple[list[_Slot], list[Rect]]:
    """Rooms along corridor 1 (+x; above and below it, alternating) and, with ``two``, along corridor 2 (+y from
    the end of corridor 1; on its left above the top row, and on its right); the corridors' rectangles."""
    n = len(categories)
    n1 = math.ceil(n * 0.6) if two else n
    slots: list[_Slot] = []
    top_x, bot_x = 0.0, 0.0
    for i in range(n1):
        w = widths[i]
        if top_x <= bot_x:
            slots.append(_Slot(categories[i], (top_x, cw / 2, top_x + w, cw / 2 + d_top), (0.0, 1.0), 0))
            top_x += w
        else:
            slots.append(_Slot(categories[i], (bot_x, -cw / 2 - d_bot, bot_x + w, -cw / 2), (0.0, -1.0), 0))
            bot_x += w
    length1 = max(top_x, bot_x)
    if not two:
        return slots, [(0.0, -cw / 2, length1, cw / 2)]
    x_c2 = length1
    left_y, right_y = cw / 2 + d_top, -cw / 2
    for i in range(n1, n):
        w = widths[i]
        if left_y - (cw / 2 + d_top) <= right_y - (-cw / 2):
            slots.append(_Slot(categories[i], (x_c2 - d_side, left_y, x_c2, left_y + w), (-1.0, 0.0), 1))
            left_y += w
        else:
            slots.append(_Slot(categories[i], (x_c2 + cw, right_y, x_c2 + cw + d_side, right_y + w), (1.0, 0.0), 1))
            right_y += w
    end_y = max(left_y, right_y)
    return slots, [(0.0, -cw / 2, x_c2 + cw, cw / 2), (x_c2, cw / 2, x_c2 + cw, end_y)]


def _walled_grid(rects: Sequence[Rect], corridors: Sequence[Rect], resolution_m: float, wall_height_m: float
                 ) -> _Grid:
    """The building's grid: every rectangle walled and its inside free; two corridors open into each other."""
    wt = _WALL_M
    xs = [r[0] for r in rects] + [r[2] for r in rects]
    ys = [r[1] for r in rects] + [r[3] for r in rects]
    margin = 1.0
    grid = _Grid(min(xs) - margin, min(ys) - margin, max(xs) + margin, max(ys) + margin, resolution_m)
    for rect in rects:
        grid.solid((rect[0] - wt / 2, rect[1] - wt / 2, rect[2] + wt / 2, rect[3] + wt / 2), Material.WALL,
                   wall_height_m)
    for rect in rects:
        grid.free((rect[0] + wt / 2, rect[1] + wt / 2, rect[2] - wt / 2, rect[3] - wt / 2))
    if len(corridors) == 2:
        c1, c2 = corridors
        grid.free((c2[0] + wt / 2, c1[3] - wt, c2[2] - wt / 2, c1[3] + wt))
    return grid


def _place_door(slot: _Slot, rng: np.random.Generator) -> _Door:
    """The door of ``slot``: in its door wall, at a random place that keeps 0.35 m of wall either side."""
    x0, y0, x1, y1 = slot.rect
    horizontal = slot.inward[1] != 0
    a0, a1 = (x0, x1) if horizontal else (y0, y1)
    lo, hi = a0 + 0.35 + _DOOR_M / 2, a1 - 0.35 - _DOOR_M / 2
    along = float(rng.uniform(lo, hi)) if hi > lo else (a0 + a1) / 2
    if horizontal:
        return _Door((along, y0 if slot.inward[1] > 0 else y1), True)
    return _Door((x0 if slot.inward[0] > 0 else x1, along), False)


def _cut_door(grid: _Grid, door: _Door, inward: tuple[float, float], rng: np.random.Generator, wall_height_m: float,
              door_height_m: float) -> None:
    """Open the door: frame posts either side, the gap, the lintel, and the open leaf against the inside of the
    door wall on a random hinge side."""
    wt, fw, leaf_t = _WALL_M, 0.08, 0.05
    (x, y), gap = door.position, door.gap
    if door.horizontal:
        grid.solid((gap[0] - fw, y - wt / 2 - 0.02, gap[0], y + wt / 2 + 0.02), Material.FRAME, wall_height_m)
        grid.solid((gap[2], y - wt / 2 - 0.02, gap[2] + fw, y + wt / 2 + 0.02), Material.FRAME, wall_height_m)
    else:
        grid.solid((x - wt / 2 - 0.02, gap[1] - fw, x + wt / 2 + 0.02, gap[1]), Material.FRAME, wall_height_m)
        grid.solid((x - wt / 2 - 0.02, gap[3], x + wt / 2 + 0.02, gap[3] + fw), Material.FRAME, wall_height_m)
    grid.free(gap)
    grid.lintel[grid.slices(*door.lintel)] = True
    hinge = 1 if rng.random() < 0.5 else -1
    if door.horizontal:
        y_in = y + inward[1] * wt / 2
        leaf_x0 = x + hinge * _DOOR_M / 2
        leaf = (min(leaf_x0, leaf_x0 + hinge * 0.85), min(y_in, y_in + inward[1] * leaf_t),
                max(leaf_x0, leaf_x0 + hinge * 0.85), max(y_in, y_in + inward[1] * leaf_t))
    else:
        x_in = x + inward[0] * wt / 2
        leaf_y0 = y + hinge * _DOOR_M / 2
        leaf = (min(x_in, x_in + inward[0] * leaf_t), min(leaf_y0, leaf_y0 + hinge * 0.85),
                max(x_in, x_in + inward[0] * leaf_t), max(leaf_y0, leaf_y0 + hinge * 0.85))
    grid.solid(leaf, Material.DOOR, door_height_m)


def _doorway_box(door: _Door) -> np.ndarray:
    """(4, 2) the doorway box of rooms.json, COLD style: across the wall, a little wider than the opening."""
    (x, y), depth, half = door.position, 0.5, 0.55
    if door.horizontal:
        return np.array([[x - half, y - depth], [x + half, y - depth], [x + half, y + depth], [x - half, y + depth]])
    return np.array([[x - depth, y - half], [x + depth, y - half], [x + depth, y + half], [x - depth, y + half]])


def _room_tour(slot: _Slot, door: _Door) -> list[np.ndarray]:
    """Waypoints inside the room: just past the door, the room's middle, and its far side when it is wide."""
    x0, y0, x1, y1 = slot.rect
    inward_v = np.asarray(slot.inward)
    door_v = np.asarray(door.position)
    room_depth = (y1 - y0) if door.horizontal else (x1 - x0)
    lateral = np.array([abs(slot.inward[1]), abs(slot.inward[0])])  # unit vector along the door wall
    a0, a1 = (x0, x1) if door.horizontal else (y0, y1)
    a_door = float(door_v @ lateral)
    tour_depth = min(1.8, 0.42 * room_depth)
    if slot.category == "ST":
        tour_depth = min(1.3, 0.3 * room_depth)
    a_main = (a_door + (a0 + a1) / 2) / 2
    tour = [door_v + inward_v * 0.7, door_v + inward_v * tour_depth + lateral * (a_main - a_door)]
    if (a1 - a0) > 4.4 and slot.category not in ("ST", "TL"):
        a_far = a0 + 1.1 if abs(a0 + 1.1 - a_main) > abs(a1 - 1.1 - a_main) else a1 - 1.1
        tour.append(door_v + inward_v * tour_depth + lateral * (a_far - a_door))
    return tour


def _corridor_line(rect: Rect, cw: float) -> tuple[bool, tuple[tuple[float, float], tuple[float, float]]]:
    """Whether a corridor runs along x, and the line the robot follows down its middle."""
    horizontal = (rect[2] - rect[0]) >= (rect[3] - rect[1])
    if horizontal:
        ymid = (rect[1] + rect[3]) / 2
        return True, ((rect[0] + 0.8, ymid), (rect[2] - 0.8, ymid))
    xmid = (rect[0] + rect[2]) / 2
    return False, ((xmid, rect[1] - cw / 2), (xmid, rect[3] - 0.8))


def _room_ids(slots: Sequence[_Slot]) -> list[str]:
    """``1-<category>-<k>``, numbering the rooms of each category in layout order."""
    counters: dict[str, int] = {}
    ids = []
    for slot in slots:
        counters[slot.category] = counters.get(slot.category, 0) + 1
        ids.append(f"1-{slot.category}-{counters[slot.category]}")
    return ids


def generate_office(seed: int, *, rooms_min: int = 6, rooms_max: int = 15, corridors_max: int = 2,
                    resolution_m: float = 0.05, wall_height_m: float = 2.6,
                    door_height_m: float = 2.05) -> Office:
    """Lay out an office from ``seed``: 1–2 corridors, ``rooms_min``–``rooms_max`` rooms, all connected.

    Args:
        seed: the same seed gives the same office.
        rooms_min, rooms_max: range of the number of rooms (6–15 in the issue's terms).
        corridors_max: 1 for a single straight corridor, 2 allows an L of two corridors.
        resolution_m: grid cell size of the occupancy map (m).
        wall_height_m, door_height_m: heights of walls and door openings (m).
    """
    if not 1 <= rooms_min <= rooms_max:
        raise ShapeError(f"need 1 <= rooms_min <= rooms_max, got {rooms_min}, {rooms_max}")
    if corridors_max not in (1, 2):
        raise ShapeError(f"corridors_max must be 1 or 2, got {corridors_max}")
    if not 0.01 <= resolution_m <= 0.1:
        raise ShapeError(f"resolution_m must be within [0.01, 0.1], got {resolution_m}")
    rng = np.random.default_rng(stable_hash("office", seed))
    n = int(rng.integers(rooms_min, rooms_max + 1))
    categories = _choose_categories(n, rng)
    two = corridors_max == 2 and n >= 9 and rng.random() < 0.65
    cw = float(rng.uniform(1.9, 2.4))  # corridor width
    d_top, d_bot, d_side = (float(v) for v in rng.uniform(4.0, 5.2, 3))
    widths = [float(rng.uniform(*_WIDTH_M[c])) for c in categories]
    slots, corridors_rects = _lay_out(categories, widths, two, cw, d_top, d_bot, d_side)
    grid = _walled_grid([s.rect for s in slots] + corridors_rects, corridors_rects, resolution_m, wall_height_m)

    room_ids = _room_ids(slots)
    outline_list = [(f"1-CR-{i + 1}", "CR") for i in range(len(corridors_rects))]
    outline_list += [(rid, s.category) for rid, s in zip(room_ids, slots, strict=True)]
    names = place_names_for(outline_list)
    rooms: list[OfficeRoom] = []
    doorway_boxes: list[Room] = []
    objects: list[SceneObject] = []
    obj_rng = np.random.default_rng(stable_hash("objects", seed))
    wt = _WALL_M
    for slot, rid in zip(slots, room_ids, strict=True):
        door = _place_door(slot, rng)
        _cut_door(grid, door, slot.inward, rng, wall_height_m, door_height_m)
        doorway_boxes.append(Room(f"1-DW-{len(doorway_boxes) + 1}", "DW", _doorway_box(door)))
        cor = corridors_rects[slot.corridor]
        x, y = door.position
        approach = (x, (cor[1] + cor[3]) / 2) if door.horizontal else ((cor[0] + cor[2]) / 2, y)
        tour = _room_tour(slot, door)
        x0, y0, x1, y1 = slot.rect
        inner_rect = (x0 + wt / 2, y0 + wt / 2, x1 - wt / 2, y1 - wt / 2)
        door_v = np.asarray(door.position)
        furniture = _place_furniture(slot.category, inner_rect, slot.inward, door_v, tour, rng, wall_height_m)
        for _name, frect, fheight, fmat in furniture:
            grid.solid(frect, fmat, fheight)
        objects += _room_objects(slot.category, names[rid], inner_rect, slot.inward, door_v, furniture, tour, obj_rng)
        rooms.append(OfficeRoom(rid, names[rid], slot.category, slot.rect, (float(x), float(y)), slot.inward,
                                (float(approach[0]), float(approach[1])),
                                tuple((float(p[0]), float(p[1])) for p in tour), slot.corridor))
    corridors = []
    for i, rect in enumerate(corridors_rects):
        horizontal, line = _corridor_line(rect, cw)
        corridors.append(Corridor(f"1-CR-{i + 1}", names[f"1-CR-{i + 1}"], rect, line))
        objects += _corridor_objects(rect, names[f"1-CR-{i + 1}"], rooms, i, horizontal, wt, obj_rng)
    _mark_windows(grid, wt)
    outlines = [Room(c.outline_id, "CR", _rect_polygon(c.rect_m)) for c in corridors]
    outlines += [Room(r.outline_id, Room.category_of(r.outline_id), _rect_polygon(r.rect_m)) for r in rooms]
    plan = Floorplan(np.ascontiguousarray(np.flipud(grid.occ)), resolution_m, grid.origin,
                     tuple(outlines + doorway_boxes))
    return Office(plan, grid.material, grid.top, grid.lintel, tuple(rooms), tuple(corridors), tuple(objects))


def _rect_polygon(rect: tuple[float, float, float, float]) -> np.ndarray:
    x0, y0, x1, y1 = rect
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


# complexity: one branch per placement (stairs, centre, against a wall), each with its clearance checks
def _place_furniture(category: str, inner: tuple[float, float, float, float], inward: tuple[float, float],  # noqa: C901
                     door: np.ndarray, tour: list[np.ndarray], rng: np.random.Generator,
                     wall_height_m: float) -> list[tuple[str, tuple[float, float, float, float], float, Material]]:
    """Furniture rectangles inside ``inner`` that keep the doorway and the route clear."""
    x0, y0, x1, y1 = inner
    placed: list[tuple[str, tuple[float, float, float, float], float, Material]] = []
    keep_points = [door + np.asarray(inward) * 0.3, *tour]

    def clear(rect: tuple[float, float, float, float], partition: bool = False) -> bool:
        if rect[0] < x0 - 1e-9 or rect[1] < y0 - 1e-9 or rect[2] > x1 + 1e-9 or rect[3] > y1 + 1e-9:
            return False
        if any(_overlap(rect, other[1], 0.12) for other in placed):
            return False
        need = 0.45 if partition else 0.6
        if any(_rect_distance(rect, p) < need for p in keep_points):
            return False
        path = [door, *tour]
        return all(_segment_rect_distance(rect, a, b) >= need - 0.05 for a, b in itertools.pairwise(path))

    for name, fw, fd, fh, material, where in _FURNITURE.get(category, ()):
        if where == "stairs":
            # a stairwell block filling the back of the room beyond the route
            if inward[1] != 0:
                back = y1 if inward[1] > 0 else y0
                depth = max(0.6, 0.45 * (y1 - y0))
                rect = (x0, min(back, back - inward[1] * depth), x1, max(back, back - inward[1] * depth))
            else:
                back = x1 if inward[0] > 0 else x0
                depth = max(0.6, 0.45 * (x1 - x0))
                rect = (min(back, back - inward[0] * depth), y0, max(back, back - inward[0] * depth), y1)
            placed.append((name, rect, wall_height_m, material))
            continue
        for _ in range(60):
            if where == "centre":
                cx = float(rng.uniform(x0 + fw / 2 + 0.6, x1 - fw / 2 - 0.6)) if x1 - x0 > fw + 1.2 else (x0 + x1) / 2
                cy = float(rng.uniform(y0 + fd / 2 + 0.6, y1 - fd / 2 - 0.6)) if y1 - y0 > fd + 1.2 else (y0 + y1) / 2
                if inward[0] != 0:  # long side along the room's depth
                    rect = (cx - fd / 2, cy - fw / 2, cx + fd / 2, cy + fw / 2)
                else:
                    rect = (cx - fw / 2, cy - fd / 2, cx + fw / 2, cy + fd / 2)
            else:
                side = "back" if where == "back" else str(rng.choice(["back", "left", "right", "front"]))
                rect = _against_wall(side, inner, inward, fw, fd, rng)
                if rect is None:
                    continue
            if clear(rect, partition=material == Material.PARTITION):
                placed.append((name, rect, fh, material))
                break
    return placed


def _against_wall(side: str, inner: tuple[float, float, float, float], inward: tuple[float, float], fw: float,
                  fd: float, rng: np.random.Generator) -> tuple[float, float, float, float] | None:
    """A rectangle fw wide (along the wall) and fd deep against wall ``side`` relative to the door."""
    x0, y0, x1, y1 = inner
    # walls named from the door's point of view: front = the door wall
    if inward[1] > 0:
        walls = {"front": ("y", y0, 1), "back": ("y", y1, -1), "left": ("x", x0, 1), "right": ("x", x1, -1)}
    elif inward[1] < 0:
        walls = {"front": ("y", y1, -1), "back": ("y", y0, 1), "left": ("x", x1, -1), "right": ("x", x0, 1)}
    elif inward[0] > 0:
        walls = {"front": ("x", x0, 1), "back": ("x", x1, -1), "left": ("y", y1, -1), "right": ("y", y0, 1)}
    else:
        walls = {"front": ("x", x1, -1), "back": ("x", x0, 1), "left": ("y", y0, 1), "right": ("y", y1, -1)}
    axis, pos, sign = walls[side]
    if axis == "y":
        if x1 - x0 < fw:
            return None
        a = float(rng.uniform(x0, x1 - fw))
        return (a, min(pos, pos + sign * fd), a + fw, max(pos, pos + sign * fd))
    if y1 - y0 < fw:
        return None
    a = float(rng.uniform(y0, y1 - fw))
    return (min(pos, pos + sign * fd), a, max(pos, pos + sign * fd), a + fw)


def _front_point(rect: tuple[float, float, float, float], inner: tuple[float, float, float, float],
                 offset: float) -> tuple[np.ndarray, np.ndarray]:
    """The middle of the rectangle's face that looks away from its nearest wall, and that face's normal."""
    x0, y0, x1, y1 = inner
    gaps = {(0.0, 1.0): rect[1] - y0, (0.0, -1.0): y1 - rect[3], (1.0, 0.0): rect[0] - x0, (-1.0, 0.0): x1 - rect[2]}
    normal = np.asarray(min(gaps, key=lambda k: gaps[k]))  # away from the nearest wall
    centre = np.array([(rect[0] + rect[2]) / 2, (rect[1] + rect[3]) / 2])
    half = np.array([(rect[2] - rect[0]) / 2, (rect[3] - rect[1]) / 2])
    return centre + normal * (np.abs(normal) @ half + offset), normal


# complexity: one rule per kind of object (on furniture, by appliances, on the floor or walls), side by side
def _room_objects(category: str, place: str, inner: tuple[float, float, float, float], inward: tuple[float, float],  # noqa: C901
                  door: np.ndarray, furniture: list, tour: list[np.ndarray],
                  rng: np.random.Generator) -> list[SceneObject]:
    """COCO objects of a room: on and by its furniture, against its walls, on its walls."""
    objects: list[SceneObject] = []
    wanted = set(ROOM_OBJECTS.get(category, ()))
    for name, rect, height, _material in furniture:
        things = tuple(t for t in _ON_FURNITURE.get(name, ()) if t in wanted)
        if not things:
            continue
        centre = np.array([(rect[0] + rect[2]) / 2, (rect[1] + rect[3]) / 2])
        front, normal = _front_point(rect, inner, 0.0)
        along = np.array([normal[1], -normal[0]])
        length = float(np.abs(along) @ np.array([rect[2] - rect[0], rect[3] - rect[1]]))
        k = min(len(things), max(1, int(length / 0.45)))
        for j, thing in enumerate(things[:k]):
            pos = centre + along * ((j + 0.5) / k - 0.5) * length * 0.8 + normal * 0.05
            objects.append(make_object(thing, pos[0], pos[1], height, place, rng))
        if name in ("desk", "bench", "meeting table"):
            chair = front + normal * 0.45
            objects.append(make_object("chair", chair[0], chair[1], 0.0, place, rng))
        if name == "meeting table":
            table_front = front + normal * 0.02
            obj = make_object("dining table", table_front[0], table_front[1], 0.0, place, rng)
            objects.append(dataclasses.replace(obj, width_m=length))
    for name, rect, _height, _material in furniture:
        if name in ("fridge", "stove"):
            thing = "refrigerator" if name == "fridge" else "oven"
            front, _ = _front_point(rect, inner, 0.02)
            objects.append(make_object(thing, front[0], front[1], 0.0, place, rng))
    # floor and wall objects against the walls, away from the route
    x0, y0, x1, y1 = inner
    extras = []
    if category == "TL":
        extras = ["toilet"]
    if "potted plant" in wanted:
        extras.append("potted plant")
    if "tv" in wanted and category == "CNR":
        extras.append("tv")
    if "clock" in wanted:
        extras.append("clock")
    route = [door, *tour]
    for thing in extras:
        for _ in range(30):
            side = int(rng.integers(4))
            t = float(rng.uniform(0.2, 0.8))
            off = 0.06 if thing in ("tv", "clock") else OBJECT_SPECS[thing][0] / 2 + 0.05
            p = [np.array([x0 + t * (x1 - x0), y0 + off]), np.array([x0 + t * (x1 - x0), y1 - off]),
                 np.array([x0 + off, y0 + t * (y1 - y0)]), np.array([x1 - off, y0 + t * (y1 - y0)])][side]
            if min(float(np.linalg.norm(p - q)) for q in route) < 0.8:
                continue
            if any(_rect_distance(f[1], p) < 0.1 for f in furniture):
                continue
            support = 1.5 if thing == "tv" else 0.0
            objects.append(make_object(thing, p[0], p[1], support, place, rng))
            break
    return objects


def _corridor_objects(rect: tuple[float, float, float, float], place: str, rooms: list[OfficeRoom], index: int,
                      horizontal: bool, wt: float, rng: np.random.Generator) -> list[SceneObject]:
    """Plants, benches and clocks along a corridor's walls, away from doors."""
    objects: list[SceneObject] = []
    doors = [np.asarray(r.door_m) for r in rooms if r.corridor == index]
    x0, y0, x1, y1 = rect
    length = (x1 - x0) if horizontal else (y1 - y0)
    count = max(1, int(length / 6.0))
    for _ in range(count):
        thing = str(rng.choice(["potted plant", "bench", "clock"]))
        for _ in range(20):
            t = float(rng.uniform(0.1, 0.9))
            side = int(rng.integers(2))
            off = 0.06 if thing == "clock" else 0.3
            if horizontal:
                p = np.array([x0 + t * (x1 - x0), (y0 + wt / 2 + off) if side == 0 else (y1 - wt / 2 - off)])
            else:
                p = np.array([(x0 + wt / 2 + off) if side == 0 else (x1 - wt / 2 - off), y0 + t * (y1 - y0)])
            if doors and min(float(np.linalg.norm(p - d)) for d in doors) < 1.3:
                continue
            objects.append(make_object(thing, p[0], p[1], 0.0, place, rng))
            break
    return objects


def _mark_windows(grid: _Grid, wt: float) -> None:
    """Turn bands of the exterior walls (walls with unknown space behind them) into windows."""
    wall = grid.material == Material.WALL
    unknown = grid.occ == UNKNOWN
    reach = math.ceil(wt / grid.res) + 1
    beyond_y = np.zeros_like(unknown)  # unknown above or below: a wall of constant y
    beyond_x = np.zeros_like(unknown)  # unknown left or right: a wall of constant x
    for shift in range(1, reach + 1):
        beyond_y[:-shift, :] |= unknown[shift:, :]
        beyond_y[shift:, :] |= unknown[:-shift, :]
        beyond_x[:, :-shift] |= unknown[:, shift:]
        beyond_x[:, shift:] |= unknown[:, :-shift]
    ny, nx = wall.shape
    x = grid.origin[0] + (np.arange(nx) + 0.5) * grid.res
    y = grid.origin[1] + (np.arange(ny) + 0.5) * grid.res
    band_x = (np.mod(x, 2.2) > 0.5) & (np.mod(x, 2.2) < 1.7)  # (NX,)
    band_y = (np.mod(y, 2.2) > 0.5) & (np.mod(y, 2.2) < 1.7)  # (NY,)
    corner = beyond_x & beyond_y
    window = wall & ~corner & ((beyond_y & band_x[None, :]) | (beyond_x & band_y[:, None]))
    grid.material[window] = Material.WINDOW
