"""``vtslam align`` speed (#23): two 1,000-node maps in under 10 s; five recordings incrementally.

Two maps: the recordings walk the same 40 × 25 lattice of places row by row and column by column,
each in its own odometry frame, so registration, association, the joint optimisation (2,000 poses)
and the fusion all run at full size (the synthetic views are a place's whichever way it is crossed, so they
are aligned as such: ``EITHER_WAY``; with the forward camera's heading test, rows and columns would share
almost no view and fuse nothing). Measured through the core, as the stage adds only reading and
writing.

Five recordings (300 places each, alternately row- and column-wise, each in its own frame) through
the stage, run folders in and out: all at once, then incrementally (A+B, then that map + C, … + E)
both ways the stage offers. Kept whole (``--no-expand``) each step aligns the map so far as one input
with the new recording; the target, ≤ 1.5 × all at once, is for this. Expanded (the default when the
sources are unchanged) each step re-aligns every recording, so that its result is exactly the
all-at-once one: that costs the sum of aligning 2, 3, 4 and 5 recordings, reported without a target.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from tests.support.synthetic_maps import EITHER_WAY, make_recording, make_world, snake_route, write_recording
from vtslam_cli.core.mapping.align import AlignConfig, align_graphs, offset_frames
from vtslam_cli.stages import align as align_stage

TARGET_S = 10.0
INCREMENTAL_TARGET = 1.5


def run(report) -> None:
    world = make_world(rows=25, cols=40, dim=1024, seed=0)
    a = make_recording(world, snake_route(world, "rows"), seed=1, sequence="a", drift_m=0.05)
    b = make_recording(world, snake_route(world, "cols"), seed=2, sequence="b", drift_m=0.05,
                       world_from_frame=(0.9, 12.0, -7.0))
    graphs = [a.graph, offset_frames(b.graph, 10_000)]
    start = time.perf_counter()
    result = align_graphs(graphs, EITHER_WAY)
    elapsed = time.perf_counter() - start
    report("align two 1,000-node maps", f"{elapsed:.2f} s ({a.graph.num_nodes} + {b.graph.num_nodes} nodes → "
           f"{result.graph.num_nodes}, {result.registrations[1].inliers} inliers)", f"< {TARGET_S:.0f} s",
           elapsed < TARGET_S)
    _incremental(report)


def _timed(conf: AlignConfig, inputs: list[Path], out: Path, *, expand: bool = True) -> tuple[float, int]:
    start = time.perf_counter()
    result = align_stage.run(conf, inputs, out, expand=expand)
    return time.perf_counter() - start, result.nodes


def _incremental(report) -> None:
    world = make_world(rows=15, cols=20, dim=1024, seed=0)
    conf = EITHER_WAY
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        runs = [write_recording(root / f"r{k}", make_recording(
            world, snake_route(world, "rows" if k % 2 == 0 else "cols"), seed=k + 1, sequence=f"r{k}",
            drift_m=0.05, world_from_frame=(0.3 * k, 3.0 * k, -2.0 * k)).graph) for k in range(5)]
        at_once, nodes_once = _timed(conf, runs, root / "at-once")
        totals = {}
        for expand in (False, True):
            tag = "expanded" if expand else "whole"
            fused, total = runs[0], 0.0
            for k in range(1, 5):
                seconds, nodes = _timed(conf, [fused, runs[k]], root / f"{tag}{k}", expand=expand)
                fused, total = root / f"{tag}{k}", total + seconds
            totals[tag] = (total, nodes)
    whole, nodes_whole = totals["whole"]
    report("align five recordings at once", f"{at_once:.2f} s (5 × {world.xy.shape[0]} places → {nodes_once} nodes)")
    report("align five incrementally, map kept whole / at once",
           f"{whole / at_once:.2f}× ({whole:.2f} s, {nodes_whole} nodes)", f"≤ {INCREMENTAL_TARGET}×",
           whole / at_once <= INCREMENTAL_TARGET)
    expanded, nodes_expanded = totals["expanded"]
    report("align five incrementally, expanded (exact) / at once",
           f"{expanded / at_once:.2f}× ({expanded:.2f} s, {nodes_expanded} nodes)")
