"""Furniture and COCO objects inside a generated office: what each room category holds, where it stands
(against a wall, in the centre, on the stairs) and which objects sit on, by or above it, kept clear of the
doorway and of the route the camera takes through the room. :mod:`.office` lays the rooms out and calls
these; :mod:`.scene` places the same objects in real floor plans.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import TYPE_CHECKING

import numpy as np

from vtslam_cli.core.simulation.world import Material, SceneObject, Shape

if TYPE_CHECKING:
    from vtslam_cli.core.simulation.office import OfficeRoom

__all__ = ["OBJECT_SPECS", "ROOM_OBJECTS", "corridor_objects", "make_object", "place_furniture", "room_objects"]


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


def make_object(category: str, x_m: float, y_m: float, support_m: float, room: str,
                rng: np.random.Generator) -> SceneObject:
    """An object of COCO class ``category`` at (x, y) standing on a support ``support_m`` high."""
    width, z0, z1, rgb, shape = OBJECT_SPECS[category]
    scale = float(rng.uniform(0.9, 1.1))
    tint = np.clip(np.asarray(rgb) * rng.uniform(0.85, 1.15) + rng.uniform(-0.04, 0.04, 3), 0.02, 0.98)
    return SceneObject(category, float(x_m), float(y_m), support_m + z0, support_m + z0 + (z1 - z0) * scale,
                       width * scale, (float(tint[0]), float(tint[1]), float(tint[2])), shape, room)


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


# complexity: one branch per placement (stairs, centre, against a wall), each with its clearance checks
def place_furniture(category: str, inner: tuple[float, float, float, float], inward: tuple[float, float],  # noqa: C901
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
def room_objects(category: str, place: str, inner: tuple[float, float, float, float], inward: tuple[float, float],  # noqa: C901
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


def corridor_objects(rect: tuple[float, float, float, float], place: str, rooms: list[OfficeRoom], index: int,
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
