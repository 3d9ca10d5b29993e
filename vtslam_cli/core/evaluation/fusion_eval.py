"""How good is a fused map (``vtslam align``)? Its fusions and its edges, against the recordings' ground truth.

The per-frame tables of a fused folder hold every recording's frames (ground truth in one frame, room
instances, the fused node of each frame), so the map-level figures of :mod:`.graph_eval` (rooms covered,
doorways, nodes per room instance) are already against the union of what the inputs visited; this module
adds what only a fusion has:

- **Fusion precision**: a fusion (an accepted ``loop`` decision alignment wrote, ``align: …``) ties a frame
  pair as taken at one spot; it is correct when both frames lie in one room instance within ``radius_m``
  (1.5 m) of each other (ground truth).
- **Fusion recall**: the cross-recording revisits — segment pairs of two recordings with a frame pair in one
  room instance within ``radius_m``, for a forward camera also facing the same way (within 45°: only then
  do they share a view) — whose segments ended up in one fused node.
- **Fusion recall over revisiting segments** (``fusion_recall_revisits``): the segments in a cross-recording
  revisit that ended up in one fused node with at least one of the other recordings' segments they revisit,
  as :mod:`.graph_eval` judges a recording's own loop-closure recall (a segment counts as recalled when
  one of its revisits was closed). Two segmentations of one route cut it in different places, so a segment
  shares a spot with 2-4 of the other recording's (3.2 on rendered COLD part A): a fusion of places one to
  one leaves most of those pairs apart, and the pair figure counts each.

- **Node ATE against the inputs'** (:func:`against_inputs`): the fused map's node ATE over the plain mean of
  its inputs' own node ATE (the align issue's reference), and over their node-weighted RMS
  √(Σ nᵢ·ATEᵢ² / Σ nᵢ). A small accurate recording fused with a large one leaves most fused nodes the large
  one's alone, so the plain mean asks the fusion to make places only the large one visited more accurate;
  the weighted one is what the inputs' own maps give those nodes.

Edges with no traversal behind them are a figure of every map (:func:`.graph_eval.undriven_edges`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from vtslam_cli.core.evaluation.graph_eval import segment_revisits
from vtslam_cli.core.evaluation.traversal_eval import frame_recordings
from vtslam_cli.core.mapping.graph import Decision, DecisionKind, Graph, PoseFrame, Trajectory
from vtslam_cli.errors import ShapeError

__all__ = ["FUSION_REASON", "GUARD_REASON", "FusionEvaluation", "against_inputs", "evaluate_fusion",
           "fused_map_evaluation"]

#: Reason prefixes of the decisions alignment writes for its fusions and for those its guard undid.
FUSION_REASON = "align: "
GUARD_REASON = "align guard: "


@dataclasses.dataclass(frozen=True)
class FusionEvaluation:
    """The fused-map figures of ``vtslam evaluate map`` (None where the ground truth needed is missing)."""

    recordings: int
    fusions: int  # accepted fusion decisions with a frame pair
    fusion_true: int
    fusion_precision: float | None
    cross_revisits: int  # cross-recording revisiting segment pairs (same-facing for a forward camera)
    cross_revisits_fused: int
    fusion_recall: float | None
    revisiting_segments: int  # segments in at least one cross-recording revisit
    revisiting_segments_fused: int  # of them, fused with at least one segment they revisit
    fusion_recall_revisits: float | None
    undone_fusions: int  # decisions of the guard (rejected)
    input_nodes: tuple[int, ...] = ()  # each input map's node count, in the order aligned
    input_node_ate_m: tuple[float | None, ...] = ()  # each input map's own node ATE (None: unknown)
    ate_over_inputs_mean: float | None = None  # fused node ATE / the inputs' mean node ATE
    ate_over_inputs_weighted: float | None = None  # fused node ATE / the inputs' node-weighted RMS node ATE

    def as_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


def against_inputs(fusion: FusionEvaluation, fused_ate_m: float | None, input_nodes: Sequence[int],
                   input_ate_m: Sequence[float | None]) -> FusionEvaluation:
    """``fusion`` with the fused map's node ATE ``fused_ate_m`` set against its inputs' own (``input_nodes``,
    ``input_ate_m`` per input); the ratios are None where the fused ATE or any input's is unknown or the
    inputs' reference is zero."""
    if len(input_nodes) != len(input_ate_m):
        raise ShapeError(f"{len(input_nodes)} input node counts for {len(input_ate_m)} input ATE figures")
    over_mean = over_weighted = None
    if (fused_ate_m is not None and len(input_ate_m)
            and all(a is not None and math.isfinite(a) for a in input_ate_m)):
        ate = np.asarray(input_ate_m, dtype=float)
        nodes = np.asarray(input_nodes, dtype=float)
        mean = float(ate.mean())
        weighted = float(np.sqrt(np.sum(nodes * ate**2) / nodes.sum())) if nodes.sum() > 0 else 0.0
        over_mean = fused_ate_m / mean if mean > 0 else None
        over_weighted = fused_ate_m / weighted if weighted > 0 else None
    return dataclasses.replace(fusion, input_nodes=tuple(int(n) for n in input_nodes),
                               input_node_ate_m=tuple(None if a is None else float(a) for a in input_ate_m),
                               ate_over_inputs_mean=over_mean, ate_over_inputs_weighted=over_weighted)


def _fusion_truth(decisions: Sequence[Decision], gt_xy: np.ndarray, room: Sequence[str | None],
                  radius_m: float) -> tuple[int, int]:
    """(fusions with a frame pair, of which correct)."""
    fusions = [d for d in decisions if d.accepted and d.kind is DecisionKind.LOOP
               and d.reason.startswith(FUSION_REASON) and d.frame_new >= 0 and d.frame_old >= 0]
    true = 0
    for d in fusions:
        a, b = gt_xy[d.frame_new], gt_xy[d.frame_old]
        same_room = room[d.frame_new] is not None and room[d.frame_new] == room[d.frame_old]
        if same_room and np.isfinite(a).all() and np.isfinite(b).all() and np.linalg.norm(a - b) <= radius_m:
            true += 1
    return len(fusions), true


def evaluate_fusion(graph: Graph, decisions: Sequence[Decision], trajectory: Trajectory,
                    frame_segment: np.ndarray, room: Sequence[str | None], recording: np.ndarray, *,
                    camera: str = "forward", radius_m: float = 1.5) -> FusionEvaluation:
    """Score a fused map's fusions (see the module docstring).

    ``trajectory`` and ``room`` (N,) cover every recording's frames in the fused numbering,
    ``frame_segment`` (N,) is each frame's segment (−1: none), ``recording`` (N,) its recording.
    """
    n = len(trajectory.frame)
    if len(room) != n or np.shape(frame_segment) != (n,) or np.shape(recording) != (n,):
        raise ShapeError(f"room, frame_segment and recording need one entry per frame ({n})")
    gt_xy = trajectory.gt[:, :2]
    fusions, true = _fusion_truth(decisions, gt_xy, room, radius_m)
    facing = trajectory.gt[:, 2] if camera == "forward" else None
    pairs = segment_revisits(gt_xy, room, np.asarray(frame_segment, np.int64), radius_m=radius_m, min_path_m=0.0,
                             gt_theta=facing, max_dtheta_rad=math.pi / 4)
    seg_recording: dict[int, int] = {}
    for s, r in zip(np.asarray(frame_segment).tolist(), np.asarray(recording).tolist(), strict=True):
        if s >= 0:
            seg_recording.setdefault(int(s), int(r))
    node_of = {s: int(node) for node, segs in zip(graph.node_id.tolist(), graph.segments, strict=True) for s in segs}
    cross = [(s, t) for s, t in pairs if seg_recording.get(s) != seg_recording.get(t)]
    together = [s in node_of and node_of.get(s) == node_of.get(t) for s, t in cross]
    revisiting = {s for pair in cross for s in pair}
    recalled = {s for (a, b), one in zip(cross, together, strict=True) if one for s in (a, b)}
    undone = sum(1 for d in decisions if not d.accepted and d.reason.startswith(GUARD_REASON))
    return FusionEvaluation(
        recordings=len(np.unique(recording)), fusions=fusions, fusion_true=true,
        fusion_precision=true / fusions if fusions else None, cross_revisits=len(cross),
        cross_revisits_fused=sum(together), fusion_recall=sum(together) / len(cross) if cross else None,
        revisiting_segments=len(revisiting), revisiting_segments_fused=len(recalled),
        fusion_recall_revisits=len(recalled) / len(revisiting) if revisiting else None,
        undone_fusions=undone,
    )


def fused_map_evaluation(frame_offsets: Sequence[int] | None, graph: Graph, decisions: Sequence[Decision],
                         trajectory: Trajectory, seg_start: np.ndarray, seg_end: np.ndarray, room: Sequence[str | None],
                         camera: str) -> FusionEvaluation | None:
    """:func:`evaluate_fusion` for a fused folder (``frame_offsets``: each recording's first frame in the fused
    numbering, as its graph manifest lists them); None for a single recording's map."""
    offsets = frame_offsets
    if graph.pose_frame is not PoseFrame.ALIGNED or not offsets or len(offsets) < 2:
        return None
    n = len(trajectory.frame)
    frame_segment = np.full(n, -1, dtype=np.int64)
    for s, (a, b) in enumerate(zip(np.asarray(seg_start).tolist(), np.asarray(seg_end).tolist(), strict=True)):
        frame_segment[a: b + 1] = s
    recording = frame_recordings(offsets, trajectory.frame)
    return evaluate_fusion(graph, decisions, trajectory, frame_segment, room, recording, camera=camera)
