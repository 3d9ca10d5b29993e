import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from tests.graph_world import World, make_world, write_run
from vtslam_cli.core.graph import PoseFrame
from vtslam_cli.core.graph_build import GraphConfig, PoseSource
from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.artefacts import write_table
from vtslam_cli.io.frames_table import frames_to_table
from vtslam_cli.io.graph_store import read_decisions, read_graph, read_graph_manifest, read_trajectory
from vtslam_cli.io.schemas import FRAMES, NODES
from vtslam_cli.stages import build_graph as stage


@pytest.fixture(scope="module")
def world() -> World:
    return make_world(rooms_per_side=2, laps=2, seed=7)


@pytest.fixture
def run_dir(tmp_path: Path, world: World) -> Path:
    return write_run(world, tmp_path / "run")


def test_writes_the_graph_then_skips(run_dir: Path, world: World) -> None:
    first = stage.run(GraphConfig(), run_dir)
    assert not first.skipped and first.pose_frame is PoseFrame.ODOMETRY
    graph = read_graph(run_dir)
    assert graph.num_nodes == first.nodes and graph.num_edges == first.edges
    assert len(read_decisions(run_dir)) == len(world.seg_start)
    assert len(read_trajectory(run_dir).frame) == len(world.frames)
    manifest = read_graph_manifest(run_dir)
    assert manifest.extra["pose_frame"] == "odometry" and manifest.config["poses"] == "odometry"
    stamp = NODES.path(run_dir).stat().st_mtime_ns
    second = stage.run(GraphConfig(), run_dir)
    assert second.skipped and second.nodes == first.nodes and second.loop_closures == first.loop_closures
    assert NODES.path(run_dir).stat().st_mtime_ns == stamp
    assert not stage.run(GraphConfig(min_similarity=0.95), run_dir).skipped  # a changed config rebuilds
    assert not stage.run(GraphConfig(min_similarity=0.95), run_dir, overwrite=True).skipped


def test_ground_truth_poses_and_auto_without_odometry(tmp_path: Path, world: World) -> None:
    run = write_run(world, tmp_path / "gt")
    assert stage.run(GraphConfig(poses=PoseSource.GT), run).pose_frame is PoseFrame.GT
    frames = dataclasses.replace(world.frames, pose_odom=np.full_like(world.frames.pose_odom, np.nan))
    no_odom = write_run(dataclasses.replace(world, frames=frames), tmp_path / "no-odom")
    assert stage.run(GraphConfig(), no_odom).pose_frame is PoseFrame.GT
    with pytest.raises(InputError, match="no odometry"):
        stage.run(GraphConfig(poses=PoseSource.ODOMETRY), no_odom)


def test_descriptors_of_other_frames_are_refused(run_dir: Path, world: World) -> None:
    frames = dataclasses.replace(world.frames, sequence="changed")
    write_table(FRAMES.path(run_dir), frames_to_table(frames), artefact=FRAMES.name,
                schema_version=FRAMES.schema_version, stage="frames", config={}, inputs={"dataset": "x"})
    with pytest.raises(ArtefactError, match="stale"):
        stage.run(GraphConfig(), run_dir)
    assert not NODES.path(run_dir).exists()


def test_segments_that_do_not_fit_the_frames(tmp_path: Path, world: World) -> None:
    short = dataclasses.replace(world, seg_end=np.minimum(world.seg_end, len(world.frames) - 1) + 5)
    run = write_run(short, tmp_path / "bad")
    with pytest.raises(ArtefactError, match="does not fit"):
        stage.run(GraphConfig(), run)
    assert not NODES.path(run).exists()


def test_evaluate_and_explain(run_dir: Path) -> None:
    stage.run(GraphConfig(), run_dir)
    ev = stage.evaluate(run_dir)
    assert ev.map_bytes > 0 and ev.rooms_covered is not None and ev.lc_recall is not None
    json.dumps(ev.as_dict())  # every figure is JSON-serialisable
    graph = read_graph(run_dir)
    fused = next(int(n) for n, s in zip(graph.node_id, graph.segments, strict=True) if len(s) > 1)
    why = stage.explain(run_dir, fused)
    assert [d.segment for d in why.own] == sorted(graph.segments[graph.index_of(fused)])
    assert any(d.accepted for d in why.own)
    with pytest.raises(InputError, match="not in the graph"):
        stage.explain(run_dir, 10_000)


def test_missing_run_folder(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        stage.run(GraphConfig(), tmp_path / "absent")


def test_rendered_office_holds_the_level(sim_office_run: Path, tmp_path: Path) -> None:
    """Regression on the small rendered office (default encoder, segmentation and graph config).

    Level reached with ``graph.min_similarity`` 0.92 (chosen so that no closure on the built-in office or
    on rendered COLD ties a false revisit pair): one closure, precision 1.0 at recall 0.09 (matched
    frames), rooms covered 1.0, node ATE 1.12 m raw → 0.85 m optimised, 38 % of edges through walls. At
    0.8 this office closed 3 of 11 (all true) but the built-in office and rendered COLD closed mostly
    false pairs.
    """
    import shutil

    from vtslam_cli.core.segment import SegmentConfig
    from vtslam_cli.io.config import load_config, section
    from vtslam_cli.stages import segment

    run = tmp_path / "run"
    shutil.copytree(sim_office_run, run)
    segment.run(section(load_config(), "segment", SegmentConfig), run)
    out = stage.run(section(load_config(), "graph", GraphConfig), run)
    assert out.pose_frame is PoseFrame.ODOMETRY
    ev = stage.evaluate(run)
    assert ev.revisit_truth == "revisits.parquet"
    assert ev.rooms_covered is not None and ev.rooms_covered >= 0.9
    assert ev.loop_closures >= 1 and ev.lc_precision is not None and ev.lc_precision >= 0.95
    assert ev.lc_recall is not None and ev.lc_recall >= 0.09
    assert ev.ate_raw_m is not None and ev.ate_opt_m is not None and ev.ate_opt_m <= 0.8 * ev.ate_raw_m
    assert ev.edges_through_walls is not None and ev.edges_through_walls <= 0.45
