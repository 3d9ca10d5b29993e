import json
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from tests.support.graphs import small_graph
from vtslam_cli.io.graph_export import ExportFormat, export_graph


@pytest.mark.parametrize("fmt", list(ExportFormat))
def test_round_trip_through_networkx(tmp_path: Path, fmt: ExportFormat) -> None:
    graph = small_graph()
    path = export_graph(graph, tmp_path / f"g.{fmt.value}", fmt)
    if fmt is ExportFormat.GRAPHML:
        g = nx.read_graphml(path, node_type=int)
    else:
        g = nx.node_link_graph(json.loads(path.read_text()), edges="edges")
    assert sorted(g.nodes) == graph.node_id.tolist()
    assert g.graph["pose_frame"] == "odometry"
    for row, node in enumerate(graph.node_id.tolist()):
        data = g.nodes[node]
        np.testing.assert_allclose([data["x"], data["y"], data["theta"]], graph.pose[row])
        assert data.get("room") == graph.room[row]
        keyframes = data["keyframes"]
        if isinstance(keyframes, str):
            keyframes = [int(k) for k in keyframes.split()]
        assert tuple(keyframes) == graph.keyframes[row]
        if np.isnan(graph.gt_xy[row, 0]):
            assert data.get("gt_x") is None
    kinds = {(min(u, v), max(u, v)): d["kind"] for u, v, d in g.edges(data=True)}
    assert kinds == {(min(u, v), max(u, v)): k.value for u, v, k in
                     zip(graph.edge_u.tolist(), graph.edge_v.tolist(), graph.edge_kind, strict=True)}
