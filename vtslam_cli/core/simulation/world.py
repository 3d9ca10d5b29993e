"""What the renderer draws and how it looks: lighting conditions, projections, materials and shapes, the
camera, the scene grid with its objects and room looks, and a rendered frame.

These are the simulator's vocabulary, shared by the office generator, the scene builder and the
renderer (:mod:`vtslam_cli.core.simulation.render`). Grids are indexed ``[iy, ix]`` with ``iy``
growing with y (row 0 is the lowest y), unlike the floor-plan image, whose row 0 is the top.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import zlib

import numpy as np

from vtslam_cli.errors import ShapeError

__all__ = [
    "CATEGORY_STYLE",
    "LIGHTING",
    "Camera",
    "Condition",
    "Frame",
    "Lighting",
    "Material",
    "Projection",
    "RoomLook",
    "Scene",
    "SceneObject",
    "Shape",
    "room_look",
    "stable_hash",
]


class Condition(str, enum.Enum):
    """Lighting conditions of the COLD recordings."""

    CLOUDY = "cloudy"
    SUNNY = "sunny"
    NIGHT = "night"


class Projection(str, enum.Enum):
    """How image columns map to directions."""

    #: A level pinhole camera (COLD's forward camera).
    PERSPECTIVE = "perspective"
    #: A cylindrical 360° panorama (COLD's omnidirectional camera, unwrapped): column u looks at
    #: yaw θ − 2π((u + ½)/W − ½), so the centre column looks ahead and the image turns right as u
    #: grows, like the perspective view; rows are a pinhole projection on the cylinder.
    PANORAMIC = "panoramic"


class Material(enum.IntEnum):
    """What a solid grid cell is made of (0 is free space)."""

    FREE = 0
    WALL = 1
    FRAME = 2
    FURNITURE = 3
    DOOR = 4
    WINDOW = 5
    STAIRS = 6
    PARTITION = 7


class Shape(enum.IntEnum):
    """How an object billboard is drawn."""

    BOX = 0
    SCREEN = 1
    PLANT = 2
    ROUND = 3
    CHAIR = 4


@dataclasses.dataclass(frozen=True)
class Camera:
    """A level camera: image size (px), horizontal field of view (deg), height above the floor (m).

    A :attr:`Projection.PANORAMIC` camera sees all 360° around it (``hfov_deg`` does not apply) and
    ``vfov_deg`` from the lowest to the highest row; a perspective camera ignores ``vfov_deg``.
    """

    width: int = 320
    height: int = 240
    hfov_deg: float = 68.9
    height_m: float = 1.1
    projection: Projection = Projection.PERSPECTIVE
    vfov_deg: float = 90.0

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 8:
            raise ShapeError(f"image size must be at least 8×8 px, got {self.width}×{self.height}")
        if not 10.0 <= self.hfov_deg <= 170.0:
            raise ShapeError(f"horizontal field of view must be within [10, 170] degrees, got {self.hfov_deg}")
        if not 10.0 <= self.vfov_deg <= 170.0:
            raise ShapeError(f"vertical field of view must be within [10, 170] degrees, got {self.vfov_deg}")
        object.__setattr__(self, "projection", Projection(self.projection))

    @property
    def focal_px(self) -> float:
        """Focal length in pixels of a perspective camera (square pixels)."""
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def focal_y_px(self) -> float:
        """Pixels per unit of tan(elevation): rows lie at ``cy − focal_y_px · tan(elevation)``."""
        if self.projection is Projection.PANORAMIC:
            return (self.height / 2.0) / math.tan(math.radians(self.vfov_deg) / 2.0)
        return self.focal_px

    @property
    def focal_x_px(self) -> float:
        """Pixels across an object of width w at depth d are ``focal_x_px · w / d`` (px per radian, panoramic)."""
        if self.projection is Projection.PANORAMIC:
            return self.width / (2.0 * math.pi)
        return self.focal_px

    def column_angles_rad(self) -> np.ndarray:
        """(W,) angle of each column's centre relative to the heading, positive to the left."""
        centre = np.arange(self.width) + 0.5
        if self.projection is Projection.PANORAMIC:
            return 2.0 * math.pi * (0.5 - centre / self.width)
        return np.arctan2(self.width / 2.0 - centre, self.focal_px)


@dataclasses.dataclass(frozen=True)
class Lighting:
    """How a lighting condition changes an image.

    ``gain`` scales brightness, ``cast`` the RGB channels, ``contrast`` stretches around mid-grey,
    ``window_rgb`` is what a window shows, ``glare`` how far its light bleeds into the image,
    ``lamps`` how bright the ceiling lamps are, ``falloff_m`` the distance over which light fades,
    ``noise_sigma`` the sensor noise (8-bit levels).
    """

    gain: float
    cast: tuple[float, float, float]
    contrast: float
    window_rgb: tuple[float, float, float]
    glare: float
    lamps: float
    falloff_m: float
    noise_sigma: float


LIGHTING: dict[Condition, Lighting] = {
    Condition.CLOUDY: Lighting(1.0, (0.96, 1.0, 1.06), 0.9, (0.86, 0.9, 0.95), 0.25, 0.35, 14.0, 2.0),
    Condition.SUNNY: Lighting(1.18, (1.08, 1.0, 0.88), 1.25, (1.0, 0.98, 0.9), 0.8, 0.2, 18.0, 1.5),
    Condition.NIGHT: Lighting(0.5, (1.12, 0.96, 0.72), 1.1, (0.04, 0.05, 0.1), 0.0, 1.0, 6.0, 6.0),
}


@dataclasses.dataclass(frozen=True)
class SceneObject:
    """An object (COCO class) standing in a room, drawn as a billboard facing the camera."""

    category: str  # COCO class name, e.g. "refrigerator"
    x_m: float  # floor-plan frame
    y_m: float
    z0_m: float  # bottom above the floor
    z1_m: float  # top above the floor
    width_m: float
    rgb: tuple[float, float, float]  # base colour in [0, 1]
    shape: Shape
    room: str  # place name of the room holding it


@dataclasses.dataclass(frozen=True)
class RoomLook:
    """The appearance of one room instance (colours in [0, 1], patterns as small integers)."""

    wall_rgb: tuple[float, float, float]
    floor_rgb: tuple[float, float, float]
    ceiling_rgb: tuple[float, float, float]
    furniture_rgb: tuple[float, float, float]
    accent_rgb: tuple[float, float, float]
    floor_pattern: int  # 0 carpet, 1 tiles, 2 planks, 3 checker
    wall_pattern: int  # 0 plain, 1 panels, 2 dado, 3 tiles
    period_m: float  # pattern period along the wall and floor
    poster_rate: float  # fraction of wall bays that hold a picture
    key: int  # seed of this instance's pseudo-random details


#: Per category: wall, floor, ceiling, furniture, accent colour; floor and wall patterns; pictures per bay.
CATEGORY_STYLE: dict[str, tuple] = {
    "CR": ((0.78, 0.76, 0.70), (0.45, 0.42, 0.38), (0.90, 0.90, 0.88), (0.50, 0.45, 0.40), (0.70, 0.25, 0.20),
           1, 2, 1.6, 0.30),
    "1PO": ((0.86, 0.84, 0.74), (0.32, 0.36, 0.48), (0.94, 0.94, 0.92), (0.62, 0.46, 0.30), (0.25, 0.40, 0.65),
            0, 0, 1.2, 0.35),
    "2PO": ((0.80, 0.86, 0.80), (0.40, 0.34, 0.30), (0.93, 0.93, 0.90), (0.70, 0.58, 0.40), (0.65, 0.30, 0.45),
            0, 1, 1.1, 0.30),
    "LO": ((0.82, 0.80, 0.86), (0.36, 0.40, 0.36), (0.93, 0.93, 0.93), (0.55, 0.50, 0.46), (0.30, 0.55, 0.35),
           0, 1, 1.3, 0.30),
    "KT": ((0.92, 0.86, 0.62), (0.70, 0.68, 0.62), (0.95, 0.95, 0.92), (0.88, 0.88, 0.86), (0.80, 0.45, 0.15),
           3, 3, 0.3, 0.10),
    "TL": ((0.70, 0.84, 0.90), (0.74, 0.76, 0.78), (0.96, 0.96, 0.96), (0.92, 0.92, 0.94), (0.20, 0.45, 0.70),
           3, 3, 0.2, 0.0),
    "PA": ((0.74, 0.74, 0.80), (0.48, 0.48, 0.50), (0.92, 0.92, 0.92), (0.35, 0.36, 0.40), (0.85, 0.75, 0.20),
           1, 0, 0.9, 0.15),
    "ST": ((0.66, 0.66, 0.64), (0.55, 0.55, 0.55), (0.85, 0.85, 0.85), (0.50, 0.50, 0.52), (0.80, 0.80, 0.20),
           1, 2, 0.5, 0.0),
    "CNR": ((0.80, 0.72, 0.64), (0.30, 0.22, 0.20), (0.92, 0.90, 0.86), (0.45, 0.30, 0.20), (0.20, 0.30, 0.55),
            2, 1, 0.9, 0.45),
    "LAB": ((0.86, 0.88, 0.90), (0.58, 0.60, 0.56), (0.95, 0.95, 0.95), (0.60, 0.62, 0.66), (0.20, 0.60, 0.45),
            1, 0, 1.0, 0.20),
    "TR": ((0.76, 0.80, 0.84), (0.42, 0.45, 0.50), (0.92, 0.92, 0.92), (0.40, 0.42, 0.46), (0.55, 0.20, 0.20),
           1, 1, 1.0, 0.20),
    "RL": ((0.84, 0.82, 0.78), (0.50, 0.52, 0.50), (0.94, 0.94, 0.94), (0.40, 0.40, 0.44), (0.90, 0.45, 0.10),
           1, 0, 1.2, 0.25),
}
_DEFAULT_STYLE = ((0.72, 0.72, 0.72), (0.45, 0.45, 0.45), (0.88, 0.88, 0.88), (0.5, 0.5, 0.5), (0.5, 0.5, 0.5),
                  0, 0, 1.0, 0.1)

def stable_hash(*parts: object) -> int:
    """A 32-bit hash of ``parts`` that is the same in every process (unlike ``hash``)."""
    return zlib.crc32("\x1f".join(str(p) for p in parts).encode("utf-8"))


def room_look(category: str, instance: str, style_seed: int) -> RoomLook:
    """The look of room ``instance`` of ``category``: its category's style, varied per instance.

    Two rooms of a category share palette and patterns but differ in shade, pattern period and
    pictures, so they look alike but not the same.
    """
    wall, floor, ceiling, furniture, accent, floor_pattern, wall_pattern, period, posters = CATEGORY_STYLE.get(
        category, _DEFAULT_STYLE
    )
    key = stable_hash("look", style_seed, instance)
    rng = np.random.default_rng(key)

    def vary(rgb: tuple[float, float, float], amount: float) -> tuple[float, float, float]:
        shift = rng.uniform(-amount, amount, 3) + rng.uniform(-amount, amount)
        return tuple(float(v) for v in np.clip(np.asarray(rgb) + shift, 0.03, 0.97))  # type: ignore[return-value]

    return RoomLook(
        wall_rgb=vary(wall, 0.05),
        floor_rgb=vary(floor, 0.05),
        ceiling_rgb=vary(ceiling, 0.02),
        furniture_rgb=vary(furniture, 0.06),
        accent_rgb=vary(accent, 0.15),
        floor_pattern=int(floor_pattern),
        wall_pattern=int(wall_pattern),
        period_m=float(period * rng.uniform(0.8, 1.25)),
        poster_rate=float(np.clip(posters + rng.uniform(-0.1, 0.1), 0.0, 1.0)),
        key=int(key & 0x7FFFFFFF),
    )


@dataclasses.dataclass(frozen=True)
class Scene:
    """Everything the renderer needs, on one grid (``[iy, ix]``, row 0 the lowest y).

    ``material`` (NY, NX) uint8 :class:`Material`; ``top_m`` (NY, NX) float32 height of each solid's
    top; ``lintel`` (NY, NX) bool, doorway cells with a lintel above ``door_height_m``; ``room``
    (NY, NX) int16 index into ``looks`` (−1 outside every room). The grid is surrounded by walls.
    """

    resolution_m: float
    origin_m: tuple[float, float]  # floor-plan position of the lower-left corner of cell [0, 0]
    material: np.ndarray
    top_m: np.ndarray
    lintel: np.ndarray
    room: np.ndarray
    looks: tuple[RoomLook, ...]
    objects: tuple[SceneObject, ...] = ()
    wall_height_m: float = 2.6
    door_height_m: float = 2.05

    def __post_init__(self) -> None:
        shape = self.material.shape
        if self.material.ndim != 2 or self.material.dtype != np.uint8:
            raise ShapeError(f"Scene.material must be a 2-D uint8 grid, got {shape} {self.material.dtype}")
        for name in ("top_m", "lintel", "room"):
            if getattr(self, name).shape != shape:
                raise ShapeError(f"Scene.{name} must have shape {shape}, got {getattr(self, name).shape}")
        if self.resolution_m <= 0:
            raise ShapeError(f"Scene.resolution_m must be positive, got {self.resolution_m}")

    def cell_of(self, xy_map: np.ndarray) -> np.ndarray:
        """Floor-plan points (N, 2) → integer cells (N, 2) as (ix, iy), clipped to the grid."""
        xy_map = np.asarray(xy_map, float).reshape(-1, 2)
        ix = np.floor((xy_map[:, 0] - self.origin_m[0]) / self.resolution_m).astype(np.int64)
        iy = np.floor((xy_map[:, 1] - self.origin_m[1]) / self.resolution_m).astype(np.int64)
        ny, nx = self.material.shape
        return np.column_stack([np.clip(ix, 0, nx - 1), np.clip(iy, 0, ny - 1)])

    def is_free(self, xy_map: np.ndarray) -> np.ndarray:
        """Whether each floor-plan point (N, 2) lies in a free cell."""
        cells = self.cell_of(xy_map)
        return self.material[cells[:, 1], cells[:, 0]] == Material.FREE


@dataclasses.dataclass(frozen=True)
class Frame:
    """One rendered image (H, W, 3) uint8 RGB, the indices of the objects visible in it and how large they show.

    ``visible_area[i]`` is the share of the image that the bounding box of object ``visible[i]``'s drawn
    pixels covers (both parts of one that a panorama's seam splits): what a detector's box would say.
    """

    image: np.ndarray
    visible: tuple[int, ...]
    visible_area: tuple[float, ...] = ()
