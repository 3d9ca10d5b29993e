"""Wheel odometry from ground truth with the odometry motion model (Thrun, Burgard & Fox, ch. 5).

Each step between consecutive ground-truth poses is decomposed into a rotation, a translation and
a second rotation; each is perturbed with zero-mean Gaussian noise whose variance grows with the
motion (α1…α4), and the noisy steps are chained from the origin. Nothing re-anchors the chain to
ground truth, so drift accumulates as on a real robot. The defaults are the protocol of the
TopoSIGMA study on COLD: α = (0.025, 0.005, 0.01, 0.0025), seed 17.
"""

from __future__ import annotations

import numpy as np

from vtslam_cli.core.geometry import wrap_angle
from vtslam_cli.errors import ShapeError

__all__ = ["DEFAULT_ALPHA", "decompose", "sample_odometry"]

DEFAULT_ALPHA = (0.025, 0.005, 0.01, 0.0025)


def decompose(pose_a: np.ndarray, pose_b: np.ndarray, *, min_trans_m: float = 1e-6) -> np.ndarray:
    """(δrot1, δtrans, δrot2) (N, 3) of the steps a→b (poses (N, 3)); δrot1 = 0 when not translating."""
    pose_a, pose_b = np.asarray(pose_a, float), np.asarray(pose_b, float)
    dx, dy = pose_b[:, 0] - pose_a[:, 0], pose_b[:, 1] - pose_a[:, 1]
    trans = np.hypot(dx, dy)
    moving = trans > min_trans_m
    rot1 = np.where(moving, wrap_angle(np.arctan2(dy, dx) - pose_a[:, 2]), 0.0)
    rot2 = wrap_angle(pose_b[:, 2] - pose_a[:, 2] - rot1)
    return np.column_stack([rot1, trans, rot2])


def sample_odometry(pose_gt: np.ndarray, *, alpha: tuple[float, float, float, float] = DEFAULT_ALPHA,
                    seed: int = 17, start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Noisy odometry poses (N, 3) for ground-truth poses (N, 3), starting at ``start``.

    Variances per step: rot1 ← α1·rot1² + α2·trans², trans ← α3·trans² + α4·(rot1² + rot2²),
    rot2 ← α1·rot2² + α2·trans² (``sample_motion_model_odometry``). With α = 0 the odometry is the
    ground truth moved to ``start``.
    """
    pose_gt = np.asarray(pose_gt, float)
    if pose_gt.ndim != 2 or pose_gt.shape[1] != 3:
        raise ShapeError(f"pose_gt must be (N, 3), got {pose_gt.shape}")
    if len(alpha) != 4 or any(a < 0 for a in alpha):
        raise ShapeError(f"alpha must be four non-negative numbers, got {alpha}")
    if not np.isfinite(pose_gt).all():
        raise ShapeError("pose_gt must be finite")
    n = len(pose_gt)
    out = np.zeros((n, 3))
    if n == 0:
        return out
    out[0] = start
    if n == 1:
        return out
    a1, a2, a3, a4 = alpha
    steps = decompose(pose_gt[:-1], pose_gt[1:])  # (N-1, 3)
    rot1, trans, rot2 = steps[:, 0], steps[:, 1], steps[:, 2]
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((n - 1, 3))
    rot1_hat = rot1 - noise[:, 0] * np.sqrt(a1 * rot1**2 + a2 * trans**2)
    trans_hat = trans - noise[:, 1] * np.sqrt(a3 * trans**2 + a4 * (rot1**2 + rot2**2))
    rot2_hat = rot2 - noise[:, 2] * np.sqrt(a1 * rot2**2 + a2 * trans**2)
    # chain the noisy steps from the start (a cumulative sum of headings, then of displacements)
    heading_before = start[2] + np.concatenate([[0.0], np.cumsum(rot1_hat + rot2_hat)[:-1]])
    direction = heading_before + rot1_hat
    out[1:, 0] = start[0] + np.cumsum(trans_hat * np.cos(direction))
    out[1:, 1] = start[1] + np.cumsum(trans_hat * np.sin(direction))
    out[1:, 2] = wrap_angle(heading_before + rot1_hat + rot2_hat)
    return out
