"""The report of ``vtslam evaluate map``: a :class:`MapEvaluation`'s figures as one measure → value table.

Beside :mod:`graph_eval` (which computes the figures) so that the evaluation module keeps to the maths;
:meth:`MapEvaluation.as_result` is the one way to it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from vtslam_cli.core.result import Result, Section, fmt

if TYPE_CHECKING:
    from vtslam_cli.core.evaluation.graph_eval import MapEvaluation

__all__ = ["map_result"]


def map_result(scores: MapEvaluation, run: str) -> Result:
    """``vtslam evaluate map``'s report on the map folder ``run``: its payload is ``scores.as_dict()``."""
    s = scores
    rows = (
        ("nodes / edges / segments", f"{s.nodes} / {s.edges} / {s.segments}"),
        ("rooms covered", f"{fmt(s.rooms_covered)} of {s.rooms_visited}"),
        ("node purity", fmt(s.node_purity)),
        ("nodes per room instance", fmt(s.nodes_per_room_instance, 2)),
        ("doorway coverage (1 m)", f"{fmt(s.doorway_coverage)} of {s.doorways_traversed}"),
        ("loop closures (true)",
         f"{s.loop_closures} ({s.lc_true_positives}); {s.revisit_segments} revisiting segments"
         + (f"; {s.loop_ties} tied without fusing" if s.loop_ties else "")
         + (f"; {s.loop_revisits} by geometry alone" if s.loop_revisits else "")),
        ("loop-closure precision / recall / F1 (matched frames)",
         f"{fmt(s.lc_precision)} / {fmt(s.lc_recall)} / {fmt(s.lc_f1)}"),
        ("loop-closure precision / recall (segments)",
         f"{fmt(s.lc_precision_segments)} / {fmt(s.lc_recall_segments)} ({s.lc_true_positives_segments} true)"),
        ("matched-frame gt distance median / max",
         f"{fmt(s.lc_pair_gt_distance_median_m, 2, ' m')} / {fmt(s.lc_pair_gt_distance_max_m, 2, ' m')}"
         + (f"; {s.loop_closures_unpaired} closures without a pair" if s.loop_closures_unpaired else "")),
        ("same-facing revisiting segments",
         f"{fmt(s.same_facing_share)} ({s.revisit_segments_same_facing} of {s.revisit_segments})"),
        ("false-merge rate", fmt(s.false_merge_rate)),
        ("node ATE raw → optimised (SE(2)-aligned)", f"{fmt(s.ate_raw_m, 2, ' m')} → {fmt(s.ate_opt_m, 2, ' m')}"),
        (f"loop-closure recall of the {s.camera} camera", fmt(s.lc_recall_camera)
         + (" (same-facing revisits)" if s.camera == "forward" else "")),
        ("nodes inside their own room (SE(2)-aligned)", fmt(s.nodes_in_own_room)),
        ("edges through walls: straight / driven paths",
         f"{fmt(s.edges_through_walls)} / {fmt(s.edge_paths_through_walls)} "
         f"({s.edges_with_path} of {s.edges} with a path)"),
        ("edges with no traversal behind them", "—" if s.edges_without_traversal is None
         else str(s.edges_without_traversal)),
        ("odometry", s.odometry or "—"),
        ("map size", f"{s.map_bytes / 1024:.1f} KiB"),
    )
    if s.fusion:  # a fused map (vtslam align): its fusions
        f = s.fusion
        rows += (("fusion precision / recall (pairs)",
                  f"{fmt(f['fusion_precision'])} ({f['fusion_true']} of {f['fusions']}) "
                  f"/ {fmt(f['fusion_recall'])} ({f['cross_revisits_fused']} of {f['cross_revisits']})"),
                 ("fusion recall (revisiting segments)",
                  f"{fmt(f['fusion_recall_revisits'])} ({f['revisiting_segments_fused']} of "
                  f"{f['revisiting_segments']})"),
                 ("node ATE over the inputs' (mean / node-weighted)",
                  f"{fmt(f.get('ate_over_inputs_mean'), 2)} / {fmt(f.get('ate_over_inputs_weighted'), 2)} (inputs: "
                  + ", ".join(f"{fmt(a, 2, ' m')} over {n} nodes" for a, n in zip(
                      f.get('input_node_ate_m', ()), f.get('input_nodes', ()), strict=True)) + ")"),)
    title = f"evaluate map {run} ({s.pose_frame} poses)"
    return Result(s.as_dict(), (Section(title, ("measure", "value"), rows, right=("value",)),))
