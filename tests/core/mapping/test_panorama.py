import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.support.scenes import box_scene, chair
from vtslam_cli.core.mapping.panorama import column_signature, compass, feature_yaw
from vtslam_cli.core.simulation.render import Renderer
from vtslam_cli.core.simulation.world import Camera, Condition, Projection
from vtslam_cli.errors import ShapeError


def _panorama_renderer() -> Renderer:
    scene = box_scene((chair(1.2, 0.3), chair(-0.8, -1.1)), inner_wall_x=1.6)
    return Renderer(scene, Camera(128, 40, projection=Projection.PANORAMIC), Condition.CLOUDY, seed=1)


class TestColumnSignature:
    def test_rows_are_band_channels_zero_mean_unit(self) -> None:
        image = np.random.default_rng(0).integers(0, 255, (12, 32, 3)).astype(np.uint8)
        sig = column_signature(image, bands=4)
        assert sig.shape == (12, 32) and sig.dtype == np.float32
        np.testing.assert_allclose(sig.mean(axis=1), 0.0, atol=1e-6)
        np.testing.assert_allclose(np.linalg.norm(sig, axis=1), 1.0, atol=1e-4)
        brighter = column_signature(np.clip(image.astype(int) * 2 // 3 + 40, 0, 255).astype(np.uint8), bands=4)
        np.testing.assert_allclose(brighter, sig, atol=2e-2)  # brightness and contrast barely matter

    @pytest.mark.parametrize("bad", [np.zeros((4, 4)), np.zeros((2, 8, 3)), np.zeros((6, 1, 3))])
    def test_rejects(self, bad: np.ndarray) -> None:
        with pytest.raises(ShapeError, match="got"):
            column_signature(bad)


class TestRelativeYaw:
    @settings(max_examples=40, deadline=None)
    @given(st.integers(-64, 64))
    def test_a_circular_shift_is_recovered_exactly(self, k: int) -> None:
        image = np.random.default_rng(3).integers(0, 255, (9, 128, 3)).astype(np.uint8)
        yaw = compass(column_signature(np.roll(image, k, axis=1)), column_signature(image))[0]
        expected = 2 * math.pi * (k if k != -64 else 64) / 128
        assert math.isclose(yaw, expected, abs_tol=1e-9)

    def test_rendered_turns_on_the_spot(self) -> None:
        renderer = _panorama_renderer()
        pose = np.array([0.3, -0.2, 0.4])
        old = column_signature(renderer.render(pose, 0).image)
        for turn_rad in (0.1, 1.3, -2.2, math.pi - 0.05):
            turned = pose + np.array([0.0, 0.0, turn_rad])
            new = column_signature(renderer.render(turned, 1).image)  # other sensor noise
            error = (compass(new, old)[0] - turn_rad + math.pi) % (2 * math.pi) - math.pi
            assert abs(error) <= 2 * math.pi / 128 + 1e-9, turn_rad  # within a column

    def test_rejects_mismatched_signatures(self) -> None:
        with pytest.raises(ShapeError, match="one shape"):
            compass(np.zeros((9, 32)), np.zeros((9, 16)))


class TestCompassAgreement:
    def test_one_spot_lines_up_far_apart_does_not(self) -> None:
        renderer = _panorama_renderer()
        pose = np.array([0.3, -0.2, 0.4])
        old = column_signature(renderer.render(pose, 0).image)
        yaw, here = compass(column_signature(renderer.render(pose + np.array([0.0, 0.0, 2.0]), 1).image), old)
        assert abs(yaw - 2.0) < 0.1, yaw
        _, away = compass(column_signature(renderer.render(pose + np.array([-1.5, 1.2, 2.0]), 1).image), old)
        assert here > 0.9 and away < here - 0.2, (here, away)

    def test_agreement_is_one_for_a_pure_turn(self) -> None:
        image = np.random.default_rng(4).integers(0, 255, (9, 64, 3)).astype(np.uint8)
        _, agreement = compass(column_signature(np.roll(image, 5, axis=1)), column_signature(image))
        assert agreement == pytest.approx(1.0, abs=1e-4)


class TestFeatureYaw:
    @settings(max_examples=40, deadline=None)
    @given(st.floats(-math.pi + 0.01, math.pi))
    def test_the_turn_most_matches_agree_on_outvotes_the_rest(self, turn: float) -> None:
        rng = np.random.default_rng(5)
        width = 512
        old = np.column_stack([rng.uniform(0, width, 60), rng.uniform(0, 160, 60)])
        new = old.copy()
        new[:, 0] = (old[:, 0] + turn / (2 * math.pi) * width + rng.normal(0, 0.5, 60)) % width
        new[40:, 0] = rng.uniform(0, width, 20)  # a third mismatched
        yaw, agreeing = feature_yaw(new, old, width)
        assert abs((yaw - turn + math.pi) % (2 * math.pi) - math.pi) < math.radians(0.5)
        assert 40 <= agreeing <= 44

    def test_rendered_turn_from_matched_features(self) -> None:
        from vtslam_cli.models.orb import match_features, view_features

        scene = box_scene((chair(1.2, 0.3), chair(-0.8, -1.1)), inner_wall_x=1.6)
        renderer = Renderer(scene, Camera(512, 160, projection=Projection.PANORAMIC), Condition.CLOUDY, seed=1)
        pose = np.array([0.3, -0.2, 0.4])

        def features(p: np.ndarray, sensor: int):
            image = renderer.render(p, sensor).image
            return view_features(np.ascontiguousarray(image.mean(axis=2).astype(np.uint8)))

        old = features(pose, 0)
        turned = features(pose + np.array([0.0, 0.0, 1.3]), 1)
        uv_old, uv_new = match_features(old, turned)
        yaw, agreeing = feature_yaw(uv_new, uv_old, 512)
        assert agreeing >= 10 and abs(yaw - 1.3) <= math.radians(1.0), (yaw, agreeing)

    def test_no_matches_and_mismatched_points(self) -> None:
        yaw, agreeing = feature_yaw(np.zeros((0, 2)), np.zeros((0, 2)), 64)
        assert math.isnan(yaw) and agreeing == 0
        with pytest.raises(ShapeError, match="matched points"):
            feature_yaw(np.zeros((3, 2)), np.zeros((2, 2)), 64)

