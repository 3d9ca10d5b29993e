import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vtslam_cli.core.geometry import compose, relative
from vtslam_cli.core.simulation.odometry import DEFAULT_ALPHA, decompose, sample_odometry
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
