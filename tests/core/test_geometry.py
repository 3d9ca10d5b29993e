import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vtslam_cli.core.geometry import (
    apply_se2,
    circular_mean,
    compose,
    compose_se2,
    fit_se2,
    fit_se2_svd,
    inverse_se2,
    relative,
    transform_points,
    unwrap_interp,
    wrap_angle,
)
from vtslam_cli.errors import ShapeError

angles = st.floats(-50, 50, allow_nan=False)
coords = st.floats(-100, 100, allow_nan=False)
headings = st.floats(-np.pi, np.pi, allow_nan=False)


class TestWrapAngle:
    @given(angles)
    def test_range(self, a: float) -> None:
        w = wrap_angle(a)
        assert -np.pi < w <= np.pi
        assert np.isclose(np.cos(w), np.cos(a)) and np.isclose(np.sin(w), np.sin(a))

    def test_pi_maps_to_pi(self) -> None:
        assert wrap_angle(np.pi) == np.pi
        assert wrap_angle(-np.pi) == np.pi


class TestComposeRelative:
    @given(coords, coords, angles, coords, coords, angles)
    def test_relative_inverts_compose(self, x1, y1, a1, x2, y2, a2) -> None:
        a = np.array([x1, y1, wrap_angle(a1)])
        b = np.array([x2, y2, wrap_angle(a2)])
        back = compose(a, relative(a, b))
        assert np.allclose(back[:2], b[:2], atol=1e-6)
        assert np.isclose(wrap_angle(back[2] - b[2]), 0.0, atol=1e-9)


def test_transform_points_rotates_then_translates() -> None:
    out = transform_points(np.array([np.pi / 2, 1.0, 0.0]), np.array([[1.0, 0.0]]))
    assert np.allclose(out, [[1.0, 1.0]])


@given(headings, st.floats(-50, 50), st.floats(-50, 50))
def test_transform_points_and_apply_se2_agree(theta, tx, ty) -> None:
    points = np.random.default_rng(1).uniform(-20, 20, size=(7, 2))
    transform = np.array([theta, tx, ty])
    np.testing.assert_allclose(transform_points(transform, points), apply_se2(transform, points), atol=1e-9)


def test_unwrap_interp_crosses_pi() -> None:
    t = np.array([0.0, 1.0])
    poses = np.array([[0, 0, np.pi - 0.1], [0, 0, -np.pi + 0.1]])
    mid = unwrap_interp(np.array([0.5]), t, poses)
    assert np.isclose(abs(mid[0, 2]), np.pi)


class TestCircularMean:
    def test_wraps_around_pi(self):
        assert abs(circular_mean(np.radians([179.0, -179.0]))) == pytest.approx(np.pi)

    def test_near_zero(self):
        assert circular_mean(np.radians([10.0, -10.0, 0.0])) == pytest.approx(0.0, abs=1e-12)

    def test_cancelling_headings_keep_the_first(self):
        assert circular_mean(np.array([0.5, 0.5 + np.pi])) == pytest.approx(0.5)

    def test_empty_is_refused(self):
        with pytest.raises(ShapeError, match="at least one"):
            circular_mean(np.zeros(0))

    @given(st.lists(st.floats(-0.4, 0.4), min_size=1, max_size=8), headings)
    def test_rotating_the_headings_rotates_the_mean(self, offsets, shift):
        theta = np.array(offsets)
        base = circular_mean(theta)
        moved = circular_mean(theta + shift)
        assert -np.pi < moved <= np.pi
        assert abs(np.angle(np.exp(1j * (moved - base - shift)))) < 1e-9


@given(headings, st.floats(-50, 50), st.floats(-50, 50), headings, st.floats(-50, 50), st.floats(-50, 50))
@settings(max_examples=50)
def test_compose_and_inverse_se2_act_on_points_as_maps(ta, xa, ya, tb, xb, yb):
    a, b = np.array([ta, xa, ya]), np.array([tb, xb, yb])
    points = np.random.default_rng(0).uniform(-20, 20, size=(5, 2))
    np.testing.assert_allclose(apply_se2(compose_se2(a, b), points), apply_se2(a, apply_se2(b, points)), atol=1e-8)
    np.testing.assert_allclose(apply_se2(inverse_se2(a), apply_se2(a, points)), points, atol=1e-8)


class TestFitSe2:
    @given(headings, st.floats(-50, 50), st.floats(-50, 50), st.integers(0, 1000))
    @settings(max_examples=50)
    def test_recovers_a_known_transform(self, theta, tx, ty, seed):
        src = np.random.default_rng(seed).uniform(-20, 20, size=(12, 2))
        dst = apply_se2(np.array([theta, tx, ty]), src)
        got = fit_se2(src, dst)
        assert np.allclose(apply_se2(got, src), dst, atol=1e-8)

    def test_needs_two_points(self):
        with pytest.raises(ShapeError, match=r"\(1, 2\)"):
            fit_se2(np.zeros((1, 2)), np.zeros((1, 2)))


class TestFitSe2Svd:
    @settings(max_examples=30, deadline=None)
    @given(st.floats(-np.pi, np.pi), st.floats(-20, 20), st.floats(-20, 20), st.integers(0, 1000))
    def test_recovers_a_rigid_motion_and_its_inverse(self, theta: float, tx: float, ty: float, seed: int) -> None:
        src = np.random.default_rng(seed).uniform(-10, 10, (12, 2))
        dst = transform_points(np.array([theta, tx, ty]), src)
        got = fit_se2_svd(src, dst)
        np.testing.assert_allclose(transform_points(got, src), dst, atol=1e-8)
        back = fit_se2_svd(dst, src)
        np.testing.assert_allclose(transform_points(back, dst), src, atol=1e-8)

    def test_no_reflection(self) -> None:
        src = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
        theta, _, _ = fit_se2_svd(src, src * np.array([1.0, -1.0]))  # a mirror image is not a rotation
        assert np.isfinite(theta)

    def test_shapes(self) -> None:
        with pytest.raises(ShapeError, match=r"\(N, 2\)"):
            fit_se2_svd(np.zeros((3, 2)), np.zeros((4, 2)))
