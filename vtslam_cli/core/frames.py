"""The frames of one recording as arrays: what every later stage consumes."""

from __future__ import annotations

import dataclasses

import numpy as np

from vtslam_cli.core.places import room_visits
from vtslam_cli.errors import ShapeError

__all__ = ["Frames", "FramesSummary", "summarise"]


@dataclasses.dataclass(frozen=True)
class Frames:
    """One row per camera frame, in time order.

    Poses are (N, 3) arrays of (x_m, y_m, theta_rad), NaN where the dataset has none. ``gt`` is the
    ground-truth pose in the dataset's trajectory frame; ``odom`` the wheel-odometry pose in its own
    frame (starting wherever the odometry started).
    """

    sequence: str
    timestamp_s: np.ndarray  # (N,) float64, strictly increasing
    image_name: list[str]  # (N,)
    image_path: list[str | None]  # (N,) absolute, None when the dataset has no images
    pose_gt: np.ndarray  # (N, 3) float64
    pose_odom: np.ndarray  # (N, 3) float64
    room: list[str | None]  # (N,) room instance, e.g. "1PO-A"
    category: list[str | None]  # (N,) room category, e.g. "1PO"
    in_doorway: np.ndarray | None = None  # (N,) bool, from a simulator's ground truth
    visible_objects: list[list[str]] | None = None  # (N,) COCO classes visible, from a simulator
    #: (N, 3) variances of odom x (m²), y (m²), theta (rad²) as the odometry reported them (a bag's
    #: nav_msgs/Odometry covariance), None when the dataset gives none
    odom_variance: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.timestamp_s)
        for name in ("image_name", "image_path", "room", "category"):
            if len(getattr(self, name)) != n:
                raise ShapeError(f"Frames.{name} has {len(getattr(self, name))} entries, expected {n}")
        for name in ("pose_gt", "pose_odom"):
            arr = getattr(self, name)
            if arr.shape != (n, 3):
                raise ShapeError(f"Frames.{name} must be ({n}, 3), got {arr.shape}")
        if self.odom_variance is not None and self.odom_variance.shape != (n, 3):
            raise ShapeError(f"Frames.odom_variance must be ({n}, 3), got {self.odom_variance.shape}")
        if n > 1 and not np.all(np.diff(self.timestamp_s) > 0):
            raise ShapeError("Frames.timestamp_s must be strictly increasing")

    def __len__(self) -> int:
        return len(self.timestamp_s)

    @property
    def has_gt(self) -> bool:
        return bool(len(self)) and bool(np.isfinite(self.pose_gt).all())

    @property
    def has_odometry(self) -> bool:
        return bool(len(self)) and bool(np.isfinite(self.pose_odom).all())

    @property
    def has_images(self) -> bool:
        return bool(len(self)) and all(p is not None for p in self.image_path)

    @property
    def has_labels(self) -> bool:
        return bool(len(self)) and all(r is not None for r in self.room)


@dataclasses.dataclass(frozen=True)
class FramesSummary:
    """What a person wants to know about a recording at a glance."""

    frames: int
    duration_s: float
    path_length_m: float | None
    rooms_visited: list[str]
    room_visits: int
    has_images: bool
    has_odometry: bool


def summarise(frames: Frames) -> FramesSummary:
    """Frames, duration, ground-truth path length and rooms in order of first visit."""
    n = len(frames)
    duration = float(frames.timestamp_s[-1] - frames.timestamp_s[0]) if n > 1 else 0.0
    poses = frames.pose_gt if frames.has_gt else frames.pose_odom if frames.has_odometry else None
    length = None
    if poses is not None and n > 1:
        length = float(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1).sum())
    rooms, visits = room_visits(frames.room)
    return FramesSummary(n, duration, length, rooms, visits, frames.has_images, frames.has_odometry)
