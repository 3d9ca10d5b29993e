"""λ2 of every 30-frame window: the vectorised stage against the thesis's per-frame ``numpy.linalg.eig`` loop.

Both run in this process on the same descriptors at the default encoder's dimension and at 256; the loop
is timed on the first frames only (it is slow) and the two results are compared there. The descriptors
resemble the default encoder's: a walk through rooms whose descriptors share a common direction, so that
cosines between rooms are about 0.5 and λ2 spans 0.63–1.03 as on rendered COLD (0.71–1.03). A second
figure uses the plain walk (rooms orthogonal), where a tenth of the windows span two rooms joined by
floor affinities only (λ2 ≈ 1e-12) and are solved densely so that the order of such values stays exact.
Each side runs three times, interleaved, and its best run counts (as ``timeit`` reports): on a shared
virtual machine one run of either side was seen to vary by ±25 %. Both paths run with one BLAS thread
(the vectorised path parallelises over its own worker processes; BLAS threads on these small products
only contend). Each figure reports the 1-minute load average when it was
taken and the CPU time per frame (all threads and workers), which a busy machine inflates less than the
wall-clock rate.
Memory: peak traced allocation of the vectorised path for 10,000 vs 40,000 frames (it must stay flat:
chunks, not the whole sequence).
"""

from __future__ import annotations

import dataclasses
import os
import time
import tracemalloc
from collections.abc import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from tests.support.segment_data import rooms_sequence
from vtslam_cli.core.mapping.lambda2 import (
    LAMBDA2_TOLERANCE,
    SimilarityMapping,
    window_lambda2,
    window_lambda2_reference,
)
from vtslam_cli.core.mapping.segment import SegmentConfig, ValleyRule, segment_descriptors, spacing_window

WINDOW = 30
ENCODER_DIM = 2688  # efficientnet-lite0-spp, the default encoder
REFERENCE_FRAMES = 600
REPEATS = 3  # each side's best of this many runs is reported


def encoder_like_sequence(seed: int, n_frames: int, dim: int) -> np.ndarray:
    """(N, dim) float32 unit descriptors: :func:`rooms_sequence` plus a shared direction (cosine c → (1 + c)/2)."""
    desc, _ = rooms_sequence(seed, n_frames, dim=dim, rooms=12)
    shared = np.random.default_rng(seed + 1000).standard_normal(dim)
    out = desc.astype(np.float64) + shared / np.linalg.norm(shared)
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return out.astype(np.float32)


def _cpu_seconds() -> float:
    """CPU time of this process and of its ended worker processes."""
    times = os.times()
    return times.user + times.system + times.children_user + times.children_system


def _speed(report: Callable[..., None], desc: np.ndarray, label: str, targets: bool) -> None:
    conf = SegmentConfig(window=WINDOW)
    mapping, width = conf.similarity, conf.kernel_width
    frames = len(desc)
    window_lambda2(desc[:2000], WINDOW, mapping, width, workers=conf.workers)  # warm caches and threads
    load = os.getloadavg()[0]
    fast_runs, ref_runs = [], []
    for _ in range(REPEATS):  # interleaved, so that a slow spell of the machine hits both alike
        start, cpu = time.perf_counter(), _cpu_seconds()
        fast, stats = window_lambda2(desc, WINDOW, mapping, width, chunk_frames=conf.chunk_frames,
                                     workers=conf.workers)
        fast_runs.append((time.perf_counter() - start, _cpu_seconds() - cpu))
        with threadpool_limits(limits=1, user_api="blas"):  # as the vectorised path: tiny products, no BLAS threads
            start, cpu = time.perf_counter(), time.process_time()
            ref = window_lambda2_reference(desc[:REFERENCE_FRAMES], WINDOW, mapping, width)
            ref_runs.append((time.perf_counter() - start, time.process_time() - cpu))
    (fast_s, fast_cpu), (ref_s, ref_cpu) = min(fast_runs), min(ref_runs)
    fast_rate = frames / fast_s
    ref_rate = REFERENCE_FRAMES / ref_s
    err = float(np.nanmax(np.abs(fast[:REFERENCE_FRAMES] - ref)))
    tag = f"{label}, D={desc.shape[1]}, n={WINDOW}, {conf.workers} workers"
    cpu_note = f"{fast_cpu / frames * 1e6:.1f} CPU µs/frame, load {load:.1f}"
    measured = f"{fast_rate:,.0f} frames/s ({cpu_note}; {stats.dense} of {stats.windows} windows solved densely)"
    if targets:
        report(f"segment λ2 vectorised ({tag})", measured, "≥ 100,000 frames/s", fast_rate >= 100_000)
    else:
        report(f"segment λ2 vectorised ({tag})", measured)
    report(f"segment λ2 thesis loop ({label}, D={desc.shape[1]}, n={WINDOW}, 1 thread)",
           f"{ref_rate:,.0f} frames/s ({ref_cpu / REFERENCE_FRAMES * 1e6:.0f} CPU µs/frame)")
    ratio = fast_rate / ref_rate
    if targets:
        report(f"segment λ2 speed-up ({tag})", f"{ratio:,.0f}×", "≥ 50×", ratio >= 50)
    else:
        report(f"segment λ2 speed-up ({tag})", f"{ratio:,.0f}×")
    report(f"segment λ2 max |vectorised − loop| ({tag})", f"{err:.1e}", f"≤ {LAMBDA2_TOLERANCE:.0e}",
           err <= LAMBDA2_TOLERANCE)


def _peak_bytes(frames: int) -> int:
    desc, _ = rooms_sequence(12, frames, dim=256, rooms=12)
    tracemalloc.start()
    window_lambda2(desc, WINDOW, SimilarityMapping.GAUSSIAN, 0.1, chunk_frames=4096, workers=1)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def _rule_cost(report: Callable[..., None], desc: np.ndarray) -> None:
    """The whole batch stage (λ2, valleys, boundaries, keyframes) with the adaptive rule against the fixed δ:
    interleaved, best of each; the adaptive rule's running MAD must add under 10 %."""
    fixed = SegmentConfig(window=WINDOW, valley_rule=ValleyRule.FIXED)
    adaptive = dataclasses.replace(fixed, valley_rule=ValleyRule.ADAPTIVE)
    segment_descriptors(desc[:2000], adaptive)  # warm caches and workers
    runs: dict[str, list[float]] = {"fixed": [], "adaptive": []}
    for _ in range(REPEATS):
        for name, conf in (("fixed", fixed), ("adaptive", adaptive)):
            start = time.perf_counter()
            segment_descriptors(desc, conf)
            runs[name].append(time.perf_counter() - start)
    fixed_s, adaptive_s = min(runs["fixed"]), min(runs["adaptive"])
    extra = adaptive_s / fixed_s - 1
    report(f"segment stage, adaptive valley rule vs fixed δ (encoder-like, {len(desc):,} frames)",
           f"{fixed_s:.2f} s → {adaptive_s:.2f} s ({extra:+.1%}, load {os.getloadavg()[0]:.1f})", "< +10 %",
           extra < 0.10)
    fit_runs = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        spacing_window(desc, WINDOW, 0.3)
        fit_runs.append(time.perf_counter() - start)
    fit_s = min(fit_runs)
    report(f"segment window fitted to the frame spacing (window_change 0.3, {len(desc):,} frames)",
           f"{fit_s * 1e3:.0f} ms ({fit_s / fixed_s:+.1%} of the fixed-δ stage)", "< +10 %", fit_s / fixed_s < 0.10)


def run(report: Callable[..., None]) -> None:
    _speed(report, encoder_like_sequence(11, 20_000, ENCODER_DIM), "encoder-like", targets=True)
    _speed(report, encoder_like_sequence(11, 50_000, 256), "encoder-like", targets=True)
    _speed(report, rooms_sequence(11, 20_000, dim=ENCODER_DIM, rooms=12)[0], "orthogonal rooms", targets=False)
    _rule_cost(report, encoder_like_sequence(11, 20_000, ENCODER_DIM))
    small, large = _peak_bytes(10_000), _peak_bytes(40_000)
    ratio = large / small
    report("segment λ2 peak memory 40k vs 10k frames (D=256)",
           f"{small / 2**20:.1f} MiB → {large / 2**20:.1f} MiB (×{ratio:.2f}; output array included)",
           "flat (× ≤ 1.5)", ratio <= 1.5)
