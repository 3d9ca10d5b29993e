"""A recording as a ROS 2 bag and as a COLD folder makes the same map."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.support.helpers import run_cli
from vtslam_cli.io.bags import BagStorage, bag_from_sequence, is_bag
from vtslam_cli.io.config import load_config
from vtslam_cli.stages import pipeline

FAST = ("embed.encoder=colour-logchroma",)


def _map(run: Path) -> dict[str, list]:
    nodes = pq.read_table(run / "nodes.parquet").to_pydict()
    edges = pq.read_table(run / "edges.parquet").to_pydict()
    return {**{f"node.{k}": v for k, v in nodes.items()}, **{f"edge.{k}": v for k, v in edges.items()}}


@pytest.mark.parametrize("storage", [BagStorage.MCAP, BagStorage.SQLITE3])
def test_bag_and_folder_give_equal_maps(sim_office: Path, tmp_path: Path, storage: BagStorage) -> None:
    conf = load_config((), FAST)
    bag = bag_from_sequence(sim_office, tmp_path / "bag", storage)
    pipeline.run(conf, sim_office, tmp_path / "run_cold", until=pipeline.Step.BUILD_GRAPH)
    pipeline.run(conf, bag, tmp_path / "run_bag", until=pipeline.Step.BUILD_GRAPH)
    cold, from_bag = _map(tmp_path / "run_cold"), _map(tmp_path / "run_bag")
    assert cold.keys() == from_bag.keys()
    assert len(cold["node.node"]) > 3
    for key, values in cold.items():
        if key == "node.keyframe_images":  # the bag names its images by stamp; the same frames (node.keyframes)
            assert [len(v) for v in from_bag[key]] == [len(v) for v in values]
        elif values and (isinstance(values[0], float) or key == "node.cov"):
            # stamps differ by < 1 ns (nanosecond rounding), which the pose graph's solver carries into the
            # poses at a few nanometres: the same map, to within 10 nm
            np.testing.assert_allclose(np.asarray(from_bag[key], float), np.asarray(values, float), atol=1e-8,
                                       err_msg=key)
        elif key.startswith("edge.path_"):  # an edge's path (floats per edge): the same, to the same rounding
            assert [len(v) for v in from_bag[key]] == [len(v) for v in values], key
            np.testing.assert_allclose(np.concatenate([np.asarray(v, float) for v in from_bag[key]]),
                                       np.concatenate([np.asarray(v, float) for v in values]), atol=1e-8, err_msg=key)
        else:
            assert from_bag[key] == values, key


def test_simulate_rosbag2_then_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "office_bag"
    result = run_cli(capsys, ["simulate", "--layout", "office", "--seed", "3", "--frames", "120", "--size", "96x72",
                              "--format", "rosbag2", "-o", bag, "--json"])
    assert result.code == 0, result.err
    assert json.loads(result.out)["format"] == "rosbag2"
    assert is_bag(bag) and (bag / "metadata.yaml").is_file() and list(bag.glob("*.mcap"))
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no render folder left behind
    run = tmp_path / "run"
    result = run_cli(capsys, ["run", bag, "-o", run, "--until", "segment", "--set", FAST[0], "--json"])
    assert result.code == 0, result.err
    steps = {s["step"]: s for s in json.loads(result.out)["steps"]}
    assert "120 frames" in steps["frames"]["summary"]
    assert len(list((run / "images").iterdir())) == 120


def test_odometry_covariance_sets_build_graphs_motion_model(sim_office: Path, tmp_path: Path) -> None:
    """A driver that reports its covariance growing as α = 2× the default: build-graph's dead reckoning
    takes the α fitted to it, and the map's node covariances grow accordingly."""
    from vtslam_cli.core.mapping.dead_reckoning import MotionNoise, increment_covariance, increments, propagate
    from vtslam_cli.core.mapping.graph_build import GraphConfig
    from vtslam_cli.io.bags import write_bag
    from vtslam_cli.io.datasets import read_dataset, read_odometry_tdf
    from vtslam_cli.io.graph_store import read_graph_manifest

    default = np.asarray(GraphConfig().odometry_alpha)
    t_odom, poses = read_odometry_tdf(sim_office / "odom_scans" / "odom.tdf")
    inc = increments(poses)
    _, covs = propagate(poses[0], inc, increment_covariance(inc, MotionNoise(tuple(2 * default), (0.0, 0.0, 0.0))))
    bag = write_bag(read_dataset(sim_office), (t_odom, poses), tmp_path / "bag", BagStorage.MCAP,
                    odometry_variance=np.diagonal(covs, axis1=1, axis2=2))
    # both maps close their loops on the odometry's heading: a bag does not say what its camera is, the
    # simulator does, and views would close other loops
    conf = load_config((), [*FAST, "graph.loop_heading=odometry"])
    pipeline.run(conf, sim_office, tmp_path / "run_cold", until=pipeline.Step.BUILD_GRAPH)
    pipeline.run(conf, bag, tmp_path / "run_bag", until=pipeline.Step.BUILD_GRAPH)
    fitted = np.asarray(read_graph_manifest(tmp_path / "run_bag").config["odometry_alpha"])
    assert read_graph_manifest(tmp_path / "run_cold").config["odometry_alpha"] == default.tolist()
    np.testing.assert_allclose(fitted, 2 * default, rtol=0.25)
    cold, from_bag = _map(tmp_path / "run_cold"), _map(tmp_path / "run_bag")
    ratio = np.trace(np.asarray(from_bag["node.cov"], float).reshape(-1, 3, 3), axis1=1, axis2=2).sum() / np.trace(
        np.asarray(cold["node.cov"], float).reshape(-1, 3, 3), axis1=1, axis2=2).sum()
    assert 1.3 < ratio < 3.0, ratio
