"""Floor plans: an occupancy grid with room and doorway outlines, in the floor-plan frame.

Pixel row 0 is the top of the image, so y grows upwards from ``origin`` (ROS map_server). Grid
values follow COLD's laser maps: 0 occupied, 205 unknown, 254 free.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vtslam_cli.core.geometry import transform_points
from vtslam_cli.core.places import normalise_category
from vtslam_cli.errors import ShapeError

__all__ = ["FREE", "OCCUPIED", "UNKNOWN", "Floorplan", "Room", "points_in_polygon"]

OCCUPIED, UNKNOWN, FREE = 0, 205, 254


@dataclasses.dataclass(frozen=True)
class Room:
    """One outline of ``rooms.json``: id ``<floor>-<CAT>-<k>``; ``DW`` outlines are doorway boxes."""

    room_id: str
    category: str  # COLD code with synonyms folded (PT → PA …); "DW" for doorways
    polygon_m: np.ndarray  # (K, 2) vertices in the floor-plan frame, metres

    @property
    def is_doorway(self) -> bool:
        return self.category == "DW"

    @staticmethod
    def category_of(room_id: str) -> str:
        """``1-PT-1`` → ``PA``; ids without dashes are taken whole."""
        parts = room_id.split("-")
        return normalise_category(parts[1] if len(parts) >= 3 else parts[0])


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule: which of ``points`` (N, 2) lie inside ``polygon`` (K, 2)."""
    points = np.asarray(points, float)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ShapeError(f"points must be (N, 2), got {points.shape}")
    x, y = points[:, 0:1], points[:, 1:2]
    xa, ya = polygon[:, 0], polygon[:, 1]
    xb, yb = np.roll(xa, -1), np.roll(ya, -1)
    crosses = (ya > y) != (yb > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = xa + (y - ya) * (xb - xa) / (yb - ya)
    return np.count_nonzero(crosses & (x < x_at), axis=1) % 2 == 1


@dataclasses.dataclass(frozen=True)
class Floorplan:
    """Occupancy grid (H, W) uint8 with its ROS metadata, outlines and the trajectory transform."""

    occupancy: np.ndarray  # (H, W) uint8: 0 occupied, 205 unknown, 254 free
    resolution_m: float  # metres per pixel
    origin_m: tuple[float, float]  # floor-plan position of the lower-left pixel corner
    rooms: tuple[Room, ...]
    traj_to_map: tuple[float, float, float] = (0.0, 0.0, 0.0)  # (theta_rad, tx_m, ty_m)

    def __post_init__(self) -> None:
        if self.occupancy.ndim != 2 or self.occupancy.dtype != np.uint8:
            raise ShapeError(f"occupancy must be a 2-D uint8 grid, got {self.occupancy.shape} {self.occupancy.dtype}")

    @property
    def places(self) -> tuple[Room, ...]:
        """Room outlines that are not doorway boxes."""
        return tuple(r for r in self.rooms if not r.is_doorway)

    @property
    def doorways(self) -> tuple[Room, ...]:
        return tuple(r for r in self.rooms if r.is_doorway)

    def to_map(self, xy_traj: np.ndarray) -> np.ndarray:
        """Trajectory-frame points (N, 2) → floor-plan frame."""
        return transform_points(np.asarray(self.traj_to_map, dtype=float), xy_traj)

    def to_pixels(self, xy_map: np.ndarray) -> np.ndarray:
        """Floor-plan points (N, 2) → (row, col) float pixel coordinates (N, 2)."""
        xy_map = np.asarray(xy_map, float)
        col = (xy_map[:, 0] - self.origin_m[0]) / self.resolution_m
        row = self.occupancy.shape[0] - (xy_map[:, 1] - self.origin_m[1]) / self.resolution_m
        return np.column_stack([row, col])

    def cell_values(self, xy_map: np.ndarray) -> np.ndarray:
        """Grid value under each floor-plan point (N,); points off the grid read as unknown."""
        rc = np.floor(self.to_pixels(xy_map)).astype(np.int64)
        h, w = self.occupancy.shape
        inside = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
        values = np.full(len(rc), UNKNOWN, dtype=np.uint8)
        values[inside] = self.occupancy[rc[inside, 0], rc[inside, 1]]
        return values

    def bounds_m(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Lower-left and upper-right corners (floor-plan frame, m) of everything the plan shows: its known
        cells and its room outlines (None for a plan of unknown cells only); figures show the plan in full."""
        rows, cols = np.nonzero(self.occupancy != UNKNOWN)
        corners = [room.polygon_m for room in self.rooms]
        if rows.size:
            h, res = self.occupancy.shape[0], self.resolution_m
            x0, y0 = self.origin_m
            corners.append(np.array([[x0 + cols.min() * res, y0 + (h - rows.max() - 1) * res],
                                     [x0 + (cols.max() + 1) * res, y0 + (h - rows.min()) * res]]))
        if not corners:
            return None
        points = np.vstack(corners)
        return points.min(axis=0), points.max(axis=0)

    def room_of(self, xy_map: np.ndarray) -> list[str | None]:
        """Id of the (non-doorway) outline holding each floor-plan point, None outside every room."""
        xy_map = np.asarray(xy_map, float)
        result: list[str | None] = [None] * len(xy_map)
        for room in self.places:
            inside = points_in_polygon(xy_map, room.polygon_m)
            for i in np.flatnonzero(inside):
                if result[i] is None:
                    result[i] = room.room_id
        return result

    def in_doorway(self, xy_map: np.ndarray) -> np.ndarray:
        """Whether each floor-plan point (N, 2) lies in a doorway box."""
        inside = np.zeros(len(xy_map), dtype=bool)
        for door in self.doorways:
            inside |= points_in_polygon(xy_map, door.polygon_m)
        return inside

    def segment_hits_wall(self, a_map: np.ndarray, b_map: np.ndarray, step_m: float | None = None) -> np.ndarray:
        """Whether each straight segment a→b (N, 2 each) crosses an occupied cell."""
        a_map, b_map = np.atleast_2d(a_map), np.atleast_2d(b_map)
        step = step_m or self.resolution_m
        hits = np.zeros(len(a_map), dtype=bool)
        for i, (a, b) in enumerate(zip(a_map, b_map, strict=True)):
            n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
            samples = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
            hits[i] = bool(np.any(self.cell_values(samples) == OCCUPIED))
        return hits
