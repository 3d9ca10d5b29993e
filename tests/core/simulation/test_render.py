import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.support.scenes import HALF, RES, box_scene, chair
from vtslam_cli.core.simulation.render import (
    Camera,
    Condition,
    Projection,
    Renderer,
    Scene,
    room_look,
    stable_hash,
)
from vtslam_cli.errors import ShapeError


def ray_box(x: float, y: float, angle: float) -> float:
    """Distance along a ray from (x, y) inside the box to its inside face."""
    dx, dy = math.cos(angle), math.sin(angle)
    ts = []
    if dx:
        ts.append(((HALF if dx > 0 else -HALF) - x) / dx)
    if dy:
        ts.append(((HALF if dy > 0 else -HALF) - y) / dy)
    return min(t for t in ts if t > 0)


class TestCamera:
    def test_focal_matches_field_of_view(self) -> None:
        cam = Camera(320, 240, 68.9)
        assert math.isclose(2 * math.degrees(math.atan(160 / cam.focal_px)), 68.9)

    @pytest.mark.parametrize(("w", "h", "fov"), [(4, 240, 60.0), (320, 240, 5.0), (320, 240, 179.0)])
    def test_rejects(self, w: int, h: int, fov: float) -> None:
        with pytest.raises(ShapeError, match="got"):
            Camera(w, h, fov)


class TestRayCasting:
    @settings(max_examples=40, deadline=None)
    @given(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-math.pi, math.pi))
    def test_depths_are_exact_box_intersections(self, x: float, y: float, theta: float) -> None:
        renderer = Renderer(box_scene(), Camera(32, 24), Condition.CLOUDY, near_clip_m=0.0)
        depths = renderer.depths((x, y, theta))
        offsets = np.arctan2(16 - (np.arange(32) + 0.5), renderer.camera.focal_px)
        expected = [ray_box(x, y, theta + o) * math.cos(o) for o in offsets]
        np.testing.assert_allclose(depths, expected, atol=1e-6)

    def test_nearer_wall_occludes(self) -> None:
        renderer = Renderer(box_scene(inner_wall_x=1.0), Camera(32, 24), Condition.CLOUDY)
        centre = renderer.depths((0.0, 0.0, 0.0))[16]
        assert math.isclose(centre, 1.0, abs_tol=RES + 1e-9) and centre <= 1.0 + 1e-9


class TestRender:
    def test_deterministic_and_noise_seeded_per_frame(self) -> None:
        renderer = Renderer(box_scene(), Camera(40, 30), Condition.NIGHT, seed=3)
        a = renderer.render((0.1, 0.2, 0.3), 5).image
        b = Renderer(box_scene(), Camera(40, 30), Condition.NIGHT, seed=3).render((0.1, 0.2, 0.3), 5).image
        c = renderer.render((0.1, 0.2, 0.3), 6).image
        assert a.dtype == np.uint8 and a.shape == (30, 40, 3)
        assert np.array_equal(a, b)
        assert not np.array_equal(a, c)

    def test_no_noise_without_noise(self) -> None:
        renderer = Renderer(box_scene(), Camera(40, 30), Condition.CLOUDY, noise_scale=0.0)
        assert np.array_equal(renderer.render((0, 0, 0), 1).image, renderer.render((0, 0, 0), 2).image)

    def test_conditions_change_brightness(self) -> None:
        means = {c: Renderer(box_scene(), Camera(40, 30), c, noise_scale=0.0).render((0, 0, 1.0)).image.mean()
                 for c in Condition}
        assert means[Condition.NIGHT] < 0.7 * means[Condition.CLOUDY] < means[Condition.SUNNY]

    def test_rejects_non_finite_pose(self) -> None:
        renderer = Renderer(box_scene(), Camera(40, 30), Condition.CLOUDY)
        with pytest.raises(ShapeError, match="finite"):
            renderer.render((float("nan"), 0.0, 0.0))

    def test_scene_checks_layer_shapes(self) -> None:
        scene = box_scene()
        with pytest.raises(ShapeError, match="top_m"):
            Scene(RES, scene.origin_m, scene.material, scene.top_m[:-1], scene.lintel, scene.room, scene.looks)


class TestObjects:
    def test_in_front_is_visible_and_drawn(self) -> None:
        cam = Camera(64, 48)
        with_chair = Renderer(box_scene((chair(1.0, 0.0),)), cam, Condition.CLOUDY, noise_scale=0.0)
        without = Renderer(box_scene(), cam, Condition.CLOUDY, noise_scale=0.0)
        frame = with_chair.render((-1.0, 0.0, 0.0))
        assert frame.visible == (0,)
        assert not np.array_equal(frame.image, without.render((-1.0, 0.0, 0.0)).image)

    def test_area_is_the_drawn_box_share_and_grows_as_the_camera_nears(self) -> None:
        renderer = Renderer(box_scene((chair(1.0, 0.0),)), Camera(64, 48), Condition.CLOUDY, noise_scale=0.0)
        far, near = renderer.render((-1.5, 0.0, 0.0)), renderer.render((0.0, 0.0, 0.0))
        assert far.visible == near.visible == (0,)
        assert 0.0 < far.visible_area[0] < near.visible_area[0] <= 1.0
        drawn = np.any(near.image != Renderer(box_scene(), Camera(64, 48), Condition.CLOUDY,
                                               noise_scale=0.0).render((0.0, 0.0, 0.0)).image, axis=2)
        rows, cols = np.flatnonzero(drawn.any(axis=1)), np.flatnonzero(drawn.any(axis=0))
        box = (rows[-1] - rows[0] + 1) * (cols[-1] - cols[0] + 1) / (64 * 48)
        assert near.visible_area[0] == pytest.approx(box, abs=0.02)

    def test_behind_the_camera_or_a_wall_is_not(self) -> None:
        cam = Camera(64, 48)
        behind = Renderer(box_scene((chair(-1.5, 0.0),)), cam, Condition.CLOUDY)
        assert behind.render((0.0, 0.0, 0.0)).visible == ()
        walled = Renderer(box_scene((chair(1.6, 0.0),), inner_wall_x=1.0), cam, Condition.CLOUDY)
        assert walled.render((0.0, 0.0, 0.0)).visible == ()

    def test_out_of_range_is_not(self) -> None:
        renderer = Renderer(box_scene((chair(1.5, 0.0),)), Camera(64, 48), Condition.CLOUDY,
                            object_range_m=1.0)
        assert renderer.render((-1.5, 0.0, 0.0)).visible == ()


class TestLooks:
    def test_instances_vary_within_their_category(self) -> None:
        a, b = room_look("1PO", "1PO1-A", 0), room_look("1PO", "1PO2-A", 0)
        kitchen = room_look("KT", "KT-A", 0)
        assert a != b
        assert a.wall_pattern == b.wall_pattern and a.floor_pattern == b.floor_pattern
        same = np.abs(np.subtract(a.wall_rgb, b.wall_rgb)).sum()
        other = np.abs(np.subtract(a.wall_rgb, kitchen.wall_rgb)).sum()
        assert 0 < same < other

    def test_looks_follow_the_seed(self) -> None:
        assert room_look("KT", "KT-A", 1) == room_look("KT", "KT-A", 1) != room_look("KT", "KT-A", 2)

    def test_stable_hash_is_stable(self) -> None:
        assert stable_hash("look", 0, "KT-A") == stable_hash("look", 0, "KT-A") == 1861452054


class TestPanorama:
    """The cylindrical 360° camera (``Projection.PANORAMIC``)."""

    CAM = Camera(64, 24, projection=Projection.PANORAMIC, vfov_deg=90.0)

    def test_columns_cover_the_circle_centre_ahead_turning_right(self) -> None:
        angles = self.CAM.column_angles_rad()
        assert np.allclose(np.diff(angles), -2 * math.pi / 64)
        assert math.isclose(angles[31], math.pi / 64) and math.isclose(angles[32], -math.pi / 64)
        assert math.isclose(self.CAM.focal_y_px, 12.0) and math.isclose(self.CAM.focal_x_px, 64 / (2 * math.pi))

    def test_perspective_is_unchanged_by_the_new_fields(self) -> None:
        cam = Camera(320, 240, 68.9)
        assert cam.projection is Projection.PERSPECTIVE
        assert cam.focal_y_px == cam.focal_x_px == cam.focal_px
        np.testing.assert_array_equal(cam.column_angles_rad(), np.arctan2(160 - (np.arange(320) + 0.5), cam.focal_px))

    @pytest.mark.parametrize("vfov", [5.0, 175.0])
    def test_rejects_vertical_fov(self, vfov: float) -> None:
        with pytest.raises(ShapeError, match="vertical field of view"):
            Camera(64, 24, projection=Projection.PANORAMIC, vfov_deg=vfov)

    @settings(max_examples=30, deadline=None)
    @given(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-math.pi, math.pi))
    def test_depths_are_ray_lengths_all_around(self, x: float, y: float, theta: float) -> None:
        renderer = Renderer(box_scene(), self.CAM, Condition.CLOUDY, near_clip_m=0.0)
        expected = [ray_box(x, y, theta + a) for a in self.CAM.column_angles_rad()]
        np.testing.assert_allclose(renderer.depths((x, y, theta)), expected, atol=1e-6)

    def test_turning_by_k_columns_shifts_the_image_by_k(self) -> None:
        red_chair = chair(1.2, 0.3)
        renderer = Renderer(box_scene((red_chair,)), self.CAM, Condition.CLOUDY, noise_scale=0.0)
        a = renderer.render((0.2, -0.4, 0.3)).image.astype(int)
        for k in (5, 16, 40):
            b = renderer.render((0.2, -0.4, 0.3 + 2 * math.pi * k / 64)).image.astype(int)
            same = np.abs(np.roll(a, k, axis=1) - b).max(axis=2) <= 2  # (H, W) rounding at edges only
            assert same.mean() > 0.97, k

    def test_sees_behind_and_across_the_seam_counted_once(self) -> None:
        behind = box_scene((chair(-1.5, 0.0),))
        assert Renderer(behind, Camera(64, 48), Condition.CLOUDY).render((0.0, 0.0, 0.0)).visible == ()
        with_chair = Renderer(behind, self.CAM, Condition.CLOUDY, noise_scale=0.0)
        without = Renderer(box_scene(), self.CAM, Condition.CLOUDY, noise_scale=0.0)
        frame = with_chair.render((0.0, 0.0, 0.0))  # the chair straddles the left/right edges
        assert frame.visible == (0,)
        changed = np.flatnonzero((frame.image != without.render((0.0, 0.0, 0.0)).image).any(axis=(0, 2)))
        assert changed.min() == 0 and changed.max() == 63 and not np.isin([20, 32, 44], changed).any()
