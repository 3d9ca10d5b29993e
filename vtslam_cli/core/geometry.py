"""Planar (SE(2)) geometry shared by every stage: the one home of pose and transform maths.

Two representations, one convention each: a *pose* is (x_m, y_m, theta_rad), composed with
:func:`compose` and :func:`relative`; a *transform* is (theta_rad, tx_m, ty_m) mapping p ↦ R(theta) p + t,
applied with :func:`apply_se2` (poses or points) and :func:`transform_points` (points, matrix form),
inverted with :func:`inverse_se2`, chained with :func:`compose_se2` and fitted to point pairs with
:func:`fit_se2` (weighted) or :func:`fit_se2_svd`.
"""

from __future__ import annotations

import math

import numpy as np

from vtslam_cli.errors import ShapeError

__all__ = [
    "apply_se2",
    "circular_mean",
    "compose",
    "compose_se2",
    "fit_se2",
    "fit_se2_svd",
    "inverse_se2",
    "pose_rotation",
    "relative",
    "transform_points",
    "unwrap_interp",
    "wrap_angle",
]


def wrap_angle(angle_rad: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles into (−π, π]; angles already inside come back bit-identical."""
    angle = np.asarray(angle_rad, dtype=float)
    inside = (angle > -np.pi) & (angle <= np.pi)
    wrapped = np.where(inside, angle, np.pi - np.mod(np.pi - angle, 2 * np.pi))
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def transform_points(transform: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Apply the transform (theta_rad, tx_m, ty_m) to points ``xy`` (N, 2) in matrix form, p' = p Rᵀ + t.

    :func:`apply_se2` computes the same map element by element; the two differ in the last bits, and the
    floor-plan frame, the map evaluation and the plots have always used this one.
    """
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ShapeError(f"xy must be (N, 2), got {xy.shape}")
    theta_rad, tx_m, ty_m = (float(v) for v in np.asarray(transform, dtype=float).reshape(3))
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


def circular_mean(theta_rad: np.ndarray, weights: np.ndarray | None = None) -> float:
    """Mean heading (rad, in (−π, π]) of angles on the circle: 179° and −179° average to 180°.

    When the angles cancel out (no mean direction) the first angle is returned.
    """
    theta = np.asarray(theta_rad, dtype=float).reshape(-1)
    if theta.size == 0:
        raise ShapeError("circular_mean needs at least one angle, got none")
    w = np.ones_like(theta) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    if w.shape != theta.shape:
        raise ShapeError(f"weights must have the shape of the angles {theta.shape}, got {w.shape}")
    s, c = float(np.sum(w * np.sin(theta))), float(np.sum(w * np.cos(theta)))
    if np.hypot(s, c) < 1e-9 * max(float(np.sum(np.abs(w))), 1.0):
        return float(wrap_angle(theta[0]))
    return float(wrap_angle(np.arctan2(s, c)))


def apply_se2(transform: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Apply (theta_rad, tx_m, ty_m) to poses (N, 3) or points (N, 2); returns a new array."""
    pose = np.asarray(pose, dtype=float)
    if pose.ndim != 2 or pose.shape[1] not in (2, 3):
        raise ShapeError(f"poses must be (N, 2) or (N, 3), got {pose.shape}")
    theta, tx, ty = (float(v) for v in np.asarray(transform, dtype=float).reshape(3))
    c, s = np.cos(theta), np.sin(theta)
    out = pose.copy()
    out[:, 0] = c * pose[:, 0] - s * pose[:, 1] + tx
    out[:, 1] = s * pose[:, 0] + c * pose[:, 1] + ty
    if pose.shape[1] == 3:
        out[:, 2] = wrap_angle(pose[:, 2] + theta)
    return out


def inverse_se2(transform: np.ndarray) -> np.ndarray:
    """(theta, tx, ty) of the inverse transform: p = R(−theta) (q − t)."""
    return _transform_of(relative(_pose_of(transform), np.zeros(3)))


def compose_se2(outer: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """(theta, tx, ty) of ``outer`` after ``inner``: p ↦ outer(inner(p))."""
    return _transform_of(compose(_pose_of(outer), _pose_of(inner)))


def _pose_of(transform: np.ndarray) -> np.ndarray:
    """A transform (theta, tx, ty) as the pose (x, y, theta) of the frame it maps onto."""
    theta, tx, ty = (float(v) for v in np.asarray(transform, dtype=float).reshape(3))
    return np.array([tx, ty, theta])


def _transform_of(pose: np.ndarray) -> np.ndarray:
    """The pose (x, y, theta) of a frame as the transform (theta, tx, ty) into it."""
    return np.array([float(pose[2]), float(pose[0]), float(pose[1])])


def fit_se2(src_xy: np.ndarray, dst_xy: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Least-squares SE(2) (theta_rad, tx_m, ty_m) with dst ≈ R src + t, for points (N, 2), N ≥ 2."""
    src, dst = np.asarray(src_xy, dtype=float), np.asarray(dst_xy, dtype=float)
    if src.ndim != 2 or src.shape[1] != 2 or src.shape != dst.shape or len(src) < 2:
        raise ShapeError(f"fit_se2 needs two (N, 2) point sets with N ≥ 2, got {src.shape} and {dst.shape}")
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    w = w / np.sum(w)
    src_mean, dst_mean = w @ src, w @ dst
    a, b = src - src_mean, dst - dst_mean
    cross = float(np.sum(w * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])))
    dot = float(np.sum(w * (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])))
    theta = float(np.arctan2(cross, dot))
    c, s = np.cos(theta), np.sin(theta)
    t = dst_mean - np.array([c * src_mean[0] - s * src_mean[1], s * src_mean[0] + c * src_mean[1]])
    return np.array([theta, t[0], t[1]])


def fit_se2_svd(src_xy: np.ndarray, dst_xy: np.ndarray) -> np.ndarray:
    """Least-squares (theta_rad, tx_m, ty_m) with dst ≈ R src + t by SVD (Umeyama, no scale), for points
    (N, 2), N ≥ 1.

    It agrees with :func:`fit_se2` to round-off (about 1e-14) but not bit for bit; the map evaluation and
    the plots have always used this one, so their figures stay as they were.
    """
    src, dst = np.asarray(src_xy, float), np.asarray(dst_xy, float)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 2 or len(src) < 1:
        raise ShapeError(f"fit_se2_svd needs two (N, 2) arrays with N >= 1, got {src.shape} and {dst.shape}")
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    cov = (dst - mu_d).T @ (src - mu_s)  # (2, 2)
    u, _, vt = np.linalg.svd(cov)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    rot = u @ np.diag([1.0, d]) @ vt
    theta = math.atan2(rot[1, 0], rot[0, 0])
    t = mu_d - rot @ mu_s
    return np.array([theta, float(t[0]), float(t[1])])


def unwrap_interp(t_query: np.ndarray, t_known: np.ndarray, pose_known: np.ndarray) -> np.ndarray:
    """Interpolate poses (M, 3) sampled at ``t_known`` to ``t_query``, headings through unwrapping."""
    if pose_known.ndim != 2 or pose_known.shape[1] != 3:
        raise ShapeError(f"poses must be (M, 3), got {pose_known.shape}")
    x = np.interp(t_query, t_known, pose_known[:, 0])
    y = np.interp(t_query, t_known, pose_known[:, 1])
    theta = wrap_angle(np.interp(t_query, t_known, np.unwrap(pose_known[:, 2])))
    return np.stack([x, y, np.asarray(theta)], axis=-1)
