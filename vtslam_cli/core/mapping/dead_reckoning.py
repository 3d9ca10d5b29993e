"""Dead reckoning: odometry increments → poses with covariance propagated through the motion model.

The motion model is the rotation–translation–rotation odometry model (Thrun, Burgard & Fox,
*Probabilistic Robotics*, §5.4): an increment is a turn ``rot1``, a straight move ``trans`` and a
turn ``rot2``, with variances

    var(rot1)  = α1·rot1² + α2·trans²
    var(trans) = α3·trans² + α4·(rot1² + rot2²)
    var(rot2)  = α1·rot2² + α2·trans²

Covariance propagates as Σₖ = Fₖ Σₖ₋₁ Fₖᵀ + Gₖ Qₖ Gₖᵀ with F = ∂(p ⊕ u)/∂p and G = ∂(p ⊕ u)/∂u.
Because the product F_k ⋯ F_{j+1} only depends on the displacement between poses j and k, the
recurrence has a closed form in cumulative sums, which :func:`propagate` evaluates for every frame
at once; :func:`propagate_sequential` is the plain recurrence it must agree with.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vtslam_cli.core.geometry import compose, relative, wrap_angle
from vtslam_cli.errors import ShapeError

__all__ = [
    "DeadReckoning",
    "MotionNoise",
    "compose_jacobians",
    "increment_covariance",
    "increments",
    "integrate",
    "propagate",
    "propagate_sequential",
    "relative_covariance",
    "rtr_from_increment",
]


@dataclasses.dataclass(frozen=True)
class MotionNoise:
    """Odometry noise: the four α of the rotation–translation–rotation model plus a variance floor.

    ``floor`` (m², m², rad²) keeps the increment covariance positive definite when the robot stands
    still; it is added to the (x, y, θ) covariance of every increment.
    """

    alpha: tuple[float, float, float, float] = (0.025, 0.005, 0.01, 0.0025)
    floor: tuple[float, float, float] = (1e-6, 1e-6, 1e-6)

    def __post_init__(self) -> None:
        if len(self.alpha) != 4 or any(a < 0 for a in self.alpha):
            raise ShapeError(f"MotionNoise.alpha must be four non-negative numbers, got {self.alpha}")
        if len(self.floor) != 3 or any(f < 0 for f in self.floor):
            raise ShapeError(f"MotionNoise.floor must be three non-negative numbers, got {self.floor}")


def _check_poses(poses: np.ndarray, name: str = "poses") -> np.ndarray:
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ShapeError(f"{name} must be (N, 3) (x_m, y_m, theta_rad), got {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise ShapeError(f"{name} holds NaN or infinite values")
    return poses


def increments(poses: np.ndarray) -> np.ndarray:
    """Robot-frame increments (N−1, 3) between consecutive poses (N, 3): uₖ = pₖ₋₁⁻¹ ⊕ pₖ."""
    poses = _check_poses(poses)
    return relative(poses[:-1], poses[1:]).reshape(-1, 3)


def rtr_from_increment(inc: np.ndarray, min_trans_m: float = 1e-6) -> np.ndarray:
    """(rot1, trans, rot2) (M, 3) of robot-frame increments (M, 3); a turn on the spot has rot1 = 0."""
    inc = np.asarray(inc, dtype=np.float64).reshape(-1, 3)
    trans = np.hypot(inc[:, 0], inc[:, 1])
    moving = trans > min_trans_m
    rot1 = np.where(moving, np.arctan2(inc[:, 1], inc[:, 0]), 0.0)
    rot2 = np.asarray(wrap_angle(inc[:, 2] - rot1))
    return np.column_stack([rot1, trans, rot2])


def increment_covariance(inc: np.ndarray, noise: MotionNoise) -> np.ndarray:
    """Covariance (M, 3, 3) of robot-frame increments (M, 3) under the motion model ``noise``."""
    rtr = rtr_from_increment(inc)
    rot1, trans, rot2 = rtr[:, 0], rtr[:, 1], rtr[:, 2]
    a1, a2, a3, a4 = noise.alpha
    var = np.column_stack([
        a1 * rot1**2 + a2 * trans**2,
        a3 * trans**2 + a4 * (rot1**2 + rot2**2),
        a1 * rot2**2 + a2 * trans**2,
    ])  # (M, 3) variances of rot1, trans, rot2
    c, s = np.cos(rot1), np.sin(rot1)
    jac = np.zeros((len(rtr), 3, 3))  # ∂(dx, dy, dθ)/∂(rot1, trans, rot2)
    jac[:, 0, 0], jac[:, 0, 1] = -trans * s, c
    jac[:, 1, 0], jac[:, 1, 1] = trans * c, s
    jac[:, 2, 0], jac[:, 2, 2] = 1.0, 1.0
    cov = np.einsum("mij,mj,mkj->mik", jac, var, jac)
    return cov + np.diag(noise.floor)[None]


def compose_jacobians(pose: np.ndarray, inc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians (…, 3, 3) of p ⊕ u with respect to the pose p and to the increment u."""
    pose, inc = np.asarray(pose, float), np.asarray(inc, float)
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    shape = np.broadcast_shapes(pose.shape[:-1], inc.shape[:-1])
    f = np.broadcast_to(np.eye(3), (*shape, 3, 3)).copy()
    f[..., 0, 2] = -s * inc[..., 0] - c * inc[..., 1]
    f[..., 1, 2] = c * inc[..., 0] - s * inc[..., 1]
    g = np.zeros((*shape, 3, 3))
    g[..., 0, 0], g[..., 0, 1] = c, -s
    g[..., 1, 0], g[..., 1, 1] = s, c
    g[..., 2, 2] = 1.0
    return f, g


def propagate_sequential(pose0: np.ndarray, inc: np.ndarray, inc_cov: np.ndarray,
                         cov0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The textbook recurrence, one step at a time: poses (M+1, 3) and covariances (M+1, 3, 3)."""
    inc = np.asarray(inc, float).reshape(-1, 3)
    poses = np.zeros((len(inc) + 1, 3))
    covs = np.zeros((len(inc) + 1, 3, 3))
    poses[0] = pose0
    covs[0] = np.zeros((3, 3)) if cov0 is None else cov0
    for k in range(len(inc)):
        f, g = compose_jacobians(poses[k], inc[k])
        poses[k + 1] = compose(poses[k], inc[k])
        covs[k + 1] = f @ covs[k] @ f.T + g @ inc_cov[k] @ g.T
    return poses, covs


def _world_noise(poses: np.ndarray, inc_cov: np.ndarray) -> np.ndarray:
    """Increment covariances rotated into the world frame at the pose they start from (M, 3, 3)."""
    c, s = np.cos(poses[:-1, 2]), np.sin(poses[:-1, 2])
    rot = np.zeros((len(c), 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1.0
    return rot @ inc_cov @ np.transpose(rot, (0, 2, 1))


class _CovarianceTables:
    """Cumulative sums that give Σ over any window of increments of A(p_stop − p_j) W_j A(·)ᵀ in O(1).

    With A(d) = I + b(d) e₃ᵀ and b(d) = (−d_y, d_x, 0), the product A W Aᵀ is quadratic in
    b_stop − b_j, so a window sum splits into prefix sums of W_j, W_j e₃, b_j (W_j e₃)ᵀ, W_j[2, 2],
    W_j[2, 2] b_j and W_j[2, 2] b_j b_jᵀ. Increment j (1-based) moves pose j−1 to pose j and its
    world-frame covariance is ``world_cov[j − 1]``.
    """

    def __init__(self, poses: np.ndarray, world_cov: np.ndarray) -> None:
        self.b = np.column_stack([-poses[:, 1], poses[:, 0], np.zeros(len(poses))])  # (N, 3)
        w = world_cov[:, :, 2]  # (M, 3) W e₃
        s = world_cov[:, 2, 2]  # (M,) e₃ᵀ W e₃
        bj = self.b[1:]  # (M, 3) b at the pose each increment ends in

        def csum(x: np.ndarray) -> np.ndarray:
            return np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)])

        self.sum_w_mat = csum(world_cov)
        self.sum_w = csum(w)
        self.sum_bw = csum(bj[:, :, None] * w[:, None, :])  # Σ b_j w_jᵀ
        self.sum_s = csum(s)
        self.sum_sb = csum(s[:, None] * bj)
        self.sum_sbb = csum(s[:, None, None] * bj[:, :, None] * bj[:, None, :])

    def window(self, start: np.ndarray, stop: np.ndarray) -> np.ndarray:
        """World-frame covariance (Q, 3, 3) of pose ``stop`` given pose ``start`` exactly known."""

        def win(table: np.ndarray) -> np.ndarray:
            return table[stop] - table[start]

        bk = self.b[stop]  # (Q, 3)
        w_tot, bw = win(self.sum_w), win(self.sum_bw)
        s_tot, sb, sbb = win(self.sum_s), win(self.sum_sb), win(self.sum_sbb)
        cross = bk[:, :, None] * w_tot[:, None, :] - bw  # Σ (b_k − b_j) w_jᵀ
        quad = (s_tot[:, None, None] * bk[:, :, None] * bk[:, None, :]
                - bk[:, :, None] * sb[:, None, :] - sb[:, :, None] * bk[:, None, :] + sbb)
        return win(self.sum_w_mat) + cross + np.transpose(cross, (0, 2, 1)) + quad


def propagate(pose0: np.ndarray, inc: np.ndarray, inc_cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Poses (M+1, 3) and world-frame covariances (M+1, 3, 3) after each increment, starting certain at ``pose0``.

    Equal to :func:`propagate_sequential` with ``cov0 = 0`` but vectorised over every frame.
    Args:
        pose0: (3,) start pose (x_m, y_m, theta_rad).
        inc: (M, 3) robot-frame increments.
        inc_cov: (M, 3, 3) their covariances (see :func:`increment_covariance`).
    """
    inc = np.asarray(inc, dtype=np.float64).reshape(-1, 3)
    inc_cov = np.asarray(inc_cov, dtype=np.float64)
    if inc_cov.shape != (len(inc), 3, 3):
        raise ShapeError(f"inc_cov must be ({len(inc)}, 3, 3), got {inc_cov.shape}")
    poses = integrate(np.asarray(pose0, float), inc)
    n = len(poses)
    covs = _CovarianceTables(poses, _world_noise(poses, inc_cov)).window(np.zeros(n, dtype=np.int64), np.arange(n))
    return poses, 0.5 * (covs + np.transpose(covs, (0, 2, 1)))


def integrate(pose0: np.ndarray, inc: np.ndarray) -> np.ndarray:
    """Compose increments (M, 3) onto ``pose0`` → (M+1, 3), vectorised through cumulative headings."""
    theta = pose0[2] + np.concatenate([[0.0], np.cumsum(inc[:, 2])])  # unwrapped heading at each pose
    c, s = np.cos(theta[:-1]), np.sin(theta[:-1])
    dx = c * inc[:, 0] - s * inc[:, 1]
    dy = s * inc[:, 0] + c * inc[:, 1]
    x = pose0[0] + np.concatenate([[0.0], np.cumsum(dx)])
    y = pose0[1] + np.concatenate([[0.0], np.cumsum(dy)])
    return np.column_stack([x, y, np.asarray(wrap_angle(theta))])


def _to_frame_of(poses: np.ndarray, start: np.ndarray, cov_world: np.ndarray) -> np.ndarray:
    c, s = np.cos(poses[start, 2]), np.sin(poses[start, 2])
    rot_t = np.zeros((len(start), 3, 3))  # Rᵀ of the start pose
    rot_t[:, 0, 0], rot_t[:, 0, 1], rot_t[:, 1, 0], rot_t[:, 1, 1], rot_t[:, 2, 2] = c, s, -s, c, 1.0
    cov = rot_t @ cov_world @ np.transpose(rot_t, (0, 2, 1))
    return 0.5 * (cov + np.transpose(cov, (0, 2, 1)))


def _check_pairs(start: np.ndarray, stop: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    start, stop = np.atleast_1d(np.asarray(start, dtype=np.int64)), np.atleast_1d(np.asarray(stop, dtype=np.int64))
    if start.shape != stop.shape or np.any(start > stop) or np.any(start < 0) or np.any(stop >= n):
        raise ShapeError(f"need 0 <= start <= stop < {n} pairwise, got start {start[:5]} stop {stop[:5]}")
    return start, stop


def relative_covariance(poses: np.ndarray, inc_cov: np.ndarray, start: np.ndarray, stop: np.ndarray) -> np.ndarray:
    """Covariance (Q, 3, 3) of the relative pose p_start⁻¹ ⊕ p_stop, in the frame of p_start.

    Only the increments between the two frames contribute (the relative motion does not depend on
    how uncertain p_start itself is), which is what an odometry factor between two places needs.
    For many queries on one recording, build a :class:`DeadReckoning` once instead.
    Args:
        poses: (N, 3) dead-reckoned poses (as from :func:`propagate`).
        inc_cov: (N−1, 3, 3) robot-frame increment covariances.
        start, stop: (Q,) pose indices with start ≤ stop.
    """
    return DeadReckoning(_check_poses(poses), np.asarray(inc_cov, float)).relative_covariance(start, stop)


class DeadReckoning:
    """Poses of one recording with O(1) covariance queries between any two frames.

    Args:
        poses: (N, 3) odometry poses (x_m, y_m, theta_rad) in the odometry frame.
        inc_cov: (N−1, 3, 3) covariance of each robot-frame increment.
    """

    def __init__(self, poses: np.ndarray, inc_cov: np.ndarray) -> None:
        self.poses = _check_poses(poses)
        inc_cov = np.asarray(inc_cov, dtype=np.float64)
        if inc_cov.shape != (max(len(self.poses) - 1, 0), 3, 3):
            raise ShapeError(f"inc_cov must be ({len(self.poses) - 1}, 3, 3), got {inc_cov.shape}")
        self.inc_cov = inc_cov
        self._tables = _CovarianceTables(self.poses, _world_noise(self.poses, inc_cov))

    @classmethod
    def from_odometry(cls, poses: np.ndarray, noise: MotionNoise) -> DeadReckoning:
        """Increment covariances from the motion model ``noise``."""
        return cls(poses, increment_covariance(increments(poses), noise))

    def world_covariance(self, frames: np.ndarray) -> np.ndarray:
        """Covariance (Q, 3, 3) of each frame's pose in the odometry frame, the first frame known exactly."""
        start, stop = _check_pairs(np.zeros(np.size(frames), dtype=np.int64), frames, len(self.poses))
        cov = self._tables.window(start, stop)
        return 0.5 * (cov + np.transpose(cov, (0, 2, 1)))

    def relative_covariance(self, start: np.ndarray, stop: np.ndarray) -> np.ndarray:
        """Covariance (Q, 3, 3) of p_start⁻¹ ⊕ p_stop in the frame of p_start."""
        start, stop = _check_pairs(start, stop, len(self.poses))
        return _to_frame_of(self.poses, start, self._tables.window(start, stop))
