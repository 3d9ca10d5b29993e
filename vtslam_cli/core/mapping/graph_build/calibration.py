"""The odometry's systematic error, estimated from a map's own loop closures.

Wheel odometry drifts mostly by per-recording systematic errors: a wheel-scale error stretches every
distance, a wheel-base error scales every turn and a left/right wheel mismatch curves straight runs
(the realistic model of :mod:`vtslam_cli.core.simulation.odometry`). A pose graph with white odometry
noise cannot undo them: a closure corrects the loop it closes, but the trajectory outside it keeps
its drift, and on rendered COLD correct closures left the map worse than raw odometry in some draws
(Saarbrücken seq2 panoramic at 2x: node ATE 7.8 → 9.1 m; with the loop measurement replaced by the
ground truth still 7.8 → 8.8 m). Each accepted closure says that its two matched frames were taken
at one spot (turned by the compass's angle with panoramas), or where two perspective views placed
them. :func:`fit_calibration` finds the wheel-base and curvature errors that best make the
re-integrated odometry agree with that, under a prior on each; :func:`apply_calibration`
re-integrates the odometry with them. The wheel scale is left alone: shrinking the whole trajectory
towards a point puts every pair at one spot, so a closure cannot tell a scale error (on the bench's
10k-frame synthetic tour a fitted scale error went to −0.9995).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import least_squares

from vtslam_cli.core.geometry import relative, wrap_angle
from vtslam_cli.core.mapping.dead_reckoning import integrate
from vtslam_cli.errors import ShapeError

__all__ = ["Calibration", "apply_calibration", "fit_calibration", "residual_covariance"]


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Systematic odometry errors: relative turn error (wheel base), heading drift per metre (wheel mismatch).

    ``information`` (2, 2), where a fit made it: what the closures alone say about the two (the inverse of
    their covariance, the prior left out), so that how well the corrected odometry is known can be worked out
    under any prior (:func:`residual_covariance`)."""

    base: float
    curvature_rad_m: float
    information: np.ndarray | None = dataclasses.field(default=None, compare=False, repr=False)

    def as_tuple(self) -> tuple[float, float]:
        return (self.base, self.curvature_rad_m)


def apply_calibration(poses: np.ndarray, calibration: Calibration) -> np.ndarray:
    """Odometry poses (N, 3) re-integrated from the robot-frame steps of ``poses`` with the errors removed.

    Step k moves (dx, dy) in the robot's frame and turns dθ; the turn becomes dθ·(1 + base) +
    curvature·|step|, integrated from the first pose.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if len(poses) < 2:
        return poses.copy()
    inc = relative(poses[:-1], poses[1:])
    dist = np.hypot(inc[:, 0], inc[:, 1])
    corrected = inc.copy()
    corrected[:, 2] = inc[:, 2] * (1.0 + calibration.base) + calibration.curvature_rad_m * dist
    return integrate(poses[0], corrected)


def fit_calibration(poses: np.ndarray, pairs: np.ndarray, seen: np.ndarray,
                    prior: tuple[float, float], sigma_m: float, sigma_rad: float,
                    white_cov: np.ndarray | None = None) -> Calibration:
    """The systematic errors that best put each closure's newer frame where its closure measured it.

    A closure's misfit is weighed by how far its matched frames may lie apart (``sigma_m``, ``sigma_rad``)
    plus, with ``white_cov``, how far the odometry's white noise alone moves them: a loop that white noise
    explains says little about the wheels, and a fit that takes it all as a systematic error bends the map
    outside the loop (rendered part A at the protocol's α noise: 5 of 7 maps with only true closures ended
    above raw odometry, up to 1.64×).

    Args:
        poses: (N, 3) raw odometry.
        pairs: (L, 2) int frames (new, old) of each accepted closure.
        seen: (L, 3) the new frame's pose seen from the old one's: (0, 0, turn) where the closure took
            them from one spot (0 with a forward camera, the compass's turn with panoramas), or the
            offset two views measured.
        prior: standard deviations of base and curvature (rad/m) around 0.
        sigma_m, sigma_rad: how far (m, rad) the matched frames may lie from one spot.
        white_cov: (L, 3, 3) covariance of each closure's raw relative pose (new seen from old, in the old
            frame's axes) under the odometry's white noise; None weighs by ``sigma_m``, ``sigma_rad`` alone.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    seen = np.asarray(seen, dtype=np.float64).reshape(-1, 3)
    prior_sd = np.asarray(prior, dtype=np.float64)
    cov = np.broadcast_to(np.diag([sigma_m**2, sigma_m**2, sigma_rad**2]), (len(pairs), 3, 3)).copy()
    if white_cov is not None:
        white_cov = np.asarray(white_cov, dtype=np.float64)
        if white_cov.shape != cov.shape:
            raise ShapeError(f"white_cov must be ({len(pairs)}, 3, 3), got {white_cov.shape}")
        cov += white_cov
    whiten = np.linalg.inv(np.linalg.cholesky(cov))  # (L, 3, 3): r ↦ L⁻¹ r has unit covariance

    def residuals(p: np.ndarray) -> np.ndarray:
        fixed = apply_calibration(poses, Calibration(*p))
        rel = relative(fixed[pairs[:, 1]], fixed[pairs[:, 0]])  # (L, 3) new frame seen from old
        misfit = np.column_stack([rel[:, :2] - seen[:, :2], wrap_angle(rel[:, 2] - seen[:, 2])])
        return np.concatenate([np.einsum("lij,lj->li", whiten, misfit).ravel(), p / prior_sd])

    fit = least_squares(residuals, np.zeros(2))
    closures = fit.jac[:-2]  # the misfits' rows, whitened: the last two are the prior's
    return Calibration(*(float(v) for v in fit.x), information=closures.T @ closures)


def residual_covariance(calibration: Calibration, prior_sd: tuple[float, float]) -> np.ndarray:
    """(2, 2) covariance of the base and curvature errors left in odometry ``calibration`` corrected, where
    before it they spread by ``prior_sd``: the closures' information added to the prior's."""
    if calibration.information is None:
        raise ShapeError("the calibration carries no information: it was not fitted")
    prior = np.diag(1.0 / np.square(np.asarray(prior_sd, dtype=np.float64)))
    return np.linalg.inv(calibration.information + prior)
