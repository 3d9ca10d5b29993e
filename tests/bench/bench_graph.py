"""build-graph speed: a generated 100,000-frame recording in ≤ 60 s, and a flat per-frame cost.

Both recordings tour the same synthetic building (a corridor with eight offices, drifting odometry,
256-d descriptors clustered by room, segments cut at room changes) until they are 10,000 and
100,000 frames long; the stage runs on run folders written as the upstream stages would, so the
time includes reading the artefacts and writing the graph. Measured in this process, the two sizes taking
turns, best of ``REPEATS`` each (one run each swung the ratio between 7.9× and 14.1× on this shared machine,
the code unchanged): time(100k) ≤ 12 × time(10k).
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from tests.support.graph_world import make_world, write_run
from vtslam_cli.core.mapping.graph_build import GraphConfig
from vtslam_cli.stages import build_graph as stage

#: each size's best of this many builds is reported
REPEATS = 2


def _world_run(frames: int, root: Path) -> tuple[Path, int]:
    """A run folder of the synthetic tour at least ``frames`` long, and its frame count."""
    world = make_world(rooms_per_side=4, laps=1, seed=3, dim=256, min_frames=frames)
    return write_run(world, root / f"run{frames}"), len(world.frames)


def _timed_build(run: Path) -> tuple[float, int]:
    start = time.perf_counter()
    result = stage.run(GraphConfig(), run, overwrite=True)
    return time.perf_counter() - start, result.loop_closures


def run(report: Callable[..., None]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        (run_small, n_small), (run_large, n_large) = (_world_run(n, Path(tmp)) for n in (10_000, 100_000))
        timings = [(_timed_build(run_small), _timed_build(run_large)) for _ in range(REPEATS)]
    (small, loops_small), (large, loops_large) = (min(t[i] for t in timings) for i in (0, 1))
    report("build-graph 10k frames", f"{small:.1f} s ({n_small} frames, {loops_small} loop closures; best of "
           f"{REPEATS})")
    report("build-graph 100k frames", f"{large:.1f} s ({n_large} frames, {loops_large} loop closures; best of "
           f"{REPEATS})", "≤ 60 s", large <= 60.0)
    ratio = large / small
    report("build-graph time(100k) / time(10k)", f"{ratio:.1f}×", "≤ 12×", ratio <= 12.0)
