"""Export a graph for other tools: GraphML (networkx, Gephi, yEd), node-link JSON (networkx, D3), a
topological-navigation map (``.tmap2.yaml``, the LCAS topological_navigation stack) or a Hydra scene
graph (``spark_dsg`` JSON: places, rooms and objects layers).

Node attributes: ``x``, ``y``, ``theta`` (pose frame), ``gt_x``, ``gt_y``, ``room``, ``category``,
``keyframes`` and ``segments`` (space-separated in GraphML, lists in JSON); edge attributes:
``kind`` and ``length_m``; graph attributes: ``pose_frame`` and ``sequence``. Unknown values (NaN,
no room) are left out in GraphML and are ``null`` in JSON.
"""

from __future__ import annotations

import datetime as dt
import enum
import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from vtslam_cli.core.mapping.graph import Graph
from vtslam_cli.errors import ModelUnavailableError
from vtslam_cli.io.artefacts import atomic_path

if TYPE_CHECKING:
    from vtslam_cli.io.labels_store import NodeLabel

__all__ = [
    "ExportFormat",
    "export_graph",
    "export_map",
    "graph_to_node_link",
    "graph_to_scene_graph",
    "graph_to_tmap2",
    "room_groups",
]

_GRAPHML_NS = "http://graphml.graphdrawing.org/xmlns"


class ExportFormat(str, enum.Enum):
    GRAPHML = "graphml"
    JSON = "json"
    TMAP2 = "tmap2"
    HYDRA = "hydra"

    @property
    def suffix(self) -> str:
        """The file name ending an export of this format takes by default."""
        return {"tmap2": ".tmap2.yaml", "hydra": ".dsg.json"}.get(self.value, f".{self.value}")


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


def _node_name(node: int) -> str:
    return f"node{int(node)}"


def _labels_by_node(labels: Sequence[NodeLabel] | None) -> dict[int, NodeLabel]:
    return {} if labels is None else {label.node: label for label in labels}


#: Goal tolerances written into every tmap2 node (m, rad): a place is reached anywhere near its pose.
TMAP2_XY_TOLERANCE_M = 0.5
TMAP2_YAW_TOLERANCE_RAD = 2 * math.pi
#: Half the side of the square region (``verts``) around each tmap2 node, in metres.
TMAP2_REGION_HALF_M = 0.5


def graph_to_tmap2(graph: Graph, labels: Sequence[NodeLabel] | None = None, *, name: str | None = None,
                   now: dt.datetime | None = None) -> dict[str, Any]:
    """The topological_navigation map (tmap2) of ``graph``: one node per place with its pose in frame ``map``,
    an edge each way for every map edge (tmap2 edges are directed), the room type and objects of a labelled
    node in its ``properties``."""
    name = name or graph.sequence or "vtslam"
    stamp = (now or dt.datetime.now(dt.timezone.utc)).strftime("%Y-%m-%d_%H-%M-%S")
    by_node = _labels_by_node(labels)
    out_edges: dict[int, list[dict[str, Any]]] = {int(n): [] for n in graph.node_id}
    for u, v, kind, length in zip(graph.edge_u, graph.edge_v, graph.edge_kind, graph.edge_length_m, strict=True):
        for a, b in ((int(u), int(v)), (int(v), int(u))):
            out_edges[a].append({
                "edge_id": f"{_node_name(a)}_{_node_name(b)}", "node": _node_name(b), "action": "move_base",
                "properties": {"kind": kind.value, "length_m": round(float(length), 4)},
            })
    h = TMAP2_REGION_HALF_M
    nodes = []
    for row, node in enumerate(graph.node_id):
        node = int(node)
        x, y, theta = (float(v) for v in graph.pose[row])
        properties: dict[str, Any] = {"xy_goal_tolerance": TMAP2_XY_TOLERANCE_M,
                                      "yaw_goal_tolerance": round(TMAP2_YAW_TOLERANCE_RAD, 4)}
        label = by_node.get(node)
        if label is not None:
            properties["semantics"] = {"room_type": label.room_type, "objects": list(label.objects.objects),
                                       "sentence": label.sentence}
        if graph.room[row] is not None:
            properties["ground_truth_room"] = graph.room[row]
        nodes.append({
            "meta": {"map": name, "node": _node_name(node), "pointset": name},
            "node": {
                "name": _node_name(node),
                "parent_frame": "map",
                "pose": {"position": {"x": x, "y": y, "z": 0.0},
                         "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2), "w": math.cos(theta / 2)}},
                "properties": properties,
                "edges": out_edges[node],
                "verts": [{"x": -h, "y": -h}, {"x": h, "y": -h}, {"x": h, "y": h}, {"x": -h, "y": h}],
            },
        })
    return {"meta": {"last_updated": stamp, "pose_frame": graph.pose_frame.value}, "metric_map": name,
            "name": name, "pointset": name, "nodes": nodes}


def room_groups(graph: Graph, labels: Sequence[NodeLabel] | None = None) -> list[tuple[str, list[int]]]:
    """Rooms as (name, node rows): connected runs of the map's nodes that share a room.

    A node's room is its labelled room type when the map is labelled, else its ground-truth room
    instance when the recording has one; a node with neither is in no room. Two places of one room type
    joined by no path through that type are two rooms (two offices).
    """
    by_node = _labels_by_node(labels)
    key: list[str | None] = []
    for row, node in enumerate(graph.node_id):
        label = by_node.get(int(node))
        key.append(label.room_type if labels is not None and label is not None else
                   None if labels is not None else graph.room[row])
    row_of = {int(n): i for i, n in enumerate(graph.node_id)}
    parent = list(range(graph.num_nodes))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for u, v in zip(graph.edge_u, graph.edge_v, strict=True):
        a, b = row_of[int(u)], row_of[int(v)]
        if key[a] is not None and key[a] == key[b]:
            parent[find(a)] = find(b)
    groups: dict[int, list[int]] = {}
    for row in range(graph.num_nodes):
        if key[row] is not None:
            groups.setdefault(find(row), []).append(row)
    return [(str(key[rows[0]]), rows) for rows in sorted(groups.values())]


def graph_to_scene_graph(graph: Graph, labels: Sequence[NodeLabel] | None = None) -> Any:
    """A Hydra scene graph (``spark_dsg.DynamicSceneGraph``) of ``graph``.

    Places layer: a place per node (symbol ``p``, the node id) at its pose, the map's edges between them.
    Rooms layer: a room per :func:`room_groups` group (symbol ``R``) at its places' mean, parent of them.
    Objects layer: per labelled node, an object per class it saw (symbol ``O``) at the place, child of it
    (a topological map knows where an object was seen, not where it stands). Node metadata keep vtslam's
    ids, kinds, room types and counts.
    """
    try:
        import numpy as np
        import spark_dsg as dsg
    except ImportError:
        raise ModelUnavailableError("the hydra export needs spark-dsg: pip install 'vtslam[hydra]'") from None
    scene = dsg.DynamicSceneGraph()
    symbols = {}
    for row, node in enumerate(graph.node_id):
        attrs = dsg.PlaceNodeAttributes()
        attrs.position = np.array([graph.pose[row, 0], graph.pose[row, 1], 0.0])
        attrs.name = _node_name(int(node))
        attrs.metadata.set({"vtslam_node": int(node), "theta": float(graph.pose[row, 2]),
                            "keyframes": [int(k) for k in graph.keyframes[row]],
                            "ground_truth_room": graph.room[row]})
        symbols[int(node)] = dsg.NodeSymbol("p", int(node))
        scene.add_node(dsg.DsgLayers.PLACES, symbols[int(node)], attrs)
    for u, v, kind, length in zip(graph.edge_u, graph.edge_v, graph.edge_kind, graph.edge_length_m, strict=True):
        info = dsg.EdgeAttributes()
        info.weighted, info.weight = True, float(length)
        info.metadata.set({"kind": kind.value, "length_m": float(length)})
        scene.insert_edge(symbols[int(u)], symbols[int(v)], info)
    for index, (room, rows) in enumerate(room_groups(graph, labels)):
        attrs = dsg.RoomNodeAttributes()
        attrs.position = np.array([*graph.pose[rows, :2].mean(axis=0), 0.0])
        attrs.name = room
        attrs.metadata.set({"room": room, "places": [int(graph.node_id[r]) for r in rows]})
        symbol = dsg.NodeSymbol("R", index)
        scene.add_node(dsg.DsgLayers.ROOMS, symbol, attrs)
        for r in rows:
            scene.insert_edge(symbol, symbols[int(graph.node_id[r])])
    count = 0
    row_of = {int(n): i for i, n in enumerate(graph.node_id)}
    for label in labels or ():
        row = row_of.get(label.node)
        if row is None:
            continue
        for cls, detections in zip(label.objects.objects, label.objects.counts, strict=True):
            attrs = dsg.ObjectNodeAttributes()
            attrs.position = np.array([graph.pose[row, 0], graph.pose[row, 1], 0.0])
            attrs.name = cls
            attrs.metadata.set({"class": cls, "detections": int(detections), "seen_at": label.node})
            symbol = dsg.NodeSymbol("O", count)
            scene.add_node(dsg.DsgLayers.OBJECTS, symbol, attrs)
            scene.insert_edge(symbols[label.node], symbol)
            count += 1
    return scene


def export_graph(graph: Graph, path: Path, fmt: ExportFormat, labels: Sequence[NodeLabel] | None = None) -> Path:
    """Write ``graph`` (with its node labels, when given: tmap2 and hydra use them) to ``path`` in ``fmt``
    (atomically)."""
    path = Path(path)
    if fmt is ExportFormat.HYDRA:
        scene = graph_to_scene_graph(graph, labels)
        with atomic_path(path) as tmp:
            json_tmp = tmp.with_name(tmp.name + ".json")  # spark_dsg picks its encoding by the suffix
            try:
                scene.save(str(json_tmp), include_mesh=False)
                json_tmp.replace(tmp)
            finally:
                json_tmp.unlink(missing_ok=True)
        return path
    if fmt is ExportFormat.GRAPHML:
        payload = _graphml(graph)
    elif fmt is ExportFormat.TMAP2:
        payload = yaml.safe_dump(graph_to_tmap2(graph, labels), sort_keys=False, allow_unicode=True).encode()
    else:
        payload = json.dumps(graph_to_node_link(graph), indent=1).encode("utf-8")
    with atomic_path(path) as tmp:
        tmp.write_bytes(payload)
    return path


def export_map(run_dir: Path, path: Path, fmt: ExportFormat) -> Graph:
    """Write the map of ``run_dir`` to ``path`` in ``fmt``: its graph, with the node labels of ``vtslam label``
    where the folder has them (checked against the graph, as every reader of the labels checks them)."""
    from vtslam_cli.io.graph_store import read_graph, read_graph_manifest
    from vtslam_cli.io.labels_store import read_labels
    from vtslam_cli.io.schemas import LABELS

    graph = read_graph(run_dir)
    labels = read_labels(run_dir, read_graph_manifest(run_dir))[0] if LABELS.path(run_dir).exists() else None
    export_graph(graph, path, fmt, labels)
    return graph
