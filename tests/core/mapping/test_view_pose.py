import functools
import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vtslam_cli.core.mapping.graph_build import GraphConfig
from vtslam_cli.core.mapping.view_pose import relative_view_pose
from vtslam_cli.core.simulation.office import generate_office
from vtslam_cli.core.simulation.render import Renderer
from vtslam_cli.core.simulation.scene import scene_from_office
from vtslam_cli.core.simulation.world import Camera, Condition, Projection
from vtslam_cli.errors import ShapeError
from vtslam_cli.models.orb import ViewFeatures, match_features, view_features

CAMERA = Camera()  # 320 × 240, 68.9°, 1.1 m above the floor: the simulator's forward camera


def _projected(points: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Pixels in OpenCV's coordinates, as ORB gives them: the renderer's pixel i spans [i, i + 1) and
    OpenCV puts its centre at i, so the optical axis, through the image's centre W / 2, lies at W / 2 − 1/2."""
    f = CAMERA.focal_px
    uv = points[keep] @ np.array([[f, 0.0, CAMERA.width / 2.0], [0.0, f, CAMERA.height / 2.0], [0.0, 0.0, 1.0]]).T
    return uv[:, :2] / uv[:, 2:] - 0.5


def _exact_views(forward_m: float, left_m: float, turn_rad: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (M, 2) of floor points and of a wall 5 m ahead seen from two poses, matched."""
    rng = np.random.default_rng(seed)
    floor = np.column_stack([rng.uniform(-2, 2, 80), np.full(80, CAMERA.height_m), rng.uniform(1.0, 6.0, 80)])
    wall = np.column_stack([rng.uniform(-2, 2, 60), rng.uniform(-1.4, 1.0, 60), np.full(60, 5.0)])
    old = np.vstack([floor, wall])  # the older camera's frame: x right, y down, z forward
    c, s = math.cos(turn_rad), math.sin(turn_rad)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    new = (old - np.array([-left_m, 0.0, forward_m])) @ rot.T
    keep = (old[:, 2] > 0.3) & (new[:, 2] > 0.3)
    return _projected(old, keep), _projected(new, keep)


class TestExactGeometry:
    @settings(max_examples=25, deadline=None)
    @given(st.floats(-1.5, 1.5), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.integers(0, 5))
    def test_recovers_a_planar_motion_from_exact_matches(self, forward: float, left: float, turn: float,
                                                         seed: int) -> None:
        old, new = _exact_views(forward, left, turn, seed)
        seen = relative_view_pose(old, new, CAMERA)
        if math.hypot(forward, left) < 0.05:  # no baseline: the length cannot be measured
            return
        assert seen is not None and seen.inliers >= 0.9 * len(old)
        assert float(np.hypot(seen.pose[0] - forward, seen.pose[1] - left)) <= 0.005 * math.hypot(forward, left) + 0.005
        assert abs(seen.pose[2] - turn) <= math.radians(0.2)

    def test_fewer_matches_than_the_caller_needs_are_not_looked_at(self) -> None:
        old, new = _exact_views(0.8, 0.2, 0.1, seed=7)
        assert relative_view_pose(old, new, CAMERA, min_matches=len(old)) is not None
        assert relative_view_pose(old, new, CAMERA, min_matches=len(old) + 1) is None

    def test_points_above_the_floor_do_not_lengthen_the_baseline(self) -> None:
        old, new = _exact_views(0.8, 0.2, 0.1, seed=7)  # 60 of 140 points lie on a wall, half below the horizon
        seen = relative_view_pose(old, new, CAMERA)
        assert seen is not None
        np.testing.assert_allclose(seen.pose, [0.8, 0.2, 0.1], atol=0.02)


@functools.cache
def _corridor() -> tuple[Renderer, np.ndarray]:
    """A renderer of a generated office and a pose 1 m into its first corridor, facing along it."""
    office = generate_office(1)
    (x0, y0), (x1, y1) = office.corridors[0].centreline_m
    heading = math.atan2(y1 - y0, x1 - x0)
    start = np.array([x0 + math.cos(heading), y0 + math.sin(heading), heading])
    return Renderer(scene_from_office(office, style_seed=0), CAMERA, Condition.CLOUDY, seed=1), start


def _features(pose: np.ndarray, frame: int) -> ViewFeatures:
    return view_features(cv2.cvtColor(_corridor()[0].render(pose, frame).image, cv2.COLOR_RGB2GRAY))


def _seen(old: ViewFeatures, new: ViewFeatures):
    return relative_view_pose(*match_features(old, new), CAMERA)


def _moved(pose: np.ndarray, forward: float, left: float, turn: float) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return pose + np.array([forward * c - left * s, forward * s + left * c, turn])


class TestRenderedViews:
    @pytest.mark.parametrize("offset", [(0.6, 0.0, 0.0), (0.8, 0.25, 0.15), (-0.5, -0.3, -0.2), (1.5, 0.1, 0.05)])
    def test_recovers_a_rendered_offset_in_metres(self, offset: tuple[float, float, float]) -> None:
        old_pose = _corridor()[1]
        new_pose = _moved(old_pose, *offset)
        seen = _seen(_features(old_pose, 0), _features(new_pose, 1))
        assert seen is not None and seen.inliers >= GraphConfig().min_view_inliers and seen.floor_points >= 5
        assert float(np.hypot(seen.pose[0] - offset[0], seen.pose[1] - offset[1])) <= 0.3, seen.pose
        assert abs(seen.pose[2] - offset[2]) <= math.radians(3), seen.pose

    def test_is_deterministic(self) -> None:
        old_pose = _corridor()[1]
        old, new = _features(old_pose, 0), _features(_moved(old_pose, 0.7, 0.1, 0.05), 1)
        first, again = _seen(old, new), _seen(old, new)
        assert first is not None and again is not None
        np.testing.assert_array_equal(first.pose, again.pose)
        assert first.inliers == again.inliers

    def test_views_of_two_scenes_agree_on_little(self) -> None:
        old_pose = _corridor()[1]
        for turn in (math.pi, math.pi / 2, -math.pi / 2):  # the corridor the other way, its walls
            other = _features(_moved(old_pose, 0.0, 0.0, turn), 1)
            seen = _seen(_features(old_pose, 0), other)
            assert seen is None or seen.inliers < GraphConfig().min_view_inliers, turn

    def test_orb_puts_pixel_centres_at_integers(self) -> None:
        """The convention the intrinsics rely on: a corner ORB finds at u in an image it finds at W − 1 − u in
        the mirror image (at the full-resolution pyramid level, which is symmetric)."""
        gray = cv2.cvtColor(_corridor()[0].render(_corridor()[1], 0).image, cv2.COLOR_RGB2GRAY)
        orb = cv2.ORB_create(1500, fastThreshold=7, edgeThreshold=15)
        seen = [np.array([k.pt for k in orb.detect(image, None) if k.octave == 0])
                for image in (gray, gray[:, ::-1].copy())]
        mirrored = np.column_stack([CAMERA.width - 1 - seen[1][:, 0], seen[1][:, 1]])
        gap = np.linalg.norm(seen[0][:, None, :] - mirrored[None, :, :], axis=2)
        same = gap.min(axis=1) < 0.5
        assert same.sum() >= 100
        np.testing.assert_allclose(seen[0][same, 0], mirrored[gap.argmin(axis=1)[same], 0], atol=1e-3)

    def test_a_blank_image_has_no_features(self) -> None:
        blank = view_features(np.full((240, 320), 128, np.uint8))
        assert len(blank.uv) == 0 and blank.descriptors.shape == (0, 32)
        assert match_features(blank, _features(_corridor()[1], 0))[0].shape == (0, 2)
        assert _seen(blank, _features(_corridor()[1], 0)) is None


def test_rejects() -> None:
    with pytest.raises(ShapeError, match="uint8"):
        view_features(np.zeros((24, 32, 3), np.uint8))
    with pytest.raises(ShapeError, match="matched points"):
        relative_view_pose(np.zeros((9, 2)), np.zeros((8, 2)), CAMERA)
    with pytest.raises(ShapeError, match="perspective camera"):
        relative_view_pose(np.zeros((9, 2)), np.zeros((9, 2)), Camera(projection=Projection.PANORAMIC))
