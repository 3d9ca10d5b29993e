"""Simulated wheel odometry from ground truth: a realistic differential-drive model, and the protocol's.

Levels (``simulate.odometry_noise``, :class:`OdometryNoise`):

- ``realistic`` (default): what a real differential-drive robot's wheel odometry does against motion
  capture (public data set sousarbarb/optiodom: 171 runs, 649 m; over 1 m of travel 1.2 ± 1.2 % of the
  distance and 1.2 ± 1.2 °/m, over 10 m windows 0.95 ± 0.7 % and 0.6 ± 0.5 °/m). The ground-truth path is
  smoothed first (localisation jitter is not motion); each step is taken in the robot's own frame
  (forward, sideways, turn), so a backward step stays a backward step; a per-recording systematic error
  drawn once (wheel scale, wheel base, and a left/right wheel mismatch that curves a straight run) and
  white noise growing with the distance driven and the angle turned perturb it.
- ``2x``: every spread of ``realistic`` doubled.
- ``protocol``: the odometry motion model of Thrun, Burgard & Fox (ch. 5) on the raw ground truth, with
  α = (0.025, 0.005, 0.01, 0.0025) — the TopoSIGMA protocol on COLD, 4–8× noisier than a real robot.
- ``none``: the ground truth itself, moved to the start pose.

Nothing re-anchors the chain to ground truth, so drift accumulates as on a real robot.
"""

from __future__ import annotations

import dataclasses
import enum

import numpy as np
from scipy.ndimage import gaussian_filter1d

from vtslam_cli.core.geometry import wrap_angle
from vtslam_cli.errors import ShapeError

__all__ = [
    "DEFAULT_ALPHA",
    "REALISTIC",
    "OdometryNoise",
    "WheelNoise",
    "decompose",
    "relative_errors",
    "sample_odometry",
    "simulate_odometry",
    "smooth_path",
    "wheel_noise",
    "wheel_odometry",
]

DEFAULT_ALPHA = (0.025, 0.005, 0.01, 0.0025)


class OdometryNoise(str, enum.Enum):
    """How noisy simulated odometry is (see the module docstring)."""

    REALISTIC = "realistic"
    DOUBLE = "2x"
    PROTOCOL = "protocol"
    NONE = "none"


@dataclasses.dataclass(frozen=True)
class WheelNoise:
    """Spreads (standard deviations) of the realistic wheel-odometry model.

    Systematic, drawn once per recording: ``scale_sd`` relative error of the distance (wheel radius),
    ``base_sd`` relative error of the turn angle (wheel base), ``curvature_sd_rad_m`` heading drift per
    metre driven (left/right wheel mismatch). White, per step: ``trans_sd_sqrt_m`` distance noise
    (m per √m driven), ``heading_sd_sqrt_m`` heading noise (rad per √m driven), ``turn_sd_sqrt_rad``
    heading noise (rad per √rad turned).
    """

    scale_sd: float = 0.010
    base_sd: float = 0.027
    curvature_sd_rad_m: float = 0.009
    trans_sd_sqrt_m: float = 0.012
    heading_sd_sqrt_m: float = 0.014
    turn_sd_sqrt_rad: float = 0.008
    smooth_sigma_s: float = 0.5

    def scaled(self, factor: float) -> WheelNoise:
        """Every spread times ``factor`` (the smoothing unchanged)."""
        return WheelNoise(*(factor * getattr(self, f.name) for f in dataclasses.fields(self)
                            if f.name != "smooth_sigma_s"), smooth_sigma_s=self.smooth_sigma_s)


#: The calibrated realistic model (see ``tests/core/simulation/test_odometry.py`` for the figures it meets).
REALISTIC = WheelNoise()


def _check_poses(pose_gt: np.ndarray) -> np.ndarray:
    pose_gt = np.asarray(pose_gt, float)
    if pose_gt.ndim != 2 or pose_gt.shape[1] != 3:
        raise ShapeError(f"pose_gt must be (N, 3), got {pose_gt.shape}")
    if not np.isfinite(pose_gt).all():
        raise ShapeError("pose_gt must be finite")
    return pose_gt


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
    """Protocol odometry: noisy poses (N, 3) for ground-truth poses (N, 3), starting at ``start``.

    Variances per step: rot1 ← α1·rot1² + α2·trans², trans ← α3·trans² + α4·(rot1² + rot2²),
    rot2 ← α1·rot2² + α2·trans² (``sample_motion_model_odometry``). With α = 0 the odometry is the
    ground truth moved to ``start``.
    """
    pose_gt = _check_poses(pose_gt)
    if len(alpha) != 4 or any(a < 0 for a in alpha):
        raise ShapeError(f"alpha must be four non-negative numbers, got {alpha}")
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


def smooth_path(pose_gt: np.ndarray, timestamp_s: np.ndarray | None = None, sigma_s: float = 0.5) -> np.ndarray:
    """The ground-truth path (N, 3) smoothed by a Gaussian of ``sigma_s`` seconds (heading unwrapped first).

    Localisation jitter of a few centimetres between frames is not motion; the smoothed path is what the
    wheels drove. Without timestamps the frames are taken as 5 Hz.
    """
    pose_gt = _check_poses(pose_gt)
    if len(pose_gt) < 3 or sigma_s <= 0:
        return pose_gt.copy()
    if timestamp_s is None or len(timestamp_s) != len(pose_gt):
        period = 0.2
    else:
        steps = np.diff(np.asarray(timestamp_s, float))
        period = float(np.median(steps)) if len(steps) and np.median(steps) > 0 else 0.2
    sigma = sigma_s / period
    heading = np.unwrap(pose_gt[:, 2])
    out = np.column_stack([gaussian_filter1d(pose_gt[:, 0], sigma, mode="nearest"),
                           gaussian_filter1d(pose_gt[:, 1], sigma, mode="nearest"),
                           gaussian_filter1d(heading, sigma, mode="nearest")])
    out[:, 2] = wrap_angle(out[:, 2])
    return out


def _local_steps(pose: np.ndarray) -> np.ndarray:
    """Each step (N-1, 3) in the frame of the pose it starts from: forward, sideways, turn."""
    d = np.diff(pose[:, :2], axis=0)
    c, s = np.cos(pose[:-1, 2]), np.sin(pose[:-1, 2])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1],
                            wrap_angle(np.diff(pose[:, 2]))])


def _chain(steps: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Compose local steps (N-1, 3) from ``start`` into poses (N, 3)."""
    heading = start[2] + np.concatenate([[0.0], np.cumsum(steps[:, 2])])
    c, s = np.cos(heading[:-1]), np.sin(heading[:-1])
    out = np.empty((len(steps) + 1, 3))
    out[0] = start
    out[1:, 0] = start[0] + np.cumsum(c * steps[:, 0] - s * steps[:, 1])
    out[1:, 1] = start[1] + np.cumsum(s * steps[:, 0] + c * steps[:, 1])
    out[:, 2] = wrap_angle(heading)
    return out


def wheel_odometry(pose_gt: np.ndarray, timestamp_s: np.ndarray | None = None, *, noise: WheelNoise = REALISTIC,
                   seed: int = 17, start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Realistic wheel odometry (N, 3) for ground-truth poses (N, 3), starting at ``start``.

    The path is smoothed (:func:`smooth_path`); each step in the robot's frame (forward f, sideways l,
    turn ω) becomes ``k_s·f + n_f``, ``k_s·l``, ``k_b·ω + c·|f| + n_ω`` with k_s ~ N(1, scale_sd),
    k_b ~ N(1, base_sd), c ~ N(0, curvature_sd) drawn once, n_f ~ N(0, trans_sd²·|f|) and
    n_ω ~ N(0, heading_sd²·|f| + turn_sd²·|ω|) per step.
    """
    pose_gt = _check_poses(pose_gt)
    n = len(pose_gt)
    out = np.zeros((n, 3))
    if n == 0:
        return out
    out[0] = start
    if n == 1:
        return out
    steps = _local_steps(smooth_path(pose_gt, timestamp_s, noise.smooth_sigma_s))
    rng = np.random.default_rng(seed)
    scale, base, curvature = rng.standard_normal(3) * (noise.scale_sd, noise.base_sd, noise.curvature_sd_rad_m)
    white = rng.standard_normal((n - 1, 2))
    forward, turn = np.abs(steps[:, 0]), np.abs(steps[:, 2])
    noisy = np.column_stack([
        (1.0 + scale) * steps[:, 0] + white[:, 0] * noise.trans_sd_sqrt_m * np.sqrt(forward),
        (1.0 + scale) * steps[:, 1],
        (1.0 + base) * steps[:, 2] + curvature * forward
        + white[:, 1] * np.sqrt(noise.heading_sd_sqrt_m**2 * forward + noise.turn_sd_sqrt_rad**2 * turn),
    ])
    return _chain(noisy, np.asarray(start, float))


def simulate_odometry(pose_gt: np.ndarray, timestamp_s: np.ndarray | None, level: OdometryNoise, *, seed: int = 17,
                      alpha: tuple[float, float, float, float] = DEFAULT_ALPHA) -> np.ndarray:
    """Odometry (N, 3) from the origin at noise ``level`` (``alpha`` is the protocol's model)."""
    level = OdometryNoise(level)
    if level is OdometryNoise.PROTOCOL:
        return sample_odometry(pose_gt, alpha=alpha, seed=seed)
    if level is OdometryNoise.NONE:
        return sample_odometry(pose_gt, alpha=(0.0, 0.0, 0.0, 0.0), seed=seed)
    return wheel_odometry(pose_gt, timestamp_s, noise=wheel_noise(level), seed=seed)


def wheel_noise(level: OdometryNoise) -> WheelNoise:
    """The wheel model's spreads at a noise level: ``realistic``, every spread doubled at ``2x``, none at
    ``none``. The protocol's odometry is the motion model's α, not a wheel model."""
    factor = {OdometryNoise.REALISTIC: 1.0, OdometryNoise.DOUBLE: 2.0, OdometryNoise.NONE: 0.0}
    if level not in factor:
        raise ValueError(f"odometry noise {level.value} is not a wheel model")
    return REALISTIC.scaled(factor[level])


def relative_errors(odom: np.ndarray, reference: np.ndarray, window_m: float, *, stride: int = 5
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Odometry errors over windows of ``window_m`` of travel (along ``reference``, (N, 3)), as wheel
    odometry is benchmarked against motion capture.

    For every ``stride``-th start frame, the first later frame at least ``window_m`` further along the
    path ends the window; returns, both (W,), the error of the distance driven as a share of it
    (|odometry's path length − reference's| / reference's) and the error of the heading change per
    metre driven (rad/m).
    """
    odom, reference = np.asarray(odom, float), np.asarray(reference, float)

    def arc_of(p: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1))])

    arc, arc_odom = arc_of(reference), arc_of(odom)
    starts = np.arange(0, len(arc), max(1, stride))
    ends = np.searchsorted(arc, arc[starts] + window_m)
    keep = ends < len(arc)
    starts, ends = starts[keep], ends[keep]
    travelled = arc[ends] - arc[starts]
    distance = np.abs((arc_odom[ends] - arc_odom[starts]) - travelled) / travelled
    turned_odom = np.unwrap(odom[:, 2])
    turned_ref = np.unwrap(reference[:, 2])
    heading = np.abs((turned_odom[ends] - turned_odom[starts]) - (turned_ref[ends] - turned_ref[starts])) / travelled
    return distance, heading
