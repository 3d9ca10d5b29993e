import dataclasses
import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from tests.support.graphs import small_graph
from vtslam_cli.core.mapping.graph import Decision, DecisionKind, EdgeKind, Graph, PoseFrame, Trajectory
from vtslam_cli.errors import ArtefactError, ShapeError
from vtslam_cli.io.artefacts import file_sha256, manifest_path
from vtslam_cli.io.graph_store import (
    decisions_from_table,
    decisions_to_table,
    graph_is_fresh,
    read_decisions,
    read_graph,
    read_graph_manifest,
    read_trajectory,
    write_graph,
)
from vtslam_cli.io.schemas import DECISIONS, EDGES, NODES


def decisions() -> list[Decision]:
    return [
        Decision(0, 0, (), -1, float("nan"), float("nan"), float("nan"), False, DecisionKind.FIRST, "first place"),
        Decision(4, 7, (7, 1), 7, 1.5, 0.93, 0.2, True, DecisionKind.LOOP, "visual confirmation", 0.8,
                 (1.5, 2.5), (0.93, 0.73), (0.4, 1.2), frame_new=9, frame_old=1, loop_offset=(1.8, -0.2, 0.05)),
    ]


def trajectory() -> Trajectory:
    n = 4
    poses = np.arange(n * 3, dtype=float).reshape(n, 3)
    return Trajectory(np.arange(n), poses, poses + 1, np.full((n, 3), np.nan), np.array([0, 0, 1, -1]))


def write(tmp_path: Path, graph: Graph | None = None) -> Path:
    write_graph(tmp_path, graph or small_graph(), stage="build-graph", config={"a": 1}, inputs={"frames": "x"},
                decisions=decisions(), trajectory=trajectory(), extra={"floorplan": None})
    return tmp_path


def test_round_trip(tmp_path: Path) -> None:
    graph = small_graph()
    write(tmp_path, graph)
    back = read_graph(tmp_path)
    for field in dataclasses.fields(Graph):
        a, b = getattr(graph, field.name), getattr(back, field.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
            assert a.dtype == b.dtype, field.name
        elif field.name == "edge_path":
            assert len(a) == len(b) and all(np.array_equal(p, q) for p, q in zip(a, b, strict=True))
        else:
            assert a == b, field.name
    got = read_decisions(tmp_path)
    assert got[1] == decisions()[1]
    assert got[0].best_candidate == -1 and np.isnan(got[0].mahalanobis)
    assert (got[0].frame_new, got[0].frame_old) == (-1, -1) and (got[1].frame_new, got[1].frame_old) == (9, 1)
    traj = read_trajectory(tmp_path)
    np.testing.assert_array_equal(traj.opt, trajectory().opt)
    np.testing.assert_array_equal(traj.node, [0, 0, 1, -1])
    assert read_graph_manifest(tmp_path).extra["pose_frame"] == "odometry"


def test_a_decision_table_without_loop_offsets_took_its_loops_from_one_spot() -> None:
    table = decisions_to_table(decisions())
    assert decisions_from_table(table)[1].loop_offset == (1.8, -0.2, 0.05)
    older = table.drop_columns(["loop_x_m", "loop_y_m", "loop_theta_rad"])
    assert [d.loop_offset for d in decisions_from_table(older)] == [(0.0, 0.0, 0.0)] * 2


def test_edge_paths_round_trip_and_an_older_edge_table_reads_straight(tmp_path: Path) -> None:
    paths = (np.array([[0.0, 0.0], [0.5, 0.6], [1.0, 0.5]]), np.zeros((0, 2)), np.array([[2.0, -1.0], [0.0, 0.0]]))
    graph = dataclasses.replace(small_graph(), edge_path=paths)
    write(tmp_path / "new", graph)
    back = read_graph(tmp_path / "new")
    assert all(np.array_equal(p, q) for p, q in zip(back.edge_path, paths, strict=True))
    np.testing.assert_array_equal(back.path_of(1), graph.pose[[1, 2], :2])  # no path: the straight segment
    assert back.edge_path_length_m[0] == pytest.approx(np.hypot(0.5, 0.6) + np.hypot(0.5, 0.1))
    # an edge table of schema 1 (no path columns) is still read, with straight edges
    old = write(tmp_path / "old", small_graph())
    table = pq.read_table(EDGES.path(old)).drop_columns(["path_x", "path_y"])
    pq.write_table(table, EDGES.path(old))
    manifest_file = manifest_path(EDGES.path(old))
    manifest = json.loads(manifest_file.read_text())
    manifest.update(schema_version=1, sha256=file_sha256(EDGES.path(old)))
    manifest_file.write_text(json.dumps(manifest))
    back = read_graph(old)
    assert all(len(p) == 0 for p in back.edge_path) and back.num_edges == 3


def test_fresh_only_for_same_config_and_inputs(tmp_path: Path) -> None:
    write(tmp_path)
    assert graph_is_fresh(tmp_path, {"a": 1}, {"frames": "x"})
    assert not graph_is_fresh(tmp_path, {"a": 2}, {"frames": "x"})
    assert not graph_is_fresh(tmp_path, {"a": 1}, {"frames": "y"})
    (tmp_path / "trajectory.parquet").unlink()
    assert not graph_is_fresh(tmp_path, {"a": 1}, {"frames": "x"})
    assert graph_is_fresh(tmp_path, {"a": 1}, {"frames": "x"}, with_trajectory=False)


def test_edges_from_another_build_are_refused(tmp_path: Path) -> None:
    write(tmp_path / "one")
    other = dataclasses.replace(small_graph(), pose=small_graph().pose + 1.0)
    write(tmp_path / "two", other)
    for name in (EDGES.filename, EDGES.filename.replace(".parquet", ".manifest.json")):
        (tmp_path / "one" / name).write_bytes((tmp_path / "two" / name).read_bytes())
    with pytest.raises(ArtefactError, match="stale"):
        read_graph(tmp_path / "one")
    assert not graph_is_fresh(tmp_path / "one", {"a": 1}, {"frames": "x"})


def test_truncated_nodes_refused(tmp_path: Path) -> None:
    write(tmp_path)
    path = NODES.path(tmp_path)
    path.write_bytes(path.read_bytes()[:50])
    with pytest.raises(ArtefactError):
        read_graph(tmp_path)


class TestGraphChecks:
    def test_duplicate_ids(self) -> None:
        with pytest.raises(ShapeError, match="unique"):
            dataclasses.replace(small_graph(), node_id=np.array([0, 0, 7]))

    def test_edge_to_unknown_node(self) -> None:
        with pytest.raises(ShapeError, match="unknown node"):
            dataclasses.replace(small_graph(), edge_v=np.array([1, 7, 3]))

    def test_pose_shape(self) -> None:
        with pytest.raises(ShapeError, match=r"\(3, 3\)"):
            dataclasses.replace(small_graph(), pose=np.zeros((3, 2)))

    def test_rows_and_neighbours(self) -> None:
        graph = small_graph()
        np.testing.assert_array_equal(graph.rows_of(np.array([7, 0])), [2, 0])
        assert graph.index_of(7) == 2
        assert graph.neighbours(0) == [(1, EdgeKind.SEQUENTIAL), (7, EdgeKind.LOOP)]
        assert graph.descriptors_of(7).shape == (2, 8)
        with pytest.raises(KeyError):
            graph.rows_of(np.array([3]))

    def test_with_poses_recomputes_lengths_and_keeps_input(self) -> None:
        graph = small_graph()
        before = graph.pose.copy()
        moved = graph.with_poses(graph.pose * 2, pose_frame=PoseFrame.ALIGNED)
        np.testing.assert_array_equal(graph.pose, before)
        assert moved.pose_frame is PoseFrame.ALIGNED
        np.testing.assert_allclose(moved.edge_length_m[0], 2 * np.hypot(1.0, 0.5))


def test_decision_frames_are_int64_and_null_where_none(tmp_path: Path) -> None:
    write(tmp_path)
    table = pq.read_table(DECISIONS.path(tmp_path))
    assert table.schema.field("frame_new").type == pa.int64() and table.schema.field("frame_old").type == pa.int64()
    assert table.column("frame_new").to_pylist() == [None, 9]
    assert table.column("frame_old").to_pylist() == [None, 1]


def test_decisions_of_an_older_schema_are_refused(tmp_path: Path) -> None:
    write(tmp_path)
    manifest = DECISIONS.path(tmp_path).with_name("decisions.manifest.json")
    data = json.loads(manifest.read_text())
    assert data["schema_version"] == DECISIONS.schema_version == 2
    manifest.write_text(json.dumps({**data, "schema_version": 1}))
    with pytest.raises(ArtefactError, match=r"schema version 1.*rerun the stage"):
        read_decisions(tmp_path)
    assert not graph_is_fresh(tmp_path, {"a": 1}, {"frames": "x"})  # build-graph rewrites it
