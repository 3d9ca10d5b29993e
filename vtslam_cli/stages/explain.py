"""``vtslam explain``: the decisions that made a place, and those where it was passed over."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from vtslam_cli.core.mapping.graph import Decision, Graph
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
