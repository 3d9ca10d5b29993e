"""build-graph speed: a generated 100,000-frame recording in ≤ 60 s, and a flat per-frame cost.

Both recordings tour the same synthetic building (a corridor with eight offices, drifting odometry,
256-d descriptors clustered by room, segments cut at room changes) until they are 10,000 and
100,000 frames long; the stage runs on run folders written as the upstream stages would, so the
time includes reading the artefacts and writing the graph. Measured one after the other in this
process: time(100k) ≤ 12 × time(10k).
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from tests.support.graph_world import make_world, write_run
from vtslam_cli.core.mapping.graph_build import GraphConfig
from vtslam_cli.stages import build_graph as stage


def _timed_build(frames: int, root: Path) -> tuple[float, int, int]:
    world = make_world(rooms_per_side=4, laps=1, seed=3, dim=256, min_frames=frames)
    run = write_run(world, root / f"run{frames}")
    start = time.perf_counter()
    result = stage.run(GraphConfig(), run)
    return time.perf_counter() - start, len(world.frames), result.loop_closures


def run(report: Callable[..., None]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        small, n_small, loops_small = _timed_build(10_000, Path(tmp))
        large, n_large, loops_large = _timed_build(100_000, Path(tmp))
    report("build-graph 10k frames", f"{small:.1f} s ({n_small} frames, {loops_small} loop closures)")
    report("build-graph 100k frames", f"{large:.1f} s ({n_large} frames, {loops_large} loop closures)", "≤ 60 s",
           large <= 60.0)
    ratio = large / small
    report("build-graph time(100k) / time(10k)", f"{ratio:.1f}×", "≤ 12×", ratio <= 12.0)
