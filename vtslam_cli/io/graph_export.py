"""Export a graph for other tools: GraphML (networkx, Gephi, yEd) or node-link JSON (networkx, D3).

Node attributes: ``x``, ``y``, ``theta`` (pose frame), ``gt_x``, ``gt_y``, ``room``, ``category``,
``keyframes`` and ``segments`` (space-separated in GraphML, lists in JSON); edge attributes:
``kind`` and ``length_m``; graph attributes: ``pose_frame`` and ``sequence``. Unknown values (NaN,
no room) are left out in GraphML and are ``null`` in JSON.
"""

from __future__ import annotations

import enum
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from vtslam_cli.core.mapping.graph import Graph
from vtslam_cli.io.artefacts import atomic_path

__all__ = ["ExportFormat", "export_graph", "graph_to_node_link"]

_GRAPHML_NS = "http://graphml.graphdrawing.org/xmlns"


class ExportFormat(str, enum.Enum):
    GRAPHML = "graphml"
    JSON = "json"


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _node_attrs(graph: Graph, row: int) -> dict[str, Any]:
    return {
        "x": float(graph.pose[row, 0]),
        "y": float(graph.pose[row, 1]),
        "theta": float(graph.pose[row, 2]),
        "gt_x": _finite(graph.gt_xy[row, 0]),
        "gt_y": _finite(graph.gt_xy[row, 1]),
        "room": graph.room[row],
        "category": graph.category[row],
        "keyframes": list(graph.keyframes[row]),
        "segments": list(graph.segments[row]),
    }


def graph_to_node_link(graph: Graph) -> dict[str, Any]:
    """The networkx node-link dictionary of ``graph`` (``networkx.node_link_graph`` reads it)."""
    return {
        "directed": False,
        "multigraph": False,
        "graph": {"pose_frame": graph.pose_frame.value, "sequence": graph.sequence},
        "nodes": [{"id": int(node), **_node_attrs(graph, row)} for row, node in enumerate(graph.node_id)],
        "edges": [
            {"source": int(u), "target": int(v), "kind": kind.value, "length_m": float(length)}
            for u, v, kind, length in zip(graph.edge_u, graph.edge_v, graph.edge_kind, graph.edge_length_m,
                                          strict=True)
        ],
    }


_NODE_KEYS = (("x", "double"), ("y", "double"), ("theta", "double"), ("gt_x", "double"), ("gt_y", "double"),
              ("room", "string"), ("category", "string"), ("keyframes", "string"), ("segments", "string"))
_EDGE_KEYS = (("kind", "string"), ("length_m", "double"))
_GRAPH_KEYS = (("pose_frame", "string"), ("sequence", "string"))


def _graphml(graph: Graph) -> bytes:
    ET.register_namespace("", _GRAPHML_NS)
    root = ET.Element(f"{{{_GRAPHML_NS}}}graphml")
    for domain, keys in (("graph", _GRAPH_KEYS), ("node", _NODE_KEYS), ("edge", _EDGE_KEYS)):
        for name, kind in keys:
            ET.SubElement(root, f"{{{_GRAPHML_NS}}}key", {"id": f"{domain[0]}_{name}", "for": domain,
                                                         "attr.name": name, "attr.type": kind})
    g = ET.SubElement(root, f"{{{_GRAPHML_NS}}}graph", {"id": graph.sequence or "G", "edgedefault": "undirected"})

    def data(parent: ET.Element, key: str, value: Any) -> None:
        if value is None:
            return
        text = " ".join(str(v) for v in value) if isinstance(value, list) else repr(value) \
            if isinstance(value, float) else str(value)
        ET.SubElement(parent, f"{{{_GRAPHML_NS}}}data", {"key": key}).text = text

    data(g, "g_pose_frame", graph.pose_frame.value)
    data(g, "g_sequence", graph.sequence)
    for row, node in enumerate(graph.node_id):
        el = ET.SubElement(g, f"{{{_GRAPHML_NS}}}node", {"id": str(int(node))})
        for name, value in _node_attrs(graph, row).items():
            data(el, f"n_{name}", value)
    for i, (u, v, kind, length) in enumerate(zip(graph.edge_u, graph.edge_v, graph.edge_kind, graph.edge_length_m,
                                                  strict=True)):
        el = ET.SubElement(g, f"{{{_GRAPHML_NS}}}edge", {"id": f"e{i}", "source": str(int(u)),
                                                          "target": str(int(v))})
        data(el, "e_kind", kind.value)
        data(el, "e_length_m", float(length))
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def export_graph(graph: Graph, path: Path, fmt: ExportFormat) -> Path:
    """Write ``graph`` to ``path`` in ``fmt`` (atomically)."""
    path = Path(path)
    payload = _graphml(graph) if fmt is ExportFormat.GRAPHML else \
        json.dumps(graph_to_node_link(graph), indent=1).encode("utf-8")
    with atomic_path(path) as tmp:
        tmp.write_bytes(payload)
    return path
