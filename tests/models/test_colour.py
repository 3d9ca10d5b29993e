from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.support.embed_data import textured_image
from vtslam_cli.core.evaluation.segment_eval import evaluate_segments
from vtslam_cli.core.mapping.segment import SegmentConfig, segment_descriptors
from vtslam_cli.errors import ShapeError
from vtslam_cli.io.frames_table import read_frames
from vtslam_cli.io.images import read_image_bgr
from vtslam_cli.models import colour
from vtslam_cli.models.encoders import COLOUR_ENCODER, encoder_identity, encoder_names, load_encoder


def patches(levels_bgr: list[tuple[int, int, int]], size_hw: tuple[int, int] = (120, 160)) -> np.ndarray:
    """(H, W, 3) uint8 BGR of vertical stripes, one per colour."""
    image = np.zeros((*size_hw, 3), np.uint8)
    edges = np.linspace(0, size_hw[1], len(levels_bgr) + 1).astype(int)
    for (b, g, r), x0, x1 in zip(levels_bgr, edges[:-1], edges[1:], strict=True):
        image[:, x0:x1] = (b, g, r)
    return image


ROOM = [(150, 170, 200), (90, 110, 120), (200, 200, 190), (60, 80, 140)]


def encode(*images: np.ndarray) -> np.ndarray:
    encoder = load_encoder(COLOUR_ENCODER)
    return encoder.forward(np.stack([encoder.preprocess(image) for image in images]))


class TestEncoder:
    def test_registered_with_a_versioned_identity(self) -> None:
        encoder = load_encoder(COLOUR_ENCODER, short_side_px=128)  # its own thumbnail size wins
        assert COLOUR_ENCODER in encoder_names() and encoder.dim == colour.BINS**2
        assert encoder.identity == encoder_identity(COLOUR_ENCODER) == f"{COLOUR_ENCODER}@v{colour.VERSION}:60px"

    def test_unit_rows_deterministic_and_batch_independent(self) -> None:
        images = [textured_image(i, (120, 160)) for i in range(3)]
        batch = encode(*images)
        assert batch.shape == (3, 256) and batch.dtype == np.float32
        assert np.allclose(np.linalg.norm(batch, axis=1), 1.0, atol=1e-6)
        assert np.array_equal(batch, encode(*images))
        assert np.allclose(encode(images[1])[0], batch[1], atol=1e-7)

    def test_thumbnail_keeps_the_aspect_ratio(self) -> None:
        assert colour.thumbnail_rgb(np.zeros((240, 320, 3), np.uint8)).shape == (3, 60, 80)
        assert colour.thumbnail_rgb(np.zeros((320, 240, 3), np.uint8)).shape == (3, 80, 60)

    def test_thumbnail_is_rgb(self) -> None:
        image = np.zeros((60, 80, 3), np.uint8)
        image[..., 2] = 200  # red in BGR
        thumb = colour.thumbnail_rgb(image)
        assert np.all(thumb[0] == 200) and np.all(thumb[2] == 0)

    @pytest.mark.parametrize("bad", [np.zeros((4, 4), np.uint8), np.zeros((4, 4, 3), np.float32)])
    def test_rejects_non_images(self, bad: np.ndarray) -> None:
        with pytest.raises(ShapeError, match="expected"):
            colour.thumbnail_rgb(bad)

    @pytest.mark.parametrize("shape", [(0, 3, 4, 4), (2, 1, 4, 4), (3, 4, 4)])
    def test_rejects_bad_batches(self, shape: tuple[int, ...]) -> None:
        with pytest.raises(ShapeError, match="batch"):
            colour.log_chroma_histograms(np.zeros(shape, np.float32))


class TestLightingRobustness:
    @settings(max_examples=25, deadline=None)
    @given(gain=st.floats(0.45, 1.0), seed=st.integers(0, 50))
    def test_brightness_gain_barely_moves_it(self, gain: float, seed: int) -> None:
        day = textured_image(seed, (120, 160))
        dim = np.clip(np.rint(day.astype(np.float32) * gain), 0, 255).astype(np.uint8)
        x = encode(day, dim)
        assert x[0] @ x[1] > 0.97

    def test_a_colour_cast_shifts_the_histogram(self) -> None:
        bins_per_log = colour.BINS / (2 * colour.LOG_RATIO_RANGE)
        # R/G half a bin above an edge, then raised by three bins (levels + 1 are what the ratios see)
        red_day = round(101 * np.exp(0.5 / bins_per_log)) - 1
        red_cast = round(101 * np.exp(3.5 / bins_per_log)) - 1
        day, cast = patches([(100, 100, red_day)]), patches([(100, 100, red_cast)])
        h_day, h_cast = colour.log_chroma_histograms(np.stack([colour.thumbnail_rgb(day),
                                                               colour.thumbnail_rgb(cast)]))
        cell_day, cell_cast = int(np.argmax(h_day)), int(np.argmax(h_cast))
        assert cell_cast - cell_day == 3 * colour.BINS  # R/G is the slow axis: three rows down

    def test_dark_and_clipped_pixels_are_left_out(self) -> None:
        room = patches(ROOM[:2])
        with_dark = room.copy()
        with_dark[:, :40] = 3  # a black door frame
        with_dark[:30, 40:80] = 255  # blown-out window
        rooms = colour.log_chroma_histograms(np.stack([colour.thumbnail_rgb(room), colour.thumbnail_rgb(with_dark)]))
        # the same colours remain; only their shares change
        assert set(np.flatnonzero(rooms[1])) == set(np.flatnonzero(rooms[0]))

    def test_an_all_black_image_still_gives_a_unit_row(self) -> None:
        x = encode(np.zeros((120, 160, 3), np.uint8))
        assert np.isfinite(x).all() and np.isclose(np.linalg.norm(x), 1.0)


def test_segments_the_rendered_office(sim_office: Path, tmp_path: Path) -> None:
    """Regression on a small rendered sequence (cloudy, 160×120, 3 Hz): the level measured when shipped."""
    from vtslam_cli.stages import frames as frames_stage

    run = tmp_path / "run"
    frames_stage.run(sim_office, run)
    table, _ = read_frames(run)
    encoder = load_encoder(COLOUR_ENCODER)
    desc = encoder.forward(np.stack([encoder.preprocess(read_image_bgr(p)) for p in table.image_path]))
    result = segment_descriptors(desc, SegmentConfig())
    scores = evaluate_segments(result.segments.start, result.segments.representative, table.room,
                               in_doorway=np.asarray(table.in_doorway))
    assert scores.boundary_f1 >= 0.7 and scores.purity >= 0.75
