"""Places from the valleys of λ2 (after Boal & Sánchez-Miralles): valleys, boundaries, segments, keyframes.

λ2 of the window of the last n frames (see :mod:`vtslam_cli.core.mapping.lambda2`) is high while the window
shows one place and falls when a new place enters it. A peak of at least γ followed by a fall and a rise of
δ (fixed, or measured against the series' own running MAD) is a valley; each valley starts a segment, whose
representative and keyframes are the frames of largest degree. :func:`segment_descriptors` is the batch
stage on arrays and :class:`OnlineSegmenter` the same computed frame by frame.
"""

from __future__ import annotations

import collections
import dataclasses
import enum
from collections.abc import Sequence

import numpy as np
from numpy.lib.stride_tricks import as_strided
from threadpoolctl import threadpool_limits

from vtslam_cli.core.mapping.lambda2 import (
    Lambda2Stats,
    SimilarityMapping,
    affinity,
    check_descriptors,
    lambda2_max,
    window_affinity,
    window_lambda2,
    window_matrix_lambda2,
)
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.errors import ConfigError

__all__ = [
    "BoundaryPlacement",
    "OnlineSegmenter",
    "RunningScale",
    "SegmentConfig",
    "SegmentResult",
    "Segments",
    "ValleyDetector",
    "ValleyRule",
    "best_split",
    "boundaries_from_valleys",
    "detect_valleys",
    "fit_to_spacing",
    "segment_descriptors",
    "segments_from_boundaries",
    "select_keyframes",
    "spacing_window",
    "valley_levels",
    "valley_thresholds",
]

#: Frame pairs per lag whose median distance measures the frame spacing (evenly spread over the sequence).
SPACING_PAIRS = 256
#: The adaptive rule's running scale is recomputed every this many values (it changes slowly; a median per
#: value would cost more than λ2 itself).
SCALE_STRIDE = 16


class ValleyRule(str, enum.Enum):
    """How deep a valley of λ2 must be (its fall below the peak before it, and its rise after it)."""

    FIXED = "fixed"  # δ, a fraction of n/(n−1) (the thesis; needs tuning per lab and camera)
    ADAPTIVE = "adaptive"  # prominence × the series' own running MAD, at least min_prominence


class BoundaryPlacement(str, enum.Enum):
    """Where a segment starts once a valley is found."""

    VALLEY = "valley"  # at the valley's frame (the thesis)
    NCUT = "ncut"  # at the best normalised-cut split of the valley frame's window


@dataclasses.dataclass(frozen=True)
class SegmentConfig:
    """Configuration of ``vtslam segment`` (section ``segment:`` of the config)."""

    window: int = 30  # frames n in the sliding window (at most: fewer on sparse frames, see window_change)
    window_change: float = 0.0  # > 0: fewest frames whose ends differ by this median cosine distance; 0: window
    gamma: float = 0.5  # minimum peak of λ2 before a valley, as a fraction of n/(n−1)
    delta: float = 0.05  # valley_rule fixed: minimum fall (opens) and rise (closes), as a fraction of n/(n−1)
    valley_rule: ValleyRule = ValleyRule.FIXED
    prominence: float = 3.0  # adaptive: fall and rise in multiples of the running MAD of λ2 / (n/(n−1))
    min_prominence: float = 0.01  # adaptive: the least fall and rise (fraction of n/(n−1)) on a still series
    scale_frames: int = 300  # adaptive: the running scale is the median over this many past values
    similarity: SimilarityMapping = SimilarityMapping.CLIPPED_COSINE
    kernel_width: float = 0.1  # width of the gaussian mapping (1 − cosine units)
    boundary: BoundaryPlacement = BoundaryPlacement.VALLEY
    keyframes: int = 3  # keyframes per segment, the representative included
    min_segment_frames: int = 1  # a boundary closer than this to the previous one is dropped
    degree_frames: int = 2000  # at most this many frames of a segment enter the representative's degree
    chunk_frames: int = 8192  # frames processed at once (memory is flat in the number of frames)
    workers: int = 2  # processes computing λ2 (forked on Linux; threads elsewhere)

    def __post_init__(self) -> None:
        if self.window < 3:
            raise ConfigError(f"segment.window must be at least 3 frames, got {self.window}")
        if not 0.0 <= self.window_change <= 2.0:
            raise ConfigError(f"segment.window_change must lie in [0, 2] (a cosine distance), got {self.window_change}")
        if not 0.0 <= self.gamma <= 1.0 or not 0.0 < self.delta <= 1.0:
            raise ConfigError(f"segment.gamma must lie in [0, 1] and delta in (0, 1], got {self.gamma}, {self.delta}")
        if self.kernel_width <= 0:
            raise ConfigError(f"segment.kernel_width must be positive, got {self.kernel_width}")
        if not self.prominence > 0 or not 0 <= self.min_prominence <= 1 or self.scale_frames < 2:
            raise ConfigError("segment.prominence must be positive, min_prominence in [0, 1] and scale_frames ≥ 2, "
                              f"got {self.prominence}, {self.min_prominence}, {self.scale_frames}")
        if self.keyframes < 1 or self.min_segment_frames < 1 or self.degree_frames < 2:
            raise ConfigError("segment.keyframes, min_segment_frames must be ≥ 1 and degree_frames ≥ 2, got "
                             f"{self.keyframes}, {self.min_segment_frames}, {self.degree_frames}")
        if self.chunk_frames < 1 or self.workers < 1:
            raise ConfigError(f"segment.chunk_frames and workers must be ≥ 1, got {self.chunk_frames}, {self.workers}")



class RunningScale:
    """The adaptive rule's scale, fed one normalised λ2 value at a time: the median absolute deviation (MAD)
    of the last values.

    The scale that applies to value i is the MAD of the last ``frames`` values before it, recomputed every
    :data:`SCALE_STRIDE` values (NaN before the first recomputation). It is how much λ2 varies in this very
    sequence: small along one corridor, larger on a real walk past many places, larger still on a render
    whose rooms differ sharply; and it follows an affine change of the series (a · x + b has a times the
    scale), so valleys measured in it do not depend on the series' level or spread. :func:`running_scale`
    is the same over a whole series.
    """

    def __init__(self, frames: int) -> None:
        self.values: collections.deque[float] = collections.deque(maxlen=frames)
        self.count = 0  # values seen
        self.scale = np.nan

    def update(self, x: float) -> float:
        """Feed the next finite value; returns the scale that applies to it."""
        if self.count and self.count % SCALE_STRIDE == 0:
            past = np.fromiter(self.values, dtype=np.float64)
            self.scale = float(np.median(np.abs(past - np.median(past))))
        self.values.append(float(x))
        self.count += 1
        return self.scale


def running_scale(x: np.ndarray, frames: int) -> np.ndarray:
    """:class:`RunningScale` over an all-finite series ``x`` (M,) at once; returns (M,) float64 (NaN at first).

    The MADs are taken every :data:`SCALE_STRIDE` values: over strided views of ``x`` (no copy) for all
    full windows at once, and in a short loop over the first, shorter ones.
    """
    x = np.asarray(x, dtype=np.float64)
    m = len(x)
    out = np.full(m, np.nan)
    starts = np.arange(SCALE_STRIDE, m, SCALE_STRIDE)  # value j (and the next stride) uses x[j − frames : j]
    if not len(starts):
        return out
    mads = np.empty(len(starts))
    full = starts >= frames
    for k in np.flatnonzero(~full):
        past = x[:starts[k]]
        mads[k] = np.median(np.abs(past - np.median(past)))
    if full.any():
        first = int(np.flatnonzero(full)[0])
        views = as_strided(x[int(starts[first]) - frames:], shape=(len(starts) - first, frames),
                           strides=(SCALE_STRIDE * x.itemsize, x.itemsize), writeable=False)
        centre = np.median(views, axis=1)
        mads[first:] = np.median(np.abs(views - centre[:, None]), axis=1)
    out[SCALE_STRIDE:] = np.repeat(mads, SCALE_STRIDE)[:m - SCALE_STRIDE]
    return out


def valley_thresholds(lambda2: np.ndarray, config: SegmentConfig) -> np.ndarray:
    """The depth δ (fraction of n/(n−1)) a valley needs at every frame (N,): ``delta`` for the fixed rule;
    for the adaptive one max(min_prominence, prominence × running MAD); NaN during the warm-up and
    while the running scale is still unknown (no valley opens or closes there)."""
    x = np.asarray(lambda2, dtype=np.float64) / lambda2_max(config.window)
    finite = np.isfinite(x)
    out = np.full(len(x), np.nan)
    if config.valley_rule is ValleyRule.FIXED:
        out[finite] = config.delta
        return out
    scale = running_scale(x[finite], config.scale_frames)
    out[finite] = np.maximum(config.prominence * scale, config.min_prominence)
    out[finite] = np.where(np.isfinite(scale), out[finite], np.nan)
    return out


class ValleyDetector:
    """The thesis's online peak/valley detector, fed one λ2 value at a time.

    Values are taken relative to λ2's maximum n/(n−1). A peak of at least γ followed by a fall of at least
    δ below it opens a valley; a rise of δ above the valley's minimum closes it and yields the minimum's
    frame. The current value is compared (the thesis compared the previous one, a one-frame lag); NaN
    values (the warm-up) are skipped. δ is fixed, or given with each value (the adaptive rule; a NaN δ
    opens and closes nothing). :attr:`level` is the value the series must cross next (for figures).
    """

    def __init__(self, window: int, gamma: float, delta: float) -> None:
        self.scale = lambda2_max(window)
        self.gamma = gamma
        self.delta = delta
        self.frame = -1
        self.in_valley = False
        self.peak = -np.inf
        self.minimum = np.inf
        self.minimum_frame = -1
        self.level = np.nan

    def update(self, lambda2: float, delta: float | None = None) -> int | None:
        """Feed the λ2 of the next frame (and its δ, else the fixed one); returns the frame of a valley that
        this value closes, else None."""
        self.frame += 1
        if not np.isfinite(lambda2):
            return None
        d = self.delta if delta is None else float(delta)
        x = float(lambda2) / self.scale
        if not self.in_valley:
            self.peak = max(self.peak, x)
            self.level = self.peak - d if self.peak >= self.gamma else np.nan
            if self.peak >= self.gamma and x <= self.peak - d:
                self.in_valley = True
                self.minimum, self.minimum_frame = x, self.frame
                self.level = x + d
            return None
        if x < self.minimum:
            self.minimum, self.minimum_frame = x, self.frame
            self.level = x + d
            return None
        self.level = self.minimum + d
        if x >= self.minimum + d:
            self.in_valley = False
            self.peak = x
            self.level = x - d
            return self.minimum_frame
        return None


def detect_valleys(lambda2: np.ndarray, window: int, gamma: float, delta: float | np.ndarray) -> np.ndarray:
    """The frames :class:`ValleyDetector` yields for the whole series, found with array scans.

    Each phase (looking for a fall, then for a rise) is one vectorised search over the rest of the series
    instead of a Python step per frame. ``delta`` is one δ or one per frame (N,) (see
    :func:`valley_thresholds`). Returns (K,) int64 frames of the valley minima, increasing.
    """
    x = np.asarray(lambda2, dtype=np.float64) / lambda2_max(window)
    finite = np.flatnonzero(np.isfinite(x))  # the online detector skips the others
    d = np.asarray(delta, dtype=np.float64)
    d = d[finite] if d.ndim else d
    return finite[detect_valleys_compact(x[finite], gamma, d)].astype(np.int64)


def detect_valleys_compact(x: np.ndarray, gamma: float, delta: float | np.ndarray, block: int = 1024) -> np.ndarray:
    """:func:`detect_valleys` on an all-finite series already divided by n/(n−1) (``delta``: one or (M,))."""
    valleys: list[int] = []
    n = len(x)
    d = np.broadcast_to(np.asarray(delta, dtype=np.float64), (n,))
    i = 0
    peak = -np.inf
    while i < n:
        # looking for a fall of δ below a peak ≥ γ
        opened = -1
        while i < n:
            e = min(i + block, n)
            cm = np.maximum(np.maximum.accumulate(x[i:e]), peak)
            hit = np.flatnonzero((cm >= gamma) & (x[i:e] <= cm - d[i:e]))
            if hit.size:
                opened = i + int(hit[0])
                break
            peak = float(cm[-1])
            i = e
        if opened < 0:
            break
        # in the valley: looking for a rise of δ above the running minimum
        j = opened
        minimum = np.inf
        minimum_frame = -1
        closed = -1
        while j < n:
            e = min(j + block, n)
            seg = x[j:e]
            cmin = np.minimum(np.minimum.accumulate(seg), minimum)
            hit = np.flatnonzero(seg >= cmin + d[j:e])
            upto = int(hit[0]) if hit.size else len(seg)
            if upto:
                local = int(np.argmin(seg[:upto]))
                if seg[local] < minimum:
                    minimum, minimum_frame = float(seg[local]), j + local
            if hit.size:
                closed = j + int(hit[0])
                break
            j = e
        if closed < 0:
            break
        valleys.append(minimum_frame)
        peak = float(x[closed])
        i = closed + 1
    return np.asarray(valleys, dtype=np.int64)


def valley_levels(lambda2: np.ndarray, config: SegmentConfig) -> np.ndarray:
    """(N,) the normalised value λ2 had to cross at every frame (peak − δ to open a valley, minimum + δ to
    close it; NaN where no valley can open), by the online detector: what ``vtslam plot lambda2`` draws."""
    deltas = valley_thresholds(lambda2, config)
    detector = ValleyDetector(config.window, config.gamma, config.delta)
    out = np.full(len(lambda2), np.nan)
    for t, (value, d) in enumerate(zip(np.asarray(lambda2, dtype=np.float64), deltas, strict=True)):
        detector.update(value, d)
        if np.isfinite(value):
            out[t] = detector.level
    return out


# ---------------------------------------------------------------------------------------------------------
# Boundaries, segments, keyframes


def best_split(a: np.ndarray) -> int:
    """The split s (1 … n−1) of a window's frames into [0, s) and [s, n) with the smallest normalised cut."""
    n = len(a)
    d = a.sum(axis=1)
    vol = np.cumsum(d)[:-1]  # (n−1,) volume of [0, s), s = 1 … n−1
    prefix = np.zeros((n + 1, n + 1))
    prefix[1:, 1:] = np.cumsum(np.cumsum(a, axis=0), axis=1)
    s = np.arange(1, n)
    cut = prefix[s, n] - prefix[s, s]  # Σ_{i<s, j≥s} a_ij
    total = d.sum()
    ncut = cut / vol + cut / (total - vol)
    return int(s[np.argmin(ncut)])


def boundaries_from_valleys(
    valleys: Sequence[int], splits: Sequence[int], window: int, placement: BoundaryPlacement, min_frames: int,
) -> np.ndarray:
    """First frames of the segments after the first: one per valley, increasing, ``min_frames`` apart.

    ``splits[i]`` is :func:`best_split` of the window ending at ``valleys[i]`` (used by ``ncut``).
    """
    out: list[int] = []
    previous = 0
    for valley, split in zip(valleys, splits, strict=True):
        start = int(valley) if placement is BoundaryPlacement.VALLEY else int(valley) - window + 1 + int(split)
        if start - previous >= min_frames:
            out.append(start)
            previous = start
    return np.asarray(out, dtype=np.int64)


@dataclasses.dataclass(frozen=True)
class Segments:
    """Consecutive segments covering frames 0 … N−1."""

    start: np.ndarray  # (S,) int64 first frame
    end: np.ndarray  # (S,) int64 last frame (inclusive)
    representative: np.ndarray  # (S,) int64 frame with the largest degree within the segment
    keyframes: tuple[np.ndarray, ...]  # (S,) each (K_s,) int64 increasing frames, representative included

    def __len__(self) -> int:
        return len(self.start)

    def labels(self, n_frames: int) -> np.ndarray:
        """Segment id of every frame (N,) int64."""
        out = np.zeros(n_frames, dtype=np.int64)
        for i, s in enumerate(self.start[1:], start=1):
            out[s:] = i
        return out


def _segment_degrees(desc: np.ndarray, frames: np.ndarray, partners: np.ndarray, mapping: SimilarityMapping,
                     kernel_width: float) -> np.ndarray:
    """Σ over ``partners`` (excluding the frame itself) of the affinity of each of ``frames``."""
    x = np.asarray(desc[frames], dtype=np.float64)
    y = np.asarray(desc[partners], dtype=np.float64)
    out = np.zeros(len(frames))
    for b in range(0, len(frames), 1024):
        a = affinity(x[b:b + 1024] @ y.T, mapping, kernel_width)
        a[frames[b:b + 1024, None] == partners[None, :]] = 0.0
        out[b:b + 1024] = a.sum(axis=1)
    return out


def select_keyframes(
    desc: np.ndarray, start: int, end: int, count: int, mapping: SimilarityMapping, kernel_width: float,
    degree_frames: int = 2000,
) -> tuple[int, np.ndarray]:
    """Representative (largest degree within the segment) and ``count`` keyframes spread over [start, end].

    The segment is cut into ``count`` equal parts; each contributes its frame of largest degree (degree
    over the whole segment, or over ``degree_frames`` frames spread evenly when it is longer), so the
    representative is always among the keyframes.
    """
    frames = np.arange(start, end + 1)
    if len(frames) <= 1:
        return int(start), frames.astype(np.int64)
    partners = frames if len(frames) <= degree_frames else start + np.unique(
        np.linspace(0, end - start, degree_frames).round().astype(np.int64))
    degree = _segment_degrees(desc, frames, partners, mapping, kernel_width)
    representative = int(frames[np.argmax(degree)])
    parts = np.array_split(np.arange(len(frames)), min(count, len(frames)))
    picks = {int(frames[p[np.argmax(degree[p])]]) for p in parts if len(p)}
    return representative, np.asarray(sorted(picks), dtype=np.int64)


def segments_from_boundaries(
    desc: np.ndarray, boundaries: np.ndarray, config: SegmentConfig,
) -> Segments:
    """Segments between consecutive boundaries, each with its representative and keyframes."""
    n_frames = len(desc)
    starts = np.concatenate([[0], np.asarray(boundaries, dtype=np.int64)]).astype(np.int64)
    ends = np.concatenate([starts[1:] - 1, [n_frames - 1]]).astype(np.int64)
    reps: list[int] = []
    keys: list[np.ndarray] = []
    for s, e in zip(starts, ends, strict=True):
        r, k = select_keyframes(desc, int(s), int(e), config.keyframes, config.similarity, config.kernel_width,
                                config.degree_frames)
        reps.append(r)
        keys.append(k)
    return Segments(starts, ends, np.asarray(reps, dtype=np.int64), tuple(keys))


@dataclasses.dataclass(frozen=True)
class SegmentResult:
    """Everything ``vtslam segment`` computes for one sequence."""

    lambda2: np.ndarray  # (N,) float64, NaN during the warm-up
    valleys: np.ndarray  # (K,) int64 frames of the λ2 minima
    boundaries: np.ndarray  # (S−1,) int64 first frames of segments 1 … S−1
    segments: Segments
    stats: Lambda2Stats
    config: SegmentConfig  # the configuration used: window and scale_frames fitted to the frame spacing

    @property
    def is_valley(self) -> np.ndarray:
        """(N,) bool: the frame is a valley minimum."""
        out = np.zeros(len(self.lambda2), dtype=bool)
        out[self.valleys] = True
        return out


def _valley_splits(desc: np.ndarray, valleys: np.ndarray, config: SegmentConfig) -> list[int]:
    n = config.window
    return [best_split(window_affinity(desc[v - n + 1:v + 1], config.similarity, config.kernel_width))
            for v in valleys]


def spacing_window(desc: np.ndarray, window: int, change: float) -> int:
    """The window fitted to the frame spacing: the fewest frames n (3 ≤ n ≤ ``window``) whose first and last
    differ by a median cosine distance of at least ``change``; ``window`` when none does or ``change`` is 0.

    Dense frames (a render at 10 Hz) change little from one to the next and keep ``window``; keyframes several
    images apart (a real tour's) reach the same change of view in a few frames, and a window of ``window``
    of them would span several places. The median is over :data:`SPACING_PAIRS` pairs per lag.
    """
    n_frames = len(desc)
    if change <= 0:
        return window
    for lag in range(2, min(window, n_frames)):
        t = np.unique(np.linspace(0, n_frames - 1 - lag, min(SPACING_PAIRS, n_frames - lag)).round().astype(np.int64))
        # float32 is ample for a median against a threshold, and copies half the bytes
        cosine = np.einsum("ij,ij->i", np.asarray(desc[t], np.float32), np.asarray(desc[t + lag], np.float32))
        if np.median(1.0 - cosine) >= change:
            return lag + 1
    return window


def fit_to_spacing(desc: np.ndarray, config: SegmentConfig) -> SegmentConfig:
    """``config`` with its window (:func:`spacing_window`) and the adaptive rule's running-scale length
    (in proportion) fitted to the frame spacing of ``desc``. Fitting a fitted configuration changes nothing."""
    window = spacing_window(desc, config.window, config.window_change)
    if window == config.window:
        return config
    scale_frames = max(2, round(config.scale_frames * window / config.window))
    return dataclasses.replace(config, window=window, scale_frames=scale_frames)


def segment_descriptors(desc: np.ndarray, config: SegmentConfig, progress: ProgressFn = no_progress
                        ) -> SegmentResult:
    """The batch stage on arrays: window fitted to the spacing, λ2 of every window, valleys, boundaries,
    segments and keyframes.

    Args:
        desc: (N, D) L2-normalised descriptors in frame order.
        config: the segment configuration.
        progress: called with (frames done, N) while λ2 is computed.
    """
    desc = check_descriptors(desc)
    config = fit_to_spacing(desc, config)
    with threadpool_limits(limits=1, user_api="blas"):  # many small products: BLAS threads only contend
        lam, stats = window_lambda2(desc, config.window, config.similarity, config.kernel_width,
                                    chunk_frames=config.chunk_frames, workers=config.workers, progress=progress)
        valleys = detect_valleys(lam, config.window, config.gamma, valley_thresholds(lam, config))
        boundaries = boundaries_from_valleys(valleys, _valley_splits(desc, valleys, config), config.window,
                                             config.boundary, config.min_segment_frames)
        segments = segments_from_boundaries(desc, boundaries, config)
    return SegmentResult(lam, valleys, boundaries, segments, stats, config)


class OnlineSegmenter:
    """The same segmentation computed frame by frame, as a robot would: one descriptor in, λ2 out.

    Each frame's window matrix is solved on its own with a dense symmetric eigensolver, the valley
    detector is fed the value at once, and a segment is closed (with its keyframes) as soon as the next
    one starts. :meth:`finish` closes the last one. It keeps the descriptors of the open segment only.
    The window is ``config.window`` as given: it cannot see the frame spacing ahead (pass the configuration
    :func:`fit_to_spacing` gives on the first frames, or set ``window_change`` to 0 to compare with the batch).
    """

    def __init__(self, config: SegmentConfig) -> None:
        self.config = config
        self.detector = ValleyDetector(config.window, config.gamma, config.delta)
        self.scale = RunningScale(config.scale_frames)
        self.recent: collections.deque[np.ndarray] = collections.deque(maxlen=config.window)
        self.frame = -1
        self.segment_start = 0
        self.segment_desc: list[np.ndarray] = []
        self.valley_split = -1
        self.lambda2: list[float] = []
        self.valleys: list[int] = []
        self.boundaries: list[int] = []
        self.closed: list[tuple[int, int, int, np.ndarray]] = []

    def push(self, descriptor: np.ndarray) -> float:
        """Add the next frame's descriptor (D,); returns its λ2 (NaN during the warm-up)."""
        cfg = self.config
        self.frame += 1
        x = np.asarray(descriptor, dtype=np.float64)
        self.recent.append(x)
        self.segment_desc.append(x)
        lam = np.nan
        a = None
        if len(self.recent) == cfg.window:
            a = window_affinity(np.stack(self.recent), cfg.similarity, cfg.kernel_width)
            lam = window_matrix_lambda2(a)
        self.lambda2.append(lam)
        was_min = self.detector.minimum_frame
        valley = self.detector.update(lam, self._delta(lam))
        if a is not None and self.detector.in_valley and self.detector.minimum_frame != was_min:
            self.valley_split = best_split(a)  # the window of the newest minimum
        if valley is not None:
            self.valleys.append(valley)
            start = valley if cfg.boundary is BoundaryPlacement.VALLEY else valley - cfg.window + 1 + self.valley_split
            previous = self.boundaries[-1] if self.boundaries else 0
            if start - previous >= cfg.min_segment_frames:
                self._close(start)
        return lam

    def _delta(self, lam: float) -> float:
        """δ for this frame's value (see :func:`valley_thresholds`)."""
        cfg = self.config
        if not np.isfinite(lam) or cfg.valley_rule is ValleyRule.FIXED:
            return cfg.delta
        scale = self.scale.update(lam / lambda2_max(cfg.window))
        return max(cfg.prominence * scale, cfg.min_prominence) if np.isfinite(scale) else np.nan

    def _close(self, next_start: int) -> None:
        cfg = self.config
        seg = np.stack(self.segment_desc[:next_start - self.segment_start])
        rep, keys = select_keyframes(seg, 0, len(seg) - 1, cfg.keyframes, cfg.similarity, cfg.kernel_width,
                                     cfg.degree_frames)
        self.closed.append((self.segment_start, next_start - 1, self.segment_start + rep, self.segment_start + keys))
        self.segment_desc = self.segment_desc[next_start - self.segment_start:]
        self.boundaries.append(next_start)
        self.segment_start = next_start

    def finish(self) -> Segments:
        """Close the open segment and return all segments."""
        if self.segment_desc:
            self._close(self.frame + 1)
            self.boundaries.pop()
        return Segments(
            np.asarray([c[0] for c in self.closed], dtype=np.int64),
            np.asarray([c[1] for c in self.closed], dtype=np.int64),
            np.asarray([c[2] for c in self.closed], dtype=np.int64),
            tuple(np.asarray(c[3], dtype=np.int64) for c in self.closed),
        )
