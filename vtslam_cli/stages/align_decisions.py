"""The fused map's decision log: every input's decisions renumbered, one accepted ``loop`` decision per node
alignment fused into a place, and one rejected decision per fusion the guard undid (what ``vtslam explain``
shows for a fused map's nodes)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
import pyarrow as pa

from vtslam_cli.core.evaluation.fusion_eval import FUSION_REASON, GUARD_REASON
from vtslam_cli.core.mapping.align import AlignResult
from vtslam_cli.core.mapping.graph import Decision, DecisionKind, Graph
from vtslam_cli.io.graph_store import read_decisions

__all__ = ["FusionInput", "fusion_decisions"]


class FusionInput(Protocol):
    """What the decision log needs of an input of the align stage."""

    run_dir: Path
    graph: Graph
    frame_offset: int
    segment_offset: int


def _representatives(item: FusionInput, table: pa.Table | None) -> dict[int, int]:
    """Input segment id → its representative frame, both in the fused numbering (empty without a table)."""
    if table is None:
        return {}
    segments = table.column("segment").to_numpy().astype(np.int64) + item.segment_offset
    frames = table.column("representative").to_numpy().astype(np.int64) + item.frame_offset
    return dict(zip(segments.tolist(), frames.tolist(), strict=True))


def fusion_decisions(inputs: Sequence[FusionInput], result: AlignResult, fused_of: list[dict[int, int]],
               segments_tables: Sequence[pa.Table | None]) -> list[Decision]:
    """Every input's decisions on the fused nodes, then one accepted closure per node alignment fused.

    Every member of a fused place beyond its first (of another input, or another node of the same input) was
    fused into it, tied to another member (``AlignResult.evidence``). Its decision records the frame pair
    that "same place" factor says were taken at one spot — the two members' most alike shared views, or the
    representatives of their first visits where they share none — so that ``vtslam evaluate map`` judges it
    like any loop closure.
    """
    out: list[Decision] = []
    for k, item in enumerate(inputs):
        for d in read_decisions(item.run_dir):
            out.append(dataclasses.replace(
                d,
                segment=d.segment + item.segment_offset,
                node=fused_of[k].get(d.node, -1),
                candidates=tuple(fused_of[k].get(c, -1) for c in d.candidates),
                best_candidate=fused_of[k].get(d.best_candidate, -1),
                frame_new=d.frame_new + item.frame_offset if d.frame_new >= 0 else -1,
                frame_old=d.frame_old + item.frame_offset if d.frame_old >= 0 else -1,
            ))
    representative = [_representatives(item, table) for item, table in zip(inputs, segments_tables, strict=True)]
    evidence = {e.member: e for e in result.evidence}

    def first_visit(member: tuple[int, int]) -> tuple[int, int] | None:
        """(first segment on the fused timeline, its representative frame) of a member; None without segments."""
        k, node = member
        own = inputs[k].graph.segments[result.registered[k].index_of(node)]
        if not own:
            return None
        first = min(own) + inputs[k].segment_offset
        return first, representative[k].get(first, -1)

    for row, group in enumerate(result.members):
        fused_id = int(result.graph.node_id[row])
        for member in group[1:]:
            visit = first_visit(member)
            if visit is None:
                continue
            tie = evidence.get(member)
            partner = tie.partner if tie is not None else group[0]
            partner_visit = first_visit(partner)
            if tie is not None and tie.member_frame >= 0 and tie.partner_frame >= 0:
                frame_new, frame_old = tie.member_frame, tie.partner_frame
            elif partner_visit is not None and visit[1] >= 0 and partner_visit[1] >= 0:
                frame_new, frame_old = visit[1], partner_visit[1]
            else:
                frame_new = frame_old = -1
            out.append(Decision(
                segment=visit[0], node=fused_id, candidates=(fused_id,),
                best_candidate=fused_id, mahalanobis=float("nan"), visual_similarity=float("nan"),
                margin=float("nan"), accepted=True, kind=DecisionKind.LOOP,
                reason=f"{FUSION_REASON}{inputs[member[0]].graph.sequence or member[0]} fused into a place of "
                       f"{inputs[partner[0]].graph.sequence or partner[0]}",
                frame_new=frame_new, frame_old=frame_old,
            ))
    out.extend(_undone_decisions(inputs, result, fused_of))
    return sorted(out, key=lambda d: d.segment)


def _undone_decisions(inputs: Sequence[FusionInput], result: AlignResult, fused_of: list[dict[int, int]]
                      ) -> list[Decision]:
    """One rejected decision per fusion the guard undid: the node that left, the place it left (candidate)."""
    out = []
    for undo in result.undone:
        item = inputs[undo.input]
        own = item.graph.segments[item.graph.index_of(undo.node)]
        place = fused_of[undo.place[0][0]][undo.place[0][1]] if undo.place else -1
        why = (f"{undo.sequence or undo.input}'s own odometry and closures: χ² rose {undo.value:.1f} > "
               f"{undo.limit:.1f}" if undo.reason == "odometry" else
               f"its members stayed {undo.value:.2f} m apart > {undo.limit:.2f} m")
        out.append(Decision(
            segment=(min(own) + item.segment_offset) if own else -1, node=fused_of[undo.input][undo.node],
            candidates=(place,) if place >= 0 else (), best_candidate=place, mahalanobis=float("nan"),
            visual_similarity=float("nan"), margin=float("nan"), accepted=False, kind=DecisionKind.NEW,
            reason=f"{GUARD_REASON}fusion into node {place} undone ({why}; tie residual {undo.residual:.1f} σ)",
        ))
    return out


