"""The motion model's α fitted to an odometry's reported covariance; a wheel robot's drift between two frames."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vtslam_cli.core.geometry import relative
from vtslam_cli.core.mapping.dead_reckoning import MotionNoise, increment_covariance, increments, propagate
from vtslam_cli.core.mapping.odometry_noise import WheelDrift, fit_motion_alpha
from vtslam_cli.core.simulation.odometry import REALISTIC, WheelNoise, wheel_odometry
from vtslam_cli.errors import ShapeError


def _tour(n: int = 400, seed: int = 0) -> np.ndarray:
    """A wandering planar path: forward steps with turns, some on the spot."""
    rng = np.random.default_rng(seed)
    step = np.abs(rng.normal(0.05, 0.02, n - 1))
    turn = rng.normal(0.0, 0.08, n - 1)
    theta = np.concatenate([[0.0], np.cumsum(turn)])
    x = np.concatenate([[0.0], np.cumsum(step * np.cos(theta[:-1]))])
    y = np.concatenate([[0.0], np.cumsum(step * np.sin(theta[:-1]))])
    return np.column_stack([x, y, theta])


def _reported(poses: np.ndarray, alpha: tuple[float, float, float, float]) -> np.ndarray:
    """The variances a driver following the α model would report, from a nonzero start."""
    inc = increments(poses)
    _, covs = propagate(poses[0], inc, increment_covariance(inc, MotionNoise(alpha, floor=(0.0, 0.0, 0.0))))
    return np.diagonal(covs, axis1=1, axis2=2) + np.array([0.01, 0.01, 0.001])


@settings(max_examples=20, deadline=None)
@given(alpha=st.tuples(*[st.floats(1e-4, 0.05)] * 4), seed=st.integers(0, 1000))
def test_recovers_the_alpha_a_driver_reports_with(alpha: tuple[float, float, float, float], seed: int) -> None:
    poses = _tour(seed=seed)
    fitted = fit_motion_alpha(poses, _reported(poses, alpha))
    assert fitted is not None
    # the predicted variances match, whatever trade-off between α the path leaves undetermined
    assert np.allclose(_reported(poses, fitted), _reported(poses, alpha), rtol=1e-3, atol=1e-9)


def test_constant_or_missing_covariance_keeps_the_configured_alpha() -> None:
    poses = _tour()
    assert fit_motion_alpha(poses, np.full((len(poses), 3), 0.05)) is None
    missing = _reported(poses, (0.01, 0.01, 0.01, 0.01))
    missing[5, 1] = np.nan
    assert fit_motion_alpha(poses, missing) is None


def test_shapes_are_checked() -> None:
    with pytest.raises(ShapeError):
        fit_motion_alpha(np.zeros((5, 3)), np.zeros((4, 3)))


class TestWheelDrift:
    """The first-order covariance of the wheel model's relative pose agrees with the model's own draws."""

    @pytest.mark.parametrize(("start", "stop"), [(50, 150), (20, 380), (0, 399)])
    def test_matches_the_spread_of_simulated_odometry(self, start: int, stop: int) -> None:
        truth = _tour()
        noise = WheelNoise(smooth_sigma_s=0.0)  # the path is taken as it is, so the draws spread about it
        draws = np.array([relative(*wheel_odometry(truth, noise=noise, seed=seed)[[start, stop]])
                          for seed in range(600)])
        predicted = WheelDrift(truth, noise).relative_covariance(start, stop)
        np.testing.assert_allclose(np.sqrt(np.diag(predicted)), draws.std(axis=0), rtol=0.15)
        np.testing.assert_allclose(draws.mean(axis=0), relative(truth[start], truth[stop]),
                                   atol=3 * float(np.sqrt(np.diag(predicted)).max()) / np.sqrt(600))

    def test_long_stretches_drift_more_than_white_noise_says(self) -> None:
        truth = _tour()
        white = WheelNoise(scale_sd=0.0, base_sd=0.0, curvature_sd_rad_m=0.0)
        full, white_only = WheelDrift(truth, REALISTIC), WheelDrift(truth, white)
        assert np.trace(full.relative_covariance(0, 399)[:2, :2]) > 3 * np.trace(
            white_only.relative_covariance(0, 399)[:2, :2])
        np.testing.assert_allclose(full.relative_covariance(7, 7), np.zeros((3, 3)), atol=1e-12)

    def test_systematic_errors_a_calibration_fixed_drift_no_more(self) -> None:
        truth = _tour()
        spreads = np.diag(np.square([REALISTIC.scale_sd, REALISTIC.base_sd, REALISTIC.curvature_sd_rad_m]))
        np.testing.assert_allclose(WheelDrift(truth, REALISTIC, spreads).relative_covariance(0, 399),
                                   WheelDrift(truth, REALISTIC).relative_covariance(0, 399))
        white = WheelNoise(scale_sd=0.0, base_sd=0.0, curvature_sd_rad_m=0.0)
        np.testing.assert_allclose(WheelDrift(truth, REALISTIC, np.zeros((3, 3))).relative_covariance(0, 399),
                                   WheelDrift(truth, white).relative_covariance(0, 399))
        with pytest.raises(ShapeError, match="systematic_cov"):
            WheelDrift(truth, REALISTIC, np.eye(2))

    def test_many_pairs_at_once_are_the_pairs_one_by_one(self) -> None:
        drift = WheelDrift(_tour(), REALISTIC)
        start, stop = np.array([0, 20, 7, 150]), np.array([399, 380, 7, 151])
        np.testing.assert_allclose(drift.relative_covariances(start, stop),
                                   [drift.relative_covariance(a, b) for a, b in zip(start, stop, strict=True)])

    def test_exact_odometry_does_not_drift(self) -> None:
        np.testing.assert_array_equal(WheelDrift(_tour(), REALISTIC.scaled(0.0)).relative_covariance(0, 399),
                                      np.zeros((3, 3)))

    def test_pairs_out_of_order_are_refused(self) -> None:
        drift = WheelDrift(_tour(), REALISTIC)
        with pytest.raises(ShapeError, match="start <= stop"):
            drift.relative_covariance(10, 5)
        with pytest.raises(ShapeError, match="finite"):
            WheelDrift(np.full((3, 3), np.nan), REALISTIC)
