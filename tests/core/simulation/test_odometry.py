import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vtslam_cli.core.geometry import compose, relative
from vtslam_cli.core.simulation.odometry import (
    DEFAULT_ALPHA,
    REALISTIC,
    OdometryNoise,
    WheelNoise,
    decompose,
    relative_errors,
    sample_odometry,
    simulate_odometry,
    smooth_path,
    wheel_noise,
    wheel_odometry,
)
from vtslam_cli.errors import ShapeError


def square_path(n_laps: int = 3, side_m: float = 4.0, step_m: float = 0.06) -> np.ndarray:
    """Drive a square: straight legs at 0.06 m per frame, 90° turns on the spot."""
    poses = [np.zeros(3)]
    for _ in range(n_laps * 4):
        for _ in range(int(side_m / step_m)):
            poses.append(compose(poses[-1], np.array([step_m, 0.0, 0.0])))
        for _ in range(10):
            poses.append(compose(poses[-1], np.array([0.0, 0.0, math.pi / 20])))
    return np.array(poses)


def test_defaults_are_the_toposigma_protocol() -> None:
    assert DEFAULT_ALPHA == (0.025, 0.005, 0.01, 0.0025)
    gt = square_path(1)
    assert np.array_equal(sample_odometry(gt), sample_odometry(gt, alpha=DEFAULT_ALPHA, seed=17))
    assert not np.array_equal(sample_odometry(gt, seed=17), sample_odometry(gt, seed=18))


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-1, 1)), min_size=2, max_size=30),
       st.floats(-10, 10), st.floats(-10, 10), st.floats(-3, 3))
def test_noise_free_odometry_is_ground_truth_seen_from_the_start(steps: list, x: float, y: float, a: float) -> None:
    gt = [np.array([x, y, a])]
    for step in steps:
        gt.append(compose(gt[-1], np.array(step)))
    gt = np.array(gt)
    odom = sample_odometry(gt, alpha=(0.0, 0.0, 0.0, 0.0))
    expected = relative(np.broadcast_to(gt[0], gt.shape), gt)
    np.testing.assert_allclose(odom[:, :2], expected[:, :2], atol=1e-5)  # steps under 1 µm keep their heading
    np.testing.assert_allclose(np.cos(odom[:, 2] - expected[:, 2]), 1.0, atol=1e-9)


def test_decompose_rotation_translation_rotation() -> None:
    a = np.array([[1.0, 2.0, 0.5]])
    b = np.array([[1.0 + math.cos(1.0), 2.0 + math.sin(1.0), 2.0]])
    rot1, trans, rot2 = decompose(a, b)[0]
    assert math.isclose(rot1, 0.5) and math.isclose(trans, 1.0) and math.isclose(rot2, 1.0)
    assert decompose(a, a + np.array([[0.0, 0.0, 0.3]]))[0].tolist() == pytest.approx([0.0, 0.0, 0.3])


def test_translation_noise_has_the_model_variance() -> None:
    # many independent straight steps of 0.1 m: trans noise variance = α3 · 0.01
    gt = np.zeros((20001, 3))
    gt[:, 0] = 0.1 * np.arange(20001)
    odom = sample_odometry(gt, alpha=(0.0, 0.0, 0.04, 0.0), seed=3)
    trans = np.linalg.norm(np.diff(odom[:, :2], axis=0), axis=1)
    assert math.isclose(trans.var(), 0.04 * 0.01, rel_tol=0.05)
    assert math.isclose(trans.mean(), 0.1, rel_tol=0.01)


def test_drift_accumulates() -> None:
    gt = square_path(3)
    errors = []
    for seed in range(20):
        odom = sample_odometry(gt, seed=seed)
        aligned = relative(np.broadcast_to(gt[0], gt.shape), gt)
        errors.append(np.linalg.norm(odom[:, :2] - aligned[:, :2], axis=1))
    mean_error = np.mean(errors, axis=0)
    quarter = len(gt) // 4
    assert mean_error[quarter] < mean_error[2 * quarter] < mean_error[-1]
    assert mean_error[-1] > 0.2  # metres after 48 m of driving: no re-anchoring


@pytest.mark.parametrize("poses", [np.zeros((5, 2)), np.full((3, 3), np.nan)])
def test_rejects_bad_input(poses: np.ndarray) -> None:
    with pytest.raises(ShapeError):
        sample_odometry(poses)


def test_rejects_negative_alpha() -> None:
    with pytest.raises(ShapeError, match="alpha"):
        sample_odometry(np.zeros((3, 3)), alpha=(0.1, -0.1, 0.0, 0.0))


def test_a_backward_step_stays_a_backward_step() -> None:
    """A 17 mm backward jitter is 17 mm back, not a half-turn (the textbook model turns first)."""
    gt = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.183, 0.0, 0.0], [0.4, 0.0, 0.0]])
    odom = wheel_odometry(gt, noise=WheelNoise(0, 0, 0, 0, 0, 0, smooth_sigma_s=0.0))
    np.testing.assert_allclose(odom, gt, atol=1e-12)
    noisy = wheel_odometry(gt, seed=4)
    assert np.abs(noisy[:, 2]).max() < 0.05  # no half-turn anywhere
    assert abs(decompose(gt[1:2], gt[2:3])[0, 0]) == pytest.approx(math.pi)  # the protocol's model: a half-turn


def test_smoothing_removes_jitter_not_motion() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(500) * 0.2
    gt = np.column_stack([0.06 * np.arange(500), np.zeros(500), np.zeros(500)])
    jittered = gt + np.column_stack([rng.normal(0, 0.01, 500), rng.normal(0, 0.01, 500), np.zeros(500)])
    smooth = smooth_path(jittered, t)
    assert np.abs(smooth[20:-20, :2] - gt[20:-20, :2]).max() < 0.015  # the jitter: 0.01 m per frame
    assert np.linalg.norm(np.diff(smooth[:, :2], axis=0), axis=1).sum() < 1.02 * 0.06 * 499


def test_levels() -> None:
    gt = square_path(1)
    t = np.arange(len(gt)) * 0.2
    none = simulate_odometry(gt, t, OdometryNoise.NONE)
    np.testing.assert_allclose(none, sample_odometry(gt, alpha=(0, 0, 0, 0)))
    np.testing.assert_array_equal(simulate_odometry(gt, t, OdometryNoise.PROTOCOL, seed=17), sample_odometry(gt))
    realistic = simulate_odometry(gt, t, "realistic", seed=5)
    np.testing.assert_array_equal(realistic, wheel_odometry(gt, t, seed=5))
    double = simulate_odometry(gt, t, "2x", seed=5)
    np.testing.assert_array_equal(double, wheel_odometry(gt, t, noise=REALISTIC.scaled(2.0), seed=5))
    assert not np.array_equal(realistic, simulate_odometry(gt, t, "realistic", seed=6))


def _cold_routes(cold_dir) -> list[tuple[np.ndarray, np.ndarray]]:
    from vtslam_cli.io.datasets import read_dataset

    routes = []
    for folder in sorted(cold_dir.iterdir()):
        if (folder / "localization" / "places.lst").is_file():
            frames = read_dataset(folder)
            routes.append((frames.timestamp_s, frames.pose_gt))
    return routes


def _window_errors(routes, noise: WheelNoise, seeds: range) -> dict[float, tuple[np.ndarray, np.ndarray]]:
    out: dict[float, tuple[list, list]] = {1.0: ([], []), 10.0: ([], [])}
    for t, gt in routes:
        reference = smooth_path(gt, t, noise.smooth_sigma_s)
        for seed in seeds:
            odom = wheel_odometry(gt, t, noise=noise, seed=seed)
            for window, (dist, head) in out.items():
                d, h = relative_errors(odom, reference, window, stride=25)
                dist.append(d)
                head.append(h)
    return {w: (100 * np.concatenate(d), np.degrees(np.concatenate(h))) for w, (d, h) in out.items()}


def test_realistic_odometry_on_the_cold_routes_matches_real_wheel_odometry(cold_dir) -> None:
    """On the shared COLD routes, over 40 draws: the issue's figures of real differential-drive odometry against
    motion capture (optiodom): over 1 m 1.2 ± 1.2 % of the distance and 1.2 ± 1.2 °/m, over 10 m 0.95 ± 0.7 %
    and 0.6 ± 0.5 °/m (measured: 1.23 ± 0.90 %, 1.18 ± 1.36 °/m; 0.90 ± 0.60 %, 0.57 ± 0.51 °/m). The
    means within 15 %, the spreads within 35 %; ``2x`` doubles them."""
    routes = _cold_routes(cold_dir)
    assert len(routes) == 6
    target = {1.0: (1.2, 1.2, 1.2, 1.2), 10.0: (0.95, 0.7, 0.6, 0.5)}
    errors = _window_errors(routes, REALISTIC, range(40))
    for window, (dist, head) in errors.items():
        got = (dist.mean(), dist.std(), head.mean(), head.std())
        for value, want, tol in zip(got, target[window], (0.15, 0.35, 0.15, 0.35), strict=True):
            assert abs(value - want) <= tol * want, (window, got)
    doubled = _window_errors(routes, REALISTIC.scaled(2.0), range(10))
    assert doubled[10.0][0].mean() > 1.6 * errors[10.0][0].mean()
    assert doubled[1.0][1].mean() > 1.6 * errors[1.0][1].mean()


def test_each_wheel_level_has_its_spreads() -> None:
    assert wheel_noise(OdometryNoise.REALISTIC) == REALISTIC
    assert wheel_noise(OdometryNoise.DOUBLE).base_sd == pytest.approx(2 * REALISTIC.base_sd)
    assert wheel_noise(OdometryNoise.NONE).curvature_sd_rad_m == 0.0
    with pytest.raises(ValueError, match="not a wheel model"):
        wheel_noise(OdometryNoise.PROTOCOL)
