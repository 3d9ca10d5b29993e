"""The simulator's configuration and the pure pieces of a simulated sequence (names, labels, summary)."""

from __future__ import annotations

import dataclasses
import enum
from collections import Counter

import numpy as np

from vtslam_cli.core.simulation.render import Camera, Condition, Projection
from vtslam_cli.core.simulation.trajectory import Motion
from vtslam_cli.errors import ConfigError

__all__ = [
    "PANORAMA_KEYS",
    "Layout",
    "SimulateConfig",
    "SimulateSummary",
    "cold_image_name",
    "majority_places",
]


class Layout(str, enum.Enum):
    """Procedural floor-plan generators."""

    OFFICE = "office"


#: Keys of ``simulate`` that change no byte of a perspective sequence (left out of its manifest).
PANORAMA_KEYS = ("projection", "panorama_width", "panorama_height", "panorama_vfov_deg")


@dataclasses.dataclass(frozen=True)
class SimulateConfig:
    """Section ``simulate`` of the configuration (see ``configs/default.yaml`` for every key's meaning)."""

    layout: Layout = Layout.OFFICE
    seed: int = 0
    route_variant: int = 0
    condition: Condition = Condition.CLOUDY
    width: int = 320
    height: int = 240
    hfov_deg: float = 68.9
    projection: Projection = Projection.PERSPECTIVE
    panorama_width: int = 512
    panorama_height: int = 160
    panorama_vfov_deg: float = 90.0
    camera_height_m: float = 1.1
    wall_height_m: float = 2.6
    door_height_m: float = 2.05
    frames: int = 0
    rooms_min: int = 6
    rooms_max: int = 15
    corridors_max: int = 2
    revisits: int = 3
    speed_m_s: float = 0.3
    turn_rate_rad_s: float = 0.5
    rate_hz: float = 5.0
    motion_jitter: float = 0.1
    start_time_s: float = 1_200_000_000.0
    odometry_alpha: tuple[float, float, float, float] = (0.025, 0.005, 0.01, 0.0025)
    odometry_seed: int = 17
    noise_scale: float = 1.0
    grid_resolution_m: float = 0.05
    max_range_m: float = 30.0
    object_range_m: float = 7.0
    revisit_radius_m: float = 1.5
    revisit_min_path_m: float = 3.0
    jpeg_quality: int = 90
    workers: int = 2

    def __post_init__(self) -> None:
        if self.frames < 0 or self.frames == 1:  # one frame has no odometry step: no later stage could read it
            raise ConfigError(f"simulate.frames must be 0 (the whole route) or >= 2, got {self.frames}")
        if not 1 <= self.jpeg_quality <= 100:
            raise ConfigError(f"simulate.jpeg_quality must be within [1, 100], got {self.jpeg_quality}")
        if self.workers < 1:
            raise ConfigError(f"simulate.workers must be >= 1, got {self.workers}")
        if self.revisit_radius_m <= 0:
            raise ConfigError(f"simulate.revisit_radius_m must be positive, got {self.revisit_radius_m}")
        if min(self.panorama_width, self.panorama_height) < 8:
            raise ConfigError(f"simulate.panorama_width and panorama_height must be >= 8 px, "
                             f"got {self.panorama_width}×{self.panorama_height}")
        if not 10.0 <= self.panorama_vfov_deg <= 170.0:
            raise ConfigError(f"simulate.panorama_vfov_deg must be within [10, 170], got {self.panorama_vfov_deg}")

    @property
    def camera(self) -> Camera:
        """The camera: ``width``×``height`` perspective, or ``panorama_width``×``panorama_height`` panoramic."""
        if self.projection is Projection.PANORAMIC:
            return Camera(self.panorama_width, self.panorama_height, self.hfov_deg, self.camera_height_m,
                          Projection.PANORAMIC, self.panorama_vfov_deg)
        return Camera(self.width, self.height, self.hfov_deg, self.camera_height_m)

    @property
    def motion(self) -> Motion:
        return Motion(self.speed_m_s, self.turn_rate_rad_s, self.rate_hz, self.motion_jitter)


@dataclasses.dataclass(frozen=True)
class SimulateSummary:
    """What a simulated sequence holds."""

    frames: int
    duration_s: float
    path_length_m: float
    rooms: list[str]  # place names in order of first visit
    room_visits: int
    revisit_frames: int  # frames that see a place seen before (loop-closure truth not empty)
    objects: list[str]  # COCO classes seen at least once
    condition: str
    size: str  # "320x240"
    source: str  # "office seed 0" or the COLD sequence's name


def cold_image_name(timestamp_s: float, x_m: float, y_m: float, theta_rad: float) -> str:
    """COLD's image name ``t<sec>.<usec>_x<x>_y<y>_a<theta>.jpeg`` at micro precision."""
    return f"t{timestamp_s:.6f}_x{x_m:.6f}_y{y_m:.6f}_a{theta_rad:.6f}.jpeg"


def majority_places(outline_ids: list[str | None], labels: list[str | None]) -> dict[str, str]:
    """Outline id → the place label most frames inside it carry (ties: the alphabetically first)."""
    votes: dict[str, Counter] = {}
    for outline, label in zip(outline_ids, labels, strict=True):
        if outline is not None and label is not None:
            votes.setdefault(outline, Counter())[label] += 1
    return {k: sorted(c.items(), key=lambda kv: (-kv[1], kv[0]))[0][0] for k, c in votes.items()}


def path_length_m(xy: np.ndarray) -> float:
    """Length (m) of the polyline through points (N, 2)."""
    return float(np.linalg.norm(np.diff(np.asarray(xy, float), axis=0), axis=1).sum()) if len(xy) > 1 else 0.0
