import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vtslam_cli.core.appearance.embed import (
    EmbedConfig,
    Pooling,
    adaptive_bins,
    l2_normalise,
    pool_feature_map,
    pooled_dim,
)
from vtslam_cli.errors import ConfigError, ShapeError


class TestL2Normalise:
    def test_unit_rows_zero_stays_zero_input_untouched(self) -> None:
        vectors = np.array([[3.0, 4.0], [0.0, 0.0]])
        before = vectors.copy()
        out = l2_normalise(vectors)
        assert out.dtype == np.float32
        assert np.allclose(out, [[0.6, 0.8], [0.0, 0.0]])
        assert np.array_equal(vectors, before)

    def test_rejects_1d(self) -> None:
        with pytest.raises(ShapeError, match=r"\(3,\)"):
            l2_normalise(np.ones(3))


class TestAdaptiveBins:
    @pytest.mark.parametrize(("size", "cells"), [(7, 3), (10, 2), (3, 3), (2, 3), (11, 1)])
    def test_cover_everything_in_order(self, size: int, cells: int) -> None:
        bins = adaptive_bins(size, cells)
        assert len(bins) == cells and bins[0][0] == 0 and bins[-1][1] == size
        assert all(a < b for a, b in bins)
        assert all(a0 <= a1 and b0 <= b1 for (a0, b0), (a1, b1) in itertools.pairwise(bins))
        covered = set().union(*(range(a, b) for a, b in bins))
        assert covered == set(range(size))

    def test_bad(self) -> None:
        with pytest.raises(ShapeError):
            adaptive_bins(0, 2)


class TestPoolFeatureMap:
    @pytest.mark.parametrize("pooling", list(Pooling))
    def test_shape_and_unit_norm(self, pooling: Pooling) -> None:
        fmap = np.random.default_rng(0).random((3, 5, 7, 9)).astype(np.float32)
        out = pool_feature_map(fmap, pooling)
        assert out.shape == (3, pooled_dim(5, pooling)) and out.dtype == np.float32
        assert np.allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-6)

    def test_pyramid_dim(self) -> None:
        assert pooled_dim(192, Pooling.PYRAMID, (1, 2, 3)) == 2688
        assert pooled_dim(1280, Pooling.AVG) == 1280

    def test_avg_is_the_mean(self) -> None:
        fmap = np.zeros((1, 2, 2, 2), np.float32)
        fmap[0, 0] = 1.0
        fmap[0, 1, 0, 0] = 4.0
        assert np.allclose(pool_feature_map(fmap, Pooling.AVG), [[1 / np.sqrt(2), 1 / np.sqrt(2)]])

    def test_pyramid_keeps_layout(self) -> None:
        left = np.zeros((1, 2, 4, 4), np.float32)
        left[0, 0, :, :2] = 1.0
        left[0, 1, :, 2:] = 1.0
        mirrored = left[:, :, :, ::-1].copy()
        avg = pool_feature_map(np.concatenate([left, mirrored]), Pooling.AVG)
        pyramid = pool_feature_map(np.concatenate([left, mirrored]), Pooling.PYRAMID, (1, 2))
        assert np.isclose(avg[0] @ avg[1], 1.0)  # a global average cannot tell them apart
        assert pyramid[0] @ pyramid[1] < 0.5

    def test_input_untouched(self) -> None:
        fmap = np.random.default_rng(1).random((2, 3, 4, 4)).astype(np.float32)
        before = fmap.copy()
        pool_feature_map(fmap, Pooling.GEM)
        assert np.array_equal(fmap, before)

    @pytest.mark.parametrize("shape", [(3, 4, 4), (0, 2, 3, 3), (1, 2, 0, 3)])
    def test_bad_shape(self, shape: tuple[int, ...]) -> None:
        with pytest.raises(ShapeError, match="feature map"):
            pool_feature_map(np.ones(shape, np.float32), Pooling.AVG)

    def test_bad_levels(self) -> None:
        with pytest.raises(ShapeError, match="levels"):
            pool_feature_map(np.ones((1, 2, 3, 3), np.float32), Pooling.PYRAMID, (0,))

    @settings(max_examples=25, deadline=None)
    @given(st.sampled_from(list(Pooling)), st.floats(0.01, 100.0), st.integers(0, 1000))
    def test_invariant_to_positive_scale(self, pooling: Pooling, scale: float, seed: int) -> None:
        fmap = np.random.default_rng(seed).random((2, 3, 5, 6)).astype(np.float32) + 0.01
        assert np.allclose(pool_feature_map(fmap, pooling), pool_feature_map(fmap * scale, pooling), atol=1e-5)


class TestEmbedConfig:
    @pytest.mark.parametrize(("key", "value"), [("short_side_px", 4), ("batch_size", 0), ("workers", -1),
                                                ("checkpoint_frames", 0), ("encoder", "")])
    def test_rejects(self, key: str, value: object) -> None:
        with pytest.raises(ConfigError, match=key):
            EmbedConfig(**{key: value})  # type: ignore[arg-type]
