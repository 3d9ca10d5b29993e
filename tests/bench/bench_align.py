"""``vtslam align`` speed: fuse two 1,000-node maps (3 keyframes per node, 1024-d descriptors) in under 10 s.

The two recordings walk the same 40 × 25 lattice of places row by row and column by column, each in
its own odometry frame, so registration, association, the joint optimisation (2,000 poses) and the
fusion all run at full size. Measured through the core, as the stage adds only reading and writing.
"""

from __future__ import annotations

import time

from tests.support.synthetic_maps import make_recording, make_world, snake_route
from vtslam_cli.core.mapping.align import AlignConfig, align_graphs, offset_frames

TARGET_S = 10.0


def run(report) -> None:
    world = make_world(rows=25, cols=40, dim=1024, seed=0)
    a = make_recording(world, snake_route(world, "rows"), seed=1, sequence="a", drift_m=0.05)
    b = make_recording(world, snake_route(world, "cols"), seed=2, sequence="b", drift_m=0.05,
                       world_from_frame=(0.9, 12.0, -7.0))
    graphs = [a.graph, offset_frames(b.graph, 10_000)]
    start = time.perf_counter()
    result = align_graphs(graphs, AlignConfig())
    elapsed = time.perf_counter() - start
    report("align two 1,000-node maps", f"{elapsed:.2f} s ({a.graph.num_nodes} + {b.graph.num_nodes} nodes → "
           f"{result.graph.num_nodes}, {result.registrations[1].inliers} inliers)", f"< {TARGET_S:.0f} s",
           elapsed < TARGET_S)
