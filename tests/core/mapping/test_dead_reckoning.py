import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.support.graph_world import sample_odometry
from vtslam_cli.core.geometry import compose, wrap_angle
from vtslam_cli.core.mapping.dead_reckoning import (
    DeadReckoning,
    MotionNoise,
    compose_jacobians,
    increment_covariance,
    increments,
    propagate,
    propagate_sequential,
    relative_covariance,
    rtr_from_increment,
)
from vtslam_cli.errors import ShapeError


def random_increments(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0, 0.1, n), rng.normal(0, 0.01, n), rng.normal(0, 0.2, n)])


class TestPropagate:
    @settings(max_examples=25, deadline=None)
    @given(st.integers(0, 10_000), st.integers(1, 120), st.floats(-np.pi, np.pi))
    def test_closed_form_equals_recurrence(self, seed: int, n: int, heading: float) -> None:
        inc = random_increments(seed, n)
        cov = increment_covariance(inc, MotionNoise())
        start = np.array([1.0, -2.0, heading])
        poses, covs = propagate(start, inc, cov)
        poses_ref, covs_ref = propagate_sequential(start, inc, cov)
        np.testing.assert_allclose(poses[:, :2], poses_ref[:, :2], atol=1e-10)
        # headings compared on the circle: a start of -π comes back as its wrapped twin +π
        np.testing.assert_allclose(wrap_angle(poses[:, 2] - poses_ref[:, 2]), 0.0, atol=1e-10)
        np.testing.assert_allclose(covs, covs_ref, atol=1e-10 * max(1.0, np.abs(covs_ref).max()))

    @settings(max_examples=20, deadline=None)
    @given(st.integers(0, 10_000), st.integers(0, 40), st.integers(0, 40))
    def test_relative_covariance_is_the_window_alone(self, seed: int, a: int, length: int) -> None:
        inc = random_increments(seed, 100)
        cov = increment_covariance(inc, MotionNoise())
        poses, _ = propagate(np.zeros(3), inc, cov)
        b = a + length
        got = relative_covariance(poses, cov, np.array([a]), np.array([b]))[0]
        _, window = propagate_sequential(np.zeros(3), inc[a:b], cov[a:b])
        np.testing.assert_allclose(got, window[-1], atol=1e-12)

    def test_monte_carlo_matches_propagated_covariance(self) -> None:
        rng = np.random.default_rng(4)
        noise = MotionNoise(floor=(0.0, 0.0, 0.0))
        t = np.linspace(0, 2 * np.pi, 80)
        gt = np.column_stack([2 * np.cos(t), 2 * np.sin(t), t + np.pi / 2])
        ends = np.array([sample_odometry(gt, noise, rng)[-1] for _ in range(3000)])
        ends = ends - compose(np.array([3.0, -2.0, 0.7]), np.zeros(3))  # sample_odometry's frame offset
        inc = increments(gt)
        _, covs = propagate(gt[0], inc, increment_covariance(inc, noise))
        # compare in the start frame: sample_odometry rotates by 0.7 rad, so undo it
        c, s = np.cos(-0.7), np.sin(-0.7)
        xy = ends[:, :2] @ np.array([[c, -s], [s, c]]).T
        empirical = np.cov(xy.T)
        expected = covs[-1][:2, :2]
        np.testing.assert_allclose(np.linalg.eigvalsh(empirical), np.linalg.eigvalsh(expected), rtol=0.15)


class TestMotionModel:
    def test_turn_on_the_spot_has_no_first_rotation(self) -> None:
        rtr = rtr_from_increment(np.array([[0.0, 0.0, 0.5]]))
        np.testing.assert_allclose(rtr, [[0.0, 0.0, 0.5]])

    def test_straight_move(self) -> None:
        cov = increment_covariance(np.array([[1.0, 0.0, 0.0]]), MotionNoise(floor=(0.0, 0.0, 0.0)))[0]
        _, a2, a3, _ = MotionNoise().alpha
        np.testing.assert_allclose(cov, [[a3, 0, 0], [0, a2, a2], [0, a2, 2 * a2]], atol=1e-12)  # dy = trans·rot1

    def test_jacobians_match_finite_differences(self) -> None:
        pose, inc = np.array([0.3, -1.2, 2.9]), np.array([0.4, 0.1, -0.3])
        f, g = compose_jacobians(pose, inc)
        eps = 1e-6
        for j in range(3):
            d = np.zeros(3)
            d[j] = eps
            np.testing.assert_allclose((compose(pose + d, inc) - compose(pose - d, inc)) / (2 * eps), f[:, j],
                                       atol=1e-6)
            np.testing.assert_allclose((compose(pose, inc + d) - compose(pose, inc - d)) / (2 * eps), g[:, j],
                                       atol=1e-6)

    def test_inputs_not_mutated(self) -> None:
        poses = np.cumsum(random_increments(1, 30), axis=0)
        before = poses.copy()
        DeadReckoning.from_odometry(poses, MotionNoise()).world_covariance(np.arange(30))
        np.testing.assert_array_equal(poses, before)


class TestChecks:
    def test_bad_alpha(self) -> None:
        with pytest.raises(ShapeError, match="alpha"):
            MotionNoise(alpha=(0.1, -0.1, 0.0, 0.0))

    def test_bad_poses(self) -> None:
        with pytest.raises(ShapeError, match=r"\(N, 3\)"):
            increments(np.zeros((4, 2)))
        with pytest.raises(ShapeError, match="NaN"):
            increments(np.full((4, 3), np.nan))

    def test_bad_window(self) -> None:
        dr = DeadReckoning.from_odometry(np.cumsum(random_increments(2, 10), axis=0), MotionNoise())
        with pytest.raises(ShapeError, match="start <= stop"):
            dr.relative_covariance(np.array([5]), np.array([2]))
        with pytest.raises(ShapeError):
            dr.world_covariance(np.array([10]))
