"""The odometry's own covariance → the motion model's four α that build-graph's dead reckoning uses.

A ``nav_msgs/Odometry`` message carries the covariance of its pose, which a wheel-odometry driver grows as
the robot moves. Build-graph propagates increment covariances from the rotation–translation–rotation model
(:class:`~vtslam_cli.core.mapping.dead_reckoning.MotionNoise`); the world-frame pose covariance it predicts is
linear in the four α. Fitting α ≥ 0 by non-negative least squares to the variances the odometry reports
(x, y and heading, each growth since the first frame) gives the model that reproduces the recording's
own uncertainty, so loop-closure gates and odometry factors weigh the robot's odometry as its driver does.

A covariance that does not grow (a driver that reports a constant, or zeros) says nothing about how the
error accumulates; the configured α stay then.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls

from vtslam_cli.core.mapping.dead_reckoning import MotionNoise, increment_covariance, increments, propagate
from vtslam_cli.errors import ShapeError

__all__ = ["MIN_GROWTH", "fit_motion_alpha"]

#: Below this growth (m², m², rad²) over the recording, the reported covariance is taken as constant.
MIN_GROWTH = (1e-6, 1e-6, 1e-8)


def fit_motion_alpha(poses: np.ndarray, variances: np.ndarray) -> tuple[float, float, float, float] | None:
    """Four α whose dead-reckoned pose variances best match the reported ones; None when they carry none.

    Args:
        poses: (N, 3) odometry poses (x_m, y_m, theta_rad), one per frame.
        variances: (N, 3) the odometry's reported variances of x (m²), y (m²) and heading (rad²) at each
            frame, in the odometry frame; NaN where a frame has none.
    Returns:
        (α1, α2, α3, α4) as in :class:`MotionNoise`, or None when a variance is missing or none of the three
        grows along the recording (then the reported covariance says nothing about accumulation).
    """
    poses = np.asarray(poses, dtype=np.float64)
    variances = np.asarray(variances, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 3 or variances.shape != poses.shape:
        raise ShapeError(f"poses and variances must both be (N, 3), got {poses.shape} and {variances.shape}")
    if len(poses) < 3 or not np.isfinite(variances).all() or not np.isfinite(poses).all():
        return None
    growth = variances - variances[0]
    grows = growth.max(axis=0) > np.asarray(MIN_GROWTH)
    if not grows.any():
        return None
    inc = increments(poses)
    basis = []
    for i in range(4):
        alpha = tuple(float(i == j) for j in range(4))
        unit = increment_covariance(inc, MotionNoise(alpha, floor=(0.0, 0.0, 0.0)))
        _, covs = propagate(poses[0], inc, unit)
        basis.append(np.diagonal(covs, axis1=1, axis2=2)[:, grows])  # (N, k) variances for α = eᵢ
    scale = growth[:, grows].max(axis=0)  # each quantity in its own units, so metres and radians weigh alike
    design = np.stack([(b / scale).ravel() for b in basis], axis=1)
    target = (growth[:, grows] / scale).ravel()
    alpha, _ = nnls(design, target)
    return (float(alpha[0]), float(alpha[1]), float(alpha[2]), float(alpha[3]))
