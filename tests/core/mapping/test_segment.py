"""λ2 of sliding windows (batch = reference = online), the valley detector, boundaries, keyframes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from tests.support.helpers import count_process_pools
from tests.support.segment_data import rooms_sequence
from vtslam_cli.core.mapping import lambda2 as l2
from vtslam_cli.core.mapping import segment as sg
from vtslam_cli.errors import ConfigError, ShapeError

MAPPINGS = list(l2.SimilarityMapping)


class TestWindowLambda2:
    @pytest.mark.parametrize("mapping", MAPPINGS)
    def test_equals_thesis_loop(self, mapping: l2.SimilarityMapping) -> None:
        desc, _ = rooms_sequence(1, 300)
        fast, stats = l2.window_lambda2(desc, 12, mapping, 0.1, chunk_frames=97, workers=2)
        ref = l2.window_lambda2_reference(desc, 12, mapping, 0.1)
        np.testing.assert_array_equal(np.isnan(fast), np.isnan(ref))
        # half_cosine's windows are nearly complete graphs (clustered spectra): one Lanczos start missed the
        # top eigenvalue there by 1e-3 with a small residual; the second start catches it
        assert np.nanmax(np.abs(fast - ref)) < l2.LAMBDA2_TOLERANCE
        assert stats.windows == 300 - 11 and stats.certified + stats.dense == stats.windows
        assert stats.certified > 0.8 * stats.windows  # structured data: Lanczos settles most

    def test_forked_and_threaded_workers_agree(self, monkeypatch: pytest.MonkeyPatch) -> None:
        desc, _ = rooms_sequence(3, l2._PARALLEL_FROM + 200, dim=16)
        one, _ = l2.window_lambda2(desc, 30, chunk_frames=500, workers=1)
        pools = count_process_pools(monkeypatch)
        forked, stats = l2.window_lambda2(desc, 30, chunk_frames=500, workers=2)
        assert pools == [1]  # this process and one forked worker
        monkeypatch.setattr(l2, "_can_fork", lambda: False)
        threaded, _ = l2.window_lambda2(desc, 30, chunk_frames=500, workers=2)
        np.testing.assert_array_equal(forked, threaded)
        # chunks for two workers are cut elsewhere, and the float32 products of a chunk round by its blocks
        np.testing.assert_allclose(forked, one, rtol=0, atol=1e-6)
        assert stats.windows == len(desc) - 29

    def test_unstructured_windows_fall_back_and_stay_exact(self) -> None:
        rng = np.random.default_rng(0)
        desc = rng.standard_normal((120, 40))
        desc /= np.linalg.norm(desc, axis=1, keepdims=True)
        fast, stats = l2.window_lambda2(desc, 20)
        assert stats.dense > 0
        assert np.nanmax(np.abs(fast - l2.window_lambda2_reference(desc, 20))) < l2.LAMBDA2_TOLERANCE

    def test_warm_up_is_nan_and_short_sequences(self) -> None:
        desc, _ = rooms_sequence(2, 40)
        lam, _ = l2.window_lambda2(desc, 10)
        assert np.isnan(lam[:9]).all() and np.isfinite(lam[9:]).all()
        short, stats = l2.window_lambda2(desc[:5], 10)
        assert np.isnan(short).all() and stats.windows == 0

    def test_identical_frames_reach_the_maximum(self) -> None:
        desc = np.tile(np.array([[0.6, 0.8]], np.float32), (25, 1))
        lam, _ = l2.window_lambda2(desc, 10)
        np.testing.assert_allclose(lam[9:], l2.lambda2_max(10), atol=l2.LAMBDA2_TOLERANCE)

    def test_two_orthogonal_places_give_a_low_lambda2(self) -> None:
        desc = np.zeros((20, 2), np.float32)
        desc[:10, 0] = 1.0
        desc[10:, 1] = 1.0
        lam, _ = l2.window_lambda2(desc, 20, l2.SimilarityMapping.CLIPPED_COSINE)
        assert lam[19] < 1e-6  # two components joined by floor affinities only

    def test_bounds_and_no_mutation(self) -> None:
        desc, _ = rooms_sequence(3, 200)
        before = desc.copy()
        lam, _ = l2.window_lambda2(desc, 15, l2.SimilarityMapping.GAUSSIAN, 0.05)
        np.testing.assert_array_equal(desc, before)
        finite = lam[np.isfinite(lam)]
        assert finite.min() >= 0.0 and finite.max() <= l2.lambda2_max(15)

    def test_rendered_office_within_tolerance_and_same_valleys(self, request: pytest.FixtureRequest) -> None:
        """Default encoder descriptors of the rendered office: every window within the tolerance of the dense
        float64 solver, and the default detector finds the same valleys in both series."""
        try:
            run = request.getfixturevalue("sim_office_run")
        except pytest.FixtureLookupError:
            pytest.skip("fixture sim_office_run (frames + descriptors of sim_office) is not available")
        from vtslam_cli.io.config import load_config, section
        from vtslam_cli.io.descriptors import read_descriptors

        conf = section(load_config(), "segment", sg.SegmentConfig)
        desc = read_descriptors(run).descriptors
        n = conf.window
        fast, _ = l2.window_lambda2(desc, n, conf.similarity, conf.kernel_width, workers=2)
        exact = np.full(len(desc), np.nan)
        exact[n - 1:] = [l2.window_matrix_lambda2(l2.window_affinity(desc[t - n + 1:t + 1], conf.similarity,
                                                                        conf.kernel_width))
                         for t in range(n - 1, len(desc))]
        assert np.nanmax(np.abs(fast - exact)) < l2.LAMBDA2_TOLERANCE
        np.testing.assert_array_equal(sg.detect_valleys(fast, n, conf.gamma, conf.delta),
                                      sg.detect_valleys(exact, n, conf.gamma, conf.delta))

    @pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((4, 0)), np.zeros((4, 3), dtype=np.int64)])
    def test_bad_shapes(self, bad: np.ndarray) -> None:
        with pytest.raises(ShapeError):
            l2.window_lambda2(bad, 3)

    @settings(max_examples=40, deadline=None)
    @given(
        seed=st.integers(0, 2**31 - 1),
        n_frames=st.integers(3, 70),
        dim=st.integers(1, 9),
        window=st.integers(3, 12),
        chunk=st.integers(1, 40),
        mapping=st.sampled_from(MAPPINGS),
    )
    # a window of three frames whose cosines are all negative: every affinity at the floor, degrees 2e-12,
    # which a difference of prefix sums over the band got wrong by ~1e-4 (λ2 off by 3e-5)
    @example(seed=32292, n_frames=38, dim=6, window=3, chunk=3, mapping=l2.SimilarityMapping.CLIPPED_COSINE)
    def test_batch_equals_online_on_random_sequences(
        self, seed: int, n_frames: int, dim: int, window: int, chunk: int, mapping: l2.SimilarityMapping,
    ) -> None:
        rng = np.random.default_rng(seed)
        desc = rng.standard_normal((n_frames, dim)) + rng.standard_normal(dim) * rng.uniform(0, 3)
        desc = (desc / np.linalg.norm(desc, axis=1, keepdims=True)).astype(np.float32)
        batch, _ = l2.window_lambda2(desc, window, mapping, 0.2, chunk_frames=chunk)
        online = sg.OnlineSegmenter(sg.SegmentConfig(window=window, similarity=mapping, kernel_width=0.2))
        values = np.array([online.push(x) for x in desc])
        np.testing.assert_array_equal(np.isnan(batch), np.isnan(values))
        if np.isfinite(values).any():
            assert np.nanmax(np.abs(batch - values)) < l2.LAMBDA2_TOLERANCE


class TestValleyDetector:
    def test_peak_fall_rise(self) -> None:
        n = 11  # scale n/(n−1) = 1.1
        series = np.array([0.9, 1.0, 0.95, 0.7, 0.6, 0.65, 0.9, 1.0, 0.5, 0.55, 0.9]) * 1.1
        det = sg.ValleyDetector(n, gamma=0.8, delta=0.2)
        out = [det.update(v) for v in series]
        # opens at 0.7 (≤ 1.0 − 0.2), minimum 0.6 at frame 4, closes at 0.9 (≥ 0.6 + 0.2) on frame 6 — not a frame late
        assert out[6] == 4
        assert out[10] == 8
        assert [o for o in out if o is not None] == [4, 8]

    def test_no_valley_without_a_peak(self) -> None:
        det = sg.ValleyDetector(11, gamma=0.95, delta=0.1)
        assert all(det.update(v * 1.1) is None for v in [0.9, 0.5, 0.9, 0.4, 0.9])

    def test_nan_is_skipped(self) -> None:
        det = sg.ValleyDetector(11, gamma=0.5, delta=0.1)
        out = [det.update(v) for v in [np.nan, np.nan, 1.0, 0.5, np.nan, 1.0]]
        assert out == [None, None, None, None, None, 3]

    @settings(max_examples=80, deadline=None)
    @given(
        values=st.lists(st.floats(0.0, 1.1, allow_nan=False), min_size=0, max_size=300),
        warm_up=st.integers(0, 20),
        gamma=st.floats(0.0, 1.0),
        delta=st.floats(0.01, 0.5),
        block=st.integers(1, 64),
    )
    def test_batch_equals_online(
        self, values: list[float], warm_up: int, gamma: float, delta: float, block: int,
    ) -> None:
        series = np.array([np.nan] * warm_up + values)
        det = sg.ValleyDetector(10, gamma, delta)
        online = [v for v in (det.update(x) for x in series) if v is not None]
        x = series / l2.lambda2_max(10)
        finite = np.flatnonzero(np.isfinite(x))
        blocked = finite[sg.detect_valleys_compact(x[finite], gamma, delta, block=block)]
        np.testing.assert_array_equal(sg.detect_valleys(series, 10, gamma, delta), online)
        np.testing.assert_array_equal(blocked, online)


class TestSegments:
    def test_best_split_finds_the_block_edge(self) -> None:
        a = np.full((10, 10), 0.1)
        a[:4, :4] = a[4:, 4:] = 0.9
        np.fill_diagonal(a, 0.0)
        assert sg.best_split(a) == 4

    def test_boundaries_placement_and_spacing(self) -> None:
        valleys, splits = [20, 23, 60], [4, 9, 2]
        valley = sg.boundaries_from_valleys(valleys, splits, 10, sg.BoundaryPlacement.VALLEY, 5)
        np.testing.assert_array_equal(valley, [20, 60])
        ncut = sg.boundaries_from_valleys(valleys, splits, 10, sg.BoundaryPlacement.NCUT, 1)
        np.testing.assert_array_equal(ncut, [15, 23, 53])

    def test_keyframes(self) -> None:
        desc, _ = rooms_sequence(4, 120)
        rep, keys = sg.select_keyframes(desc, 10, 69, 4, l2.SimilarityMapping.HALF_COSINE, 0.1)
        assert keys.min() >= 10 and keys.max() <= 69 and rep in keys and len(keys) == 4
        assert np.all(np.diff(keys) > 0)
        x = desc[10:70].astype(np.float64)
        degree = (0.5 * (1 + x @ x.T)).sum(axis=1) - 1.0
        assert rep == 10 + int(np.argmax(degree))
        rep1, keys1 = sg.select_keyframes(desc, 5, 5, 3, l2.SimilarityMapping.HALF_COSINE, 0.1)
        assert rep1 == 5 and keys1.tolist() == [5]

    def test_pipeline_covers_all_frames_and_finds_rooms(self) -> None:
        desc, room = rooms_sequence(5, 500)
        conf = sg.SegmentConfig(window=15, gamma=0.5, delta=0.03, similarity=l2.SimilarityMapping.GAUSSIAN,
                                boundary=sg.BoundaryPlacement.NCUT)
        result = sg.segment_descriptors(desc, conf)
        seg = result.segments
        assert seg.start[0] == 0 and seg.end[-1] == 499 and np.all(seg.start[1:] == seg.end[:-1] + 1)
        labels = seg.labels(500)
        assert np.all(np.diff(labels) >= 0) and labels[-1] == len(seg) - 1
        assert all(s <= r <= e for s, r, e in zip(seg.start, seg.representative, seg.end, strict=True))
        true_changes = np.flatnonzero(np.diff(room)) + 1
        found = [np.min(np.abs(result.boundaries - c)) <= 5 for c in true_changes] if len(result.boundaries) else []
        assert np.mean(found) >= 0.8

    @pytest.mark.parametrize("seed", [6, 7, 8])
    @pytest.mark.parametrize("placement", list(sg.BoundaryPlacement))
    def test_online_segmenter_equals_batch(self, seed: int, placement: sg.BoundaryPlacement) -> None:
        desc, _ = rooms_sequence(seed, 300)
        conf = sg.SegmentConfig(window=12, gamma=0.5, delta=0.03, boundary=placement, min_segment_frames=4,
                                keyframes=3, degree_frames=40)
        batch = sg.segment_descriptors(desc, conf)
        online = sg.OnlineSegmenter(conf)
        for x in desc:
            online.push(x)
        segs = online.finish()
        assert online.valleys == batch.valleys.tolist()
        np.testing.assert_array_equal(segs.start, batch.segments.start)
        np.testing.assert_array_equal(segs.end, batch.segments.end)
        np.testing.assert_array_equal(segs.representative, batch.segments.representative)
        for a, b in zip(segs.keyframes, batch.segments.keyframes, strict=True):
            np.testing.assert_array_equal(a, b)
        assert np.nanmax(np.abs(np.array(online.lambda2) - batch.lambda2)) < l2.LAMBDA2_TOLERANCE


class TestSpacing:
    def test_dense_frames_keep_the_window_and_keyframes_get_a_shorter_one(self) -> None:
        desc, _ = rooms_sequence(9, 3000)  # rooms of 30-90 frames
        assert sg.spacing_window(desc, 20, 0.3) == 20
        sparse = desc[::10]  # the same walk, every tenth frame: rooms of 3-9 frames
        window = sg.spacing_window(sparse, 20, 0.3)
        assert 3 <= window <= 6
        assert sg.spacing_window(sparse, 20, 0.0) == 20  # 0: the configured window

    def test_fit_scales_the_running_scale_and_is_idempotent(self) -> None:
        desc, _ = rooms_sequence(9, 3000)
        conf = sg.SegmentConfig(window=20, scale_frames=300, window_change=0.3)
        assert sg.fit_to_spacing(desc, conf) is conf
        fitted = sg.fit_to_spacing(desc[::10], conf)
        assert fitted.window < 20 and fitted.scale_frames == round(300 * fitted.window / 20)
        assert sg.fit_to_spacing(desc[::10], fitted) == fitted
        result = sg.segment_descriptors(desc[::10], conf)
        assert result.config == fitted
        assert np.isnan(result.lambda2[:fitted.window - 1]).all() and np.isfinite(result.lambda2[fitted.window - 1])


class TestConfig:
    @pytest.mark.parametrize("change", [{"window": 2}, {"gamma": 1.5}, {"delta": 0.0}, {"kernel_width": 0.0},
                                        {"keyframes": 0}, {"workers": 0}, {"degree_frames": 1},
                                        {"window_change": -0.1}, {"window_change": 2.5}])
    def test_rejects(self, change: dict[str, float]) -> None:
        with pytest.raises(ConfigError):
            dataclasses.replace(sg.SegmentConfig(), **change)

    def test_affinity_in_unit_interval(self) -> None:
        c = np.linspace(-1, 1, 11)
        for mapping in MAPPINGS:
            a = l2.affinity(c, mapping, 0.1)
            assert a.min() >= l2.AFFINITY_FLOOR and a.max() <= 1.0 and np.all(np.diff(a) >= 0)


def _smooth_noise(std: float, n: int, seed: int, frames: int = 11) -> np.ndarray:
    """(n,) noise of standard deviation ``std``, a moving average of white noise over ``frames`` values."""
    white = np.random.default_rng(seed).standard_normal(n + frames - 1)
    return std * np.sqrt(frames) * np.convolve(white, np.ones(frames) / frames, mode="valid")


class TestAdaptiveRule:
    @settings(max_examples=40, deadline=None)
    @given(values=st.lists(st.floats(0.0, 1.1, allow_nan=False), min_size=0, max_size=200),
           frames=st.integers(2, 60))
    def test_running_scale_batch_equals_online(self, values: list[float], frames: int) -> None:
        x = np.array(values)
        online = sg.RunningScale(frames)
        expected = np.array([online.update(v) for v in x])
        np.testing.assert_array_equal(sg.running_scale(x, frames), expected)

    def test_running_scale_is_the_mad_of_past_values(self) -> None:
        x = np.concatenate([np.tile([0.90, 1.00], 100), np.tile([0.95, 0.97], 100)])  # MAD 0.05, then 0.01
        scale = sg.running_scale(x, 50)
        assert np.isnan(scale[:sg.SCALE_STRIDE]).all()
        assert scale[150] == pytest.approx(0.05)
        assert scale[-1] == pytest.approx(0.01)  # the past 50 values only: the first half is forgotten

    @staticmethod
    def _series(depth: float, noise: float, seed: int) -> np.ndarray:
        """A λ2-like series (normalised): plateaus at 0.95 with three dips of ``depth``, plus noise of standard
        deviation ``noise`` that, like λ2 of windows overlapping in all frames but one, is smooth over 11 frames."""
        t = np.arange(600)
        x = 0.95 - sum(depth * np.exp(-0.5 * ((t - c) / 6.0) ** 2) for c in (150, 300, 450))
        return x + _smooth_noise(noise, len(t), seed)

    @pytest.mark.parametrize(("depth", "noise"), [(0.06, 0.002), (0.3, 0.002)])
    def test_quiet_and_sharp_dips_both_count(self, depth: float, noise: float) -> None:
        conf = sg.SegmentConfig(valley_rule=sg.ValleyRule.ADAPTIVE, window=11)
        series = self._series(depth, noise, 1) * l2.lambda2_max(11)
        valleys = sg.detect_valleys(series, 11, conf.gamma, sg.valley_thresholds(series, conf))
        assert len(valleys) == 3 and np.all(np.abs(valleys - [150, 300, 450]) <= 4)
        fixed = dataclasses.replace(conf, valley_rule=sg.ValleyRule.FIXED, delta=0.1)
        found = sg.detect_valleys(series, 11, conf.gamma, sg.valley_thresholds(series, fixed))
        assert len(found) == (3 if depth > 0.1 else 0)  # one δ cannot serve both

    def test_noise_under_the_floor_makes_no_valley(self) -> None:
        """Smooth noise of σ = 0.002 swings by about 0.01 = min_prominence: at most one valley in 600 frames.
        (3 × MAD is about 2σ of the plateau's own noise: above the floor the rule alone does not reject it.)"""
        conf = sg.SegmentConfig(valley_rule=sg.ValleyRule.ADAPTIVE, window=11)
        for seed in range(5):
            series = (0.95 + _smooth_noise(0.002, 600, seed)) * l2.lambda2_max(11)
            assert len(sg.detect_valleys(series, 11, conf.gamma, sg.valley_thresholds(series, conf))) <= 1

    @settings(max_examples=40, deadline=None)
    @given(codes=st.lists(st.integers(0, 1024), min_size=0, max_size=200), power=st.integers(-3, 3),
           shift=st.integers(0, 1024), warm_up=st.integers(0, 12))
    def test_invariant_to_an_affine_change_of_scale(self, codes: list[int], power: int, shift: int,
                                                    warm_up: int) -> None:
        """With γ = 0 and no floor the adaptive rule sees the series only through its own scale: a · x + b
        (a > 0, b ≥ 0: the series stays at or above γ, which then passes every peak; a negative b could sink
        a flat series below it) has the same valleys. Values on a binary grid keep every difference exact."""
        conf = sg.SegmentConfig(valley_rule=sg.ValleyRule.ADAPTIVE, window=10, gamma=0.0, min_prominence=0.0,
                                scale_frames=40)
        x = np.array([np.nan] * warm_up + [c / 1024 for c in codes])
        y = x * 2.0 ** power + shift / 1024
        found = [sg.detect_valleys(s, 10, 0.0, sg.valley_thresholds(s, conf)) for s in (x, y)]
        np.testing.assert_array_equal(*found)

    @settings(max_examples=40, deadline=None)
    @given(values=st.lists(st.floats(0.3, 1.1, allow_nan=False), min_size=0, max_size=300),
           warm_up=st.integers(0, 20), block=st.integers(1, 64))
    def test_batch_equals_online_with_per_frame_delta(self, values: list[float], warm_up: int, block: int) -> None:
        conf = sg.SegmentConfig(valley_rule=sg.ValleyRule.ADAPTIVE, window=10, scale_frames=30)
        series = np.array([np.nan] * warm_up + values)
        deltas = sg.valley_thresholds(series, conf)
        det = sg.ValleyDetector(10, conf.gamma, conf.delta)
        online = [v for v in (det.update(x, d) for x, d in zip(series, deltas, strict=True)) if v is not None]
        x = series / l2.lambda2_max(10)
        finite = np.flatnonzero(np.isfinite(x))
        blocked = finite[sg.detect_valleys_compact(x[finite], conf.gamma, deltas[finite], block=block)]
        np.testing.assert_array_equal(sg.detect_valleys(series, 10, conf.gamma, deltas), online)
        np.testing.assert_array_equal(blocked, online)

    def test_levels_follow_the_detector(self) -> None:
        conf = sg.SegmentConfig(window=11, valley_rule=sg.ValleyRule.FIXED, delta=0.2, gamma=0.8)
        series = np.array([np.nan, 0.9, 1.0, 0.7, 0.6, 0.9]) * l2.lambda2_max(11)
        levels = sg.valley_levels(series, conf)
        assert np.isnan(levels[0])
        np.testing.assert_allclose(levels[1:], [0.7, 0.8, 0.9, 0.8, 0.7])
