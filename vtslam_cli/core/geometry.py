"""Planar (SE(2)) geometry helpers shared by every stage."""

from __future__ import annotations

import numpy as np

from vtslam_cli.errors import ShapeError

__all__ = ["compose", "pose_rotation", "relative", "se2_apply", "unwrap_interp", "wrap_angle"]


def wrap_angle(angle_rad: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles into (−π, π]; angles already inside come back bit-identical."""
    angle = np.asarray(angle_rad, dtype=float)
    inside = (angle > -np.pi) & (angle <= np.pi)
    wrapped = np.where(inside, angle, np.pi - np.mod(np.pi - angle, 2 * np.pi))
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def se2_apply(theta_rad: float, tx_m: float, ty_m: float, xy: np.ndarray) -> np.ndarray:
    """Apply p' = R(theta) p + t to points ``xy`` (N, 2)."""
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ShapeError(f"xy must be (N, 2), got {xy.shape}")
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    rot = np.array([[c, -s], [s, c]])
    return xy @ rot.T + np.array([tx_m, ty_m])


def pose_rotation(theta_rad: float) -> np.ndarray:
    """(3, 3) rotation by ``theta_rad`` of a pose (x, y, theta) or of its covariance (R Σ Rᵀ): x and y turn,
    theta stays."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def compose(pose_a: np.ndarray, pose_b: np.ndarray) -> np.ndarray:
    """a ⊕ b for poses (..., 3) as (x, y, theta)."""
    pose_a, pose_b = np.asarray(pose_a, float), np.asarray(pose_b, float)
    c, s = np.cos(pose_a[..., 2]), np.sin(pose_a[..., 2])
    x = pose_a[..., 0] + c * pose_b[..., 0] - s * pose_b[..., 1]
    y = pose_a[..., 1] + s * pose_b[..., 0] + c * pose_b[..., 1]
    return np.stack([x, y, wrap_angle(pose_a[..., 2] + pose_b[..., 2])], axis=-1)


def relative(pose_a: np.ndarray, pose_b: np.ndarray) -> np.ndarray:
    """a⁻¹ ⊕ b: pose of b in the frame of a, for poses (..., 3)."""
    pose_a, pose_b = np.asarray(pose_a, float), np.asarray(pose_b, float)
    dx, dy = pose_b[..., 0] - pose_a[..., 0], pose_b[..., 1] - pose_a[..., 1]
    c, s = np.cos(pose_a[..., 2]), np.sin(pose_a[..., 2])
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(pose_b[..., 2] - pose_a[..., 2])], axis=-1)


def unwrap_interp(t_query: np.ndarray, t_known: np.ndarray, pose_known: np.ndarray) -> np.ndarray:
    """Interpolate poses (M, 3) sampled at ``t_known`` to ``t_query``, headings through unwrapping."""
    if pose_known.ndim != 2 or pose_known.shape[1] != 3:
        raise ShapeError(f"poses must be (M, 3), got {pose_known.shape}")
    x = np.interp(t_query, t_known, pose_known[:, 0])
    y = np.interp(t_query, t_known, pose_known[:, 1])
    theta = wrap_angle(np.interp(t_query, t_known, np.unwrap(pose_known[:, 2])))
    return np.stack([x, y, np.asarray(theta)], axis=-1)
