import json
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from tests.support.graphs import small_graph
from vtslam_cli.io.graph_export import ExportFormat, export_graph


@pytest.mark.parametrize("fmt", [ExportFormat.GRAPHML, ExportFormat.JSON])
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


def _labelled_world(tmp_path: Path) -> Path:
    import dataclasses

    from tests.support.semantic_maps import write_world
    from vtslam_cli.core.semantics.config import LabelConfig
    from vtslam_cli.io.config import load_config, section
    from vtslam_cli.stages import label as label_stage

    run = write_world(tmp_path / "run")
    label_stage.run(dataclasses.replace(section(load_config(), "label", LabelConfig), detector="groundtruth"), run)
    return run


@pytest.fixture(scope="module")
def labelled_world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _labelled_world(tmp_path_factory.mktemp("export"))


def _labels(run: Path) -> list:
    from vtslam_cli.io.graph_store import read_graph_manifest
    from vtslam_cli.io.labels_store import read_labels

    return read_labels(run, read_graph_manifest(run))[0]


def test_tmap2_is_valid_against_the_published_schema_and_keeps_the_map(labelled_world: Path, tmp_path: Path) -> None:
    import jsonschema
    import yaml

    from tests.support.shared_data import REPO
    from vtslam_cli.io.graph_store import read_graph

    graph = read_graph(labelled_world)
    labels = _labels(labelled_world)
    path = export_graph(graph, tmp_path / "map.tmap2.yaml", ExportFormat.TMAP2, labels)
    tmap = yaml.safe_load(path.read_text(encoding="utf-8"))
    schema = yaml.safe_load((REPO / "tests" / "data" / "tmap2_schema.yaml").read_text(encoding="utf-8"))
    jsonschema.validate(tmap, schema)
    bad = {**tmap, "meta": {"last_updated": "08-03-2026_12-00-00"}}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)
    nodes = {entry["node"]["name"]: entry["node"] for entry in tmap["nodes"]}
    assert len(nodes) == graph.num_nodes
    for row, node in enumerate(graph.node_id.tolist()):
        pose = nodes[f"node{node}"]["pose"]
        theta = 2 * np.arctan2(pose["orientation"]["z"], pose["orientation"]["w"])
        np.testing.assert_allclose([pose["position"]["x"], pose["position"]["y"]], graph.pose[row, :2])
        assert abs(np.angle(np.exp(1j * (theta - graph.pose[row, 2])))) < 1e-9
    directed = {(name, e["node"]) for name, n in nodes.items() for e in n["edges"]}
    expected = {(f"node{u}", f"node{v}") for u, v in zip(graph.edge_u.tolist(), graph.edge_v.tolist(), strict=True)}
    assert directed == expected | {(b, a) for a, b in expected}
    by_node = {label.node: label for label in labels}
    for node in graph.node_id.tolist():
        semantics = nodes[f"node{node}"]["properties"]["semantics"]
        assert semantics["room_type"] == by_node[node].room_type
        assert semantics["objects"] == list(by_node[node].objects.objects)


def test_hydra_scene_graph_loads_back_with_spark_dsg(labelled_world: Path, tmp_path: Path) -> None:
    dsg = pytest.importorskip("spark_dsg")
    from vtslam_cli.io.graph_export import room_groups
    from vtslam_cli.io.graph_store import read_graph

    graph = read_graph(labelled_world)
    labels = _labels(labelled_world)
    path = export_graph(graph, tmp_path / "map.dsg.json", ExportFormat.HYDRA, labels)
    scene = dsg.DynamicSceneGraph.load(str(path))
    places = {n.id.category_id: n for n in scene.get_layer(dsg.DsgLayers.PLACES).nodes}
    assert sorted(places) == graph.node_id.tolist()
    for row, node in enumerate(graph.node_id.tolist()):
        np.testing.assert_allclose(places[node].attributes.position[:2], graph.pose[row, :2])
        assert places[node].attributes.metadata.get()["vtslam_node"] == node
    place_edges = {(min(e.source, e.target), max(e.source, e.target))
                   for e in scene.get_layer(dsg.DsgLayers.PLACES).edges}
    expected = {tuple(sorted((dsg.NodeSymbol("p", u).value, dsg.NodeSymbol("p", v).value)))
                for u, v in zip(graph.edge_u.tolist(), graph.edge_v.tolist(), strict=True)}
    assert place_edges == expected
    rooms = list(scene.get_layer(dsg.DsgLayers.ROOMS).nodes)
    groups = room_groups(graph, labels)
    assert len(rooms) == len(groups) > 1
    assert sorted(r.attributes.name for r in rooms) == sorted(name for name, _ in groups)
    for room in rooms:
        children = {dsg.NodeSymbol(c).category_id for c in room.children()}
        assert children == set(room.attributes.metadata.get()["places"])
    objects = list(scene.get_layer(dsg.DsgLayers.OBJECTS).nodes)
    assert len(objects) == sum(len(label.objects.objects) for label in labels) > 0
    for obj in objects:
        place = places[obj.attributes.metadata.get()["seen_at"]]
        assert obj.id.value in set(place.children())
        np.testing.assert_allclose(obj.attributes.position, place.attributes.position)


def test_room_groups_split_rooms_of_one_type_not_joined(tmp_path: Path) -> None:
    from vtslam_cli.io.graph_export import room_groups

    graph = small_graph()
    groups = room_groups(graph)
    assert all(len({graph.room[r] for r in rows}) == 1 for _, rows in groups)
    assert sum(len(rows) for _, rows in groups) == sum(r is not None for r in graph.room)
