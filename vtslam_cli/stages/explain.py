"""``vtslam explain``: the decisions that made a place, and those where it was passed over."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from vtslam_cli.core.mapping.graph import Decision, Graph
from vtslam_cli.core.result import Result, Section, fmt
from vtslam_cli.errors import InputError
from vtslam_cli.io.graph_store import read_decisions, read_graph

__all__ = ["NodeExplanation", "explain"]


@dataclasses.dataclass(frozen=True)
class NodeExplanation:
    """Why a place is what it is: its own decisions, and the decisions where it was passed over."""

    graph: Graph
    node: int
    own: list[Decision]  # decisions of the segments fused into the node (first visit first)
    considered: list[Decision]  # other segments' decisions that had the node among their candidates

    def as_result(self) -> Result:
        """``vtslam explain``'s report: the node's pose, room and links, then a table of each kind of decision."""
        graph, node = self.graph, self.node
        row = graph.index_of(node)
        x, y, theta = graph.pose[row]
        links = ", ".join(f"{v} ({k.value})" for v, k in graph.neighbours(node)) or "none"
        columns = ("segment", "→ node", "kind", "candidates", "best", "Mahal.", "dist", "sim", "margin")
        sections = tuple(
            Section(title, columns, tuple(_decision_row(d) for d in rows),
                    right=tuple(c for c in columns if c not in ("kind", "candidates")),
                    notes=tuple(_decision_note(d) for d in rows))
            for title, rows in (("decisions of its segments", self.own),
                                ("later places that had it as a candidate", self.considered)) if rows)
        payload = {
            "node": node, "x": float(graph.pose[row, 0]), "y": float(graph.pose[row, 1]),
            "theta": float(graph.pose[row, 2]), "room": graph.room[row], "segments": list(graph.segments[row]),
            "keyframes": list(graph.keyframes[row]),
            "neighbours": [{"node": v, "kind": k.value} for v, k in graph.neighbours(node)],
            "decisions": [_decision_dict(d) for d in self.own],
            "considered_by": [_decision_dict(d) for d in self.considered],
        }
        return Result(
            payload, sections,
            lead=(f"node {node} at ({x:.2f}, {y:.2f}) m, θ {math.degrees(theta):.0f}° ({graph.pose_frame.value} "
                  f"frame); room {graph.room[row] or '?'}; {len(graph.segments[row])} segment(s), "
                  f"{len(graph.keyframes[row])} keyframes", f"linked to: {links}"),
            lines=() if self.considered else ("no later place had this node among its candidates",),
        )


def _decision_dict(d: Decision) -> dict[str, object]:
    """A decision as JSON: every field, its kind by value."""
    return {**dataclasses.asdict(d), "kind": d.kind.value}


def _decision_row(d: Decision) -> tuple[str, ...]:
    """A decision's cells in ``vtslam explain``'s tables."""
    return (str(d.segment), str(d.node), d.kind.value, ", ".join(map(str, d.candidates[:5])) or "—",
            str(d.best_candidate) if d.best_candidate >= 0 else "—", fmt(d.mahalanobis, 2), fmt(d.distance_m, 2),
            fmt(d.visual_similarity), fmt(d.margin))


def _decision_note(d: Decision) -> str:
    """A decision's reason, with the frame pair it matched when it has one."""
    pair = f" [matched frames new {d.frame_new} / old {d.frame_old}]" if d.frame_new >= 0 and d.frame_old >= 0 else ""
    return f"  segment {d.segment}: {d.reason}{pair}"


def explain(run_dir: Path, node: int) -> NodeExplanation:
    """Collect the decisions that made (or passed over) node ``node`` of ``run_dir``'s graph."""
    graph = read_graph(run_dir)
    if node not in set(graph.node_id.tolist()):
        raise InputError(f"node {node} is not in the graph of {run_dir} (ids {int(graph.node_id.min())}…"
                         f"{int(graph.node_id.max())})")
    decisions = read_decisions(run_dir)
    own = [d for d in decisions if d.node == node]
    considered = [d for d in decisions if d.node != node and node in d.candidates]
    return NodeExplanation(graph, node, own, considered)
