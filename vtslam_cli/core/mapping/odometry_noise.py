"""How uncertain raw odometry is: the α that reproduce its own covariance, and a wheel robot's drift.

:func:`fit_motion_alpha` turns the odometry's reported covariance into the motion model's four α that
build-graph's dead reckoning uses; :class:`WheelDrift` is the covariance of the odometry's relative pose
between two frames under the wheel model of :mod:`vtslam_cli.core.simulation.odometry` (white noise per
metre and per radian, plus the wheel scale, wheel base and curvature errors a recording draws once).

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

from vtslam_cli.core.geometry import relative
from vtslam_cli.core.mapping.dead_reckoning import (
    DeadReckoning,
    MotionNoise,
    increment_covariance,
    increments,
    propagate,
)
from vtslam_cli.core.simulation.odometry import WheelNoise
from vtslam_cli.errors import ShapeError

__all__ = ["MIN_GROWTH", "WheelDrift", "fit_motion_alpha"]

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


class WheelDrift:
    """Covariance of raw wheel odometry's relative pose between any two of its frames, O(1) per query.

    The white part (forward distance noise per metre driven, heading noise per metre driven and per
    radian turned) propagates along the frames between the two; the systematic part (wheel scale, wheel
    base and curvature, one draw per recording) moves the relative pose to first order: a relative scale
    error stretches its translation, and a heading error added at a step turns everything after that step
    about the pose it reaches. Long stretches of travel are dominated by the systematic part, which a
    white-noise model (the α of :class:`~vtslam_cli.core.mapping.dead_reckoning.MotionNoise`) understates.

    Args:
        poses: (N, 3) raw odometry poses (x_m, y_m, theta_rad).
        noise: the wheel model's spreads (``smooth_sigma_s`` unused).
        systematic_cov: (3, 3) covariance of the scale, base and curvature errors left in ``poses``; None: the
            spreads of ``noise``, uncorrelated. Odometry a calibration corrected keeps less (see
            :func:`~vtslam_cli.core.mapping.graph_build.calibration.residual_covariance`).
    """

    def __init__(self, poses: np.ndarray, noise: WheelNoise, systematic_cov: np.ndarray | None = None) -> None:
        poses = np.asarray(poses, dtype=np.float64)
        if poses.ndim != 2 or poses.shape[1] != 3 or not np.isfinite(poses).all():
            raise ShapeError(f"poses must be finite (N, 3), got {poses.shape}")
        self.poses, self.noise = poses, noise
        if systematic_cov is None:
            systematic_cov = np.diag(np.square([noise.scale_sd, noise.base_sd, noise.curvature_sd_rad_m]))
        self.systematic_cov = np.asarray(systematic_cov, dtype=np.float64)
        if self.systematic_cov.shape != (3, 3) or not np.isfinite(self.systematic_cov).all():
            raise ShapeError(f"systematic_cov must be finite (3, 3), got {self.systematic_cov.shape}")
        inc = increments(poses) if len(poses) > 1 else np.zeros((0, 3))
        forward, turn = np.abs(inc[:, 0]), inc[:, 2]
        white = np.zeros((len(inc), 3, 3))
        white[:, 0, 0] = noise.trans_sd_sqrt_m**2 * forward
        white[:, 2, 2] = noise.heading_sd_sqrt_m**2 * forward + noise.turn_sd_sqrt_rad**2 * np.abs(turn)
        self._white = DeadReckoning(poses, white)
        # heading errors of step i (wheel base ∝ its turn, curvature ∝ its distance) pivot about pose i + 1
        weight = np.zeros((len(poses), 2))
        weight[1:, 0], weight[1:, 1] = turn, forward
        self._weight = np.cumsum(weight, axis=0)  # (N, 2): Σ weight over poses 1..j
        self._moment = np.cumsum(weight[:, :, None] * poses[:, None, :2], axis=0)  # (N, 2, 2): Σ weight·(x, y)

    def white_covariance(self, start: int, stop: int) -> np.ndarray:
        """The white part alone of :meth:`relative_covariance`: what no calibration of the wheels removes."""
        if not 0 <= start <= stop < len(self.poses):
            raise ShapeError(f"need 0 <= start <= stop < {len(self.poses)}, got {start}, {stop}")
        return self._white.relative_covariance(np.array([start]), np.array([stop]))[0]

    def relative_covariance(self, start: int, stop: int) -> np.ndarray:
        """Covariance (3, 3) of ``poses[start]⁻¹ ⊕ poses[stop]`` in the frame of ``poses[start]`` (start ≤ stop)."""
        if not 0 <= start <= stop < len(self.poses):
            raise ShapeError(f"need 0 <= start <= stop < {len(self.poses)}, got {start}, {stop}")
        return self.relative_covariances(np.array([start]), np.array([stop]))[0]

    def relative_covariances(self, start: np.ndarray, stop: np.ndarray) -> np.ndarray:
        """:meth:`relative_covariance` of many pairs at once: (Q, 3, 3) for ``start`` ≤ ``stop`` (Q,)."""
        cov = self._white.relative_covariance(start, stop)  # checks the pairs
        start, stop = np.atleast_1d(np.asarray(start, np.int64)), np.atleast_1d(np.asarray(stop, np.int64))
        weight = self._weight[stop] - self._weight[start]  # (Q, 2) base, curvature
        # Σ w·(p_stop − p_i): (Q, 2 weights, 2 coordinates)
        arm = weight[:, :, None] * self.poses[stop, None, :2] - (self._moment[stop] - self._moment[start])
        c, s = np.cos(self.poses[start, 2]), np.sin(self.poses[start, 2])
        to_start = np.stack([np.stack([c, s], axis=-1), np.stack([-s, c], axis=-1)], axis=1)  # (Q, 2, 2)
        perpendicular = np.stack([-arm[:, :, 1], arm[:, :, 0]], axis=-1)  # (Q, 2 weights, 2)
        jac = np.zeros((len(start), 3, 3))  # ∂(relative pose)/∂(scale, base, curvature)
        jac[:, :2, 0] = relative(self.poses[start], self.poses[stop])[:, :2]
        jac[:, :2, 1:] = np.einsum("qij,qkj->qik", to_start, perpendicular)
        jac[:, 2, 1:] = weight
        return cov + np.einsum("qij,jk,qlk->qil", jac, self.systematic_cov, jac)
