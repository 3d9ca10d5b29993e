import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from tests.support.graph_world import World, make_world, write_run
from vtslam_cli.core.mapping.graph import PoseFrame
from vtslam_cli.core.mapping.graph_build import GraphConfig, PoseSource
from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.artefacts import write_table
from vtslam_cli.io.frames_table import frames_to_table, read_frames
from vtslam_cli.io.graph_store import read_decisions, read_graph, read_graph_manifest, read_trajectory
from vtslam_cli.io.schemas import FRAMES, NODES
from vtslam_cli.stages import build_graph as stage
from vtslam_cli.stages.evaluate_map import evaluate
from vtslam_cli.stages.explain import explain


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


def test_evaluating_a_map_whose_segments_were_recomputed_is_refused(run_dir: Path, world: World) -> None:
    stage.run(GraphConfig(), run_dir)
    evaluate(run_dir)
    moved = np.clip(world.seg_rep + 1, world.seg_start, world.seg_end)  # segment again: other representatives
    write_run(dataclasses.replace(world, seg_rep=moved), run_dir)
    with pytest.raises(ArtefactError, match="nodes is stale"):
        evaluate(run_dir)


def test_segments_that_do_not_fit_the_frames(tmp_path: Path, world: World) -> None:
    short = dataclasses.replace(world, seg_end=np.minimum(world.seg_end, len(world.frames) - 1) + 5)
    run = write_run(short, tmp_path / "bad")
    with pytest.raises(ArtefactError, match="does not fit"):
        stage.run(GraphConfig(), run)
    assert not NODES.path(run).exists()


def test_evaluate_and_explain(run_dir: Path) -> None:
    stage.run(GraphConfig(), run_dir)
    ev = evaluate(run_dir)
    assert ev.map_bytes > 0 and ev.rooms_covered is not None and ev.lc_recall is not None
    json.dumps(ev.as_dict())  # every figure is JSON-serialisable
    graph = read_graph(run_dir)
    fused = next(int(n) for n, s in zip(graph.node_id, graph.segments, strict=True) if len(s) > 1)
    why = explain(run_dir, fused)
    assert [d.segment for d in why.own] == sorted(graph.segments[graph.index_of(fused)])
    assert any(d.accepted for d in why.own)
    with pytest.raises(InputError, match="not in the graph"):
        explain(run_dir, 10_000)


def test_missing_run_folder(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        stage.run(GraphConfig(), tmp_path / "absent")


def test_rendered_office_holds_the_level(sim_office_run: Path, tmp_path: Path) -> None:
    """Regression on the small rendered office (default encoder, segmentation and graph config).

    At the default (realistic) odometry: one closure, true (its frames 0.21 m apart, same heading), precision
    1.0 at recall 0.09 (matched frames), rooms covered 1.0, 11 of 14 nodes inside their own room, 21 % of the
    edge paths and 33 % of the straight edges through walls; node ATE 0.27 m raw, 0.47 m optimised: the
    closure removes 9.5° of heading drift between its frames that the drift before them happened to
    compensate (measured in /work/renders/maps/diag.py; not yet solved, issue #21). At the protocol's
    odometry (TopoSIGMA's α, 4-8× noisier) the same closure takes the node ATE from 1.12 m to 0.85 m.
    ``graph.min_similarity`` 0.92 was chosen so that no closure on the built-in office or on rendered COLD ties
    a false revisit pair.
    """
    import shutil

    from vtslam_cli.core.evaluation.graph_eval import evaluate_map
    from vtslam_cli.core.mapping.graph_build import GraphInputs, build_graph
    from vtslam_cli.core.mapping.segment import SegmentConfig
    from vtslam_cli.core.simulation.odometry import OdometryNoise, simulate_odometry
    from vtslam_cli.io.artefacts import read_arrays
    from vtslam_cli.io.config import load_config, section
    from vtslam_cli.io.schemas import DESCRIPTORS
    from vtslam_cli.io.segments_table import read_segments
    from vtslam_cli.stages import segment

    run = tmp_path / "run"
    shutil.copytree(sim_office_run, run)
    segment.run(section(load_config(), "segment", SegmentConfig), run)
    conf = section(load_config(), "graph", GraphConfig)
    out = stage.run(conf, run)
    assert out.pose_frame is PoseFrame.ODOMETRY
    note = read_graph_manifest(run).extra["odometry_calibration_note"]
    assert note == out.calibration_note and note.split(":")[0] in {"applied", "not fitted", "refused", "dropped"}
    assert f"odometry calibration {note}" in out.as_result(run).sections[0].notes
    assert out.calibrated == note.startswith("applied")
    again = stage.run(conf, run)
    assert again.skipped and again.calibration_note == note and again.calibrated == out.calibrated
    ev = evaluate(run)
    assert ev.revisit_truth == "revisits.parquet" and ev.odometry == "realistic seed 17" and ev.camera == "forward"
    assert ev.rooms_covered is not None and ev.rooms_covered >= 0.9
    assert ev.loop_closures >= 1 and ev.lc_precision is not None and ev.lc_precision >= 0.95
    assert ev.lc_recall is not None and ev.lc_recall >= 0.09
    assert ev.nodes_in_own_room is not None and ev.nodes_in_own_room >= 0.75
    assert ev.edge_paths_through_walls is not None and ev.edge_paths_through_walls <= 0.25
    assert ev.edges_through_walls is not None and ev.edges_through_walls <= 0.45
    assert ev.edges_with_path == ev.edges

    frames, _ = read_frames(run)
    segments, _ = read_segments(run)
    arrays, _ = read_arrays(DESCRIPTORS.path(run), DESCRIPTORS.name, DESCRIPTORS.schema_version)
    protocol = simulate_odometry(frames.pose_gt, frames.timestamp_s, OdometryNoise.PROTOCOL, seed=17)
    result = build_graph(GraphInputs(
        poses=protocol, pose_frame=PoseFrame.ODOMETRY, descriptors=arrays["descriptors"][np.argsort(arrays["frame"])],
        seg_start=segments.start, seg_end=segments.end, seg_representative=segments.representative,
        seg_keyframes=segments.keyframes, image_name=frames.image_name, gt=frames.pose_gt, room=frames.room,
        category=frames.category), conf)
    noisy = evaluate_map(result.graph, result.decisions, result.trajectory, segments.start, segments.end,
                         segments.representative, frames.room)
    assert noisy.loop_closures >= 1
    assert noisy.ate_raw_m is not None and noisy.ate_opt_m is not None and noisy.ate_opt_m <= 0.8 * noisy.ate_raw_m


class TestLoopHeading:
    """Panoramic recordings get the loop factor's heading from their compass, perspective cameras whose lens is
    known from their two views; a camera nothing is known of keeps the odometry's, and its manifest no view key."""

    def test_a_camera_of_unknown_lens_names_no_heading_or_view_key(self, run_dir: Path) -> None:
        stage.run(GraphConfig(), run_dir)
        views = {"min_view_inliers", "min_view_inliers_drifted", "view_candidates", "view_revisit_m", "camera_hfov_deg",
                 "camera_height_m", "calibration_min_view_loops"}
        assert not {"loop_heading", "min_compass_agreement", *views} & set(read_graph_manifest(run_dir).config)

    def test_panoramic_from_the_simulator_manifest_or_the_encoder(self, tmp_path: Path) -> None:
        import pyarrow as pa

        from vtslam_cli.io.artefacts import Manifest
        from vtslam_cli.io.simulated import GROUNDTRUTH

        def dataset(projection: str | None) -> Path:
            root = tmp_path / str(projection)
            config = {} if projection is None else {"projection": projection}
            write_table(root / GROUNDTRUTH, pa.table({"a": [1]}), artefact="groundtruth", schema_version=1,
                        stage="simulate", config=config, inputs={})
            return root

        def manifests(root: Path | None, encoder: str) -> tuple[Manifest, Manifest]:
            frames = Manifest("frames", 1, "frames", {}, {}, "", extra={"dataset_root": str(root) if root else None})
            return frames, Manifest("descriptors", 1, "embed", {}, {}, "", extra={"encoder_name": encoder})

        pano, spp = "efficientnet-lite0-pano", "efficientnet-lite0-spp"
        assert stage.recording_is_panoramic(*manifests(dataset("panoramic"), spp))
        assert not stage.recording_is_panoramic(*manifests(dataset(None), spp))  # a perspective simulation
        assert not stage.recording_is_panoramic(*manifests(dataset("perspective"), pano))  # the simulator knows
        assert stage.recording_is_panoramic(*manifests(None, pano))  # no simulator: the encoder says so
        assert not stage.recording_is_panoramic(*manifests(None, spp))

    def test_auto_and_explicit_rules(self, world: World) -> None:
        from vtslam_cli.core.mapping.graph_build import LoopHeading

        has_images = dataclasses.replace(world.frames, image_path=["x.png"] * len(world.frames))
        no_images = dataclasses.replace(world.frames, image_path=[None] * len(world.frames))
        assert stage.resolve_loop_heading(LoopHeading.AUTO, has_images, True) is LoopHeading.PANORAMA
        assert stage.resolve_loop_heading(LoopHeading.AUTO, no_images, True) is LoopHeading.ODOMETRY
        assert stage.resolve_loop_heading(LoopHeading.AUTO, has_images, False) is LoopHeading.ODOMETRY
        assert stage.resolve_loop_heading(LoopHeading.AUTO, has_images, False, True) is LoopHeading.VIEWS
        assert stage.resolve_loop_heading(LoopHeading.AUTO, no_images, False, True) is LoopHeading.ODOMETRY
        assert stage.resolve_loop_heading(LoopHeading.ODOMETRY, has_images, True) is LoopHeading.ODOMETRY
        with pytest.raises(InputError, match="needs the recording's images"):
            stage.resolve_loop_heading(LoopHeading.PANORAMA, no_images, False)
        assert stage.resolve_loop_heading(LoopHeading.VIEWS, has_images, False, True) is LoopHeading.VIEWS
        with pytest.raises(InputError, match="views needs the recording's images"):
            stage.resolve_loop_heading(LoopHeading.VIEWS, no_images, False, True)
        with pytest.raises(InputError, match="perspective images"):
            stage.resolve_loop_heading(LoopHeading.VIEWS, has_images, True, True)
        with pytest.raises(InputError, match="needs the camera: set graph"):
            stage.resolve_loop_heading(LoopHeading.VIEWS, has_images, False, False)

    def test_a_recording_the_simulator_did_not_write_gets_the_configured_camera(self, world: World,
                                                                                 tmp_path: Path) -> None:
        import cv2

        from vtslam_cli.io.artefacts import Manifest

        cv2.imwrite(str(tmp_path / "a.png"), np.zeros((120, 200, 3), np.uint8))
        frames = dataclasses.replace(world.frames, image_path=[str(tmp_path / "a.png")] * len(world.frames))
        manifest = Manifest("frames", 1, "frames", {}, {}, "", extra={"dataset_root": None})
        camera = stage.recording_camera(manifest, frames, GraphConfig(camera_hfov_deg=90.0, camera_height_m=0.4))
        assert camera is not None
        assert (camera.width, camera.height, camera.hfov_deg, camera.height_m) == (200, 120, 90.0, 0.4)
        assert stage.recording_camera(manifest, frames, GraphConfig()) is None  # unknown: views ask for it

    def test_the_view_check_takes_the_recording_s_own_odometry_noise(self, tmp_path: Path) -> None:
        from vtslam_cli.core.simulation.odometry import OdometryNoise
        from vtslam_cli.io.artefacts import Manifest, write_manifest
        from vtslam_cli.io.simulated import GROUNDTRUTH

        (tmp_path / GROUNDTRUTH).parent.mkdir(parents=True)
        (tmp_path / GROUNDTRUTH).write_bytes(b"")
        write_manifest(tmp_path / GROUNDTRUTH, artefact="sequence", schema_version=1, stage="simulate",
                       config={"odometry_noise": "protocol"}, inputs={})
        simulated = Manifest("frames", 1, "frames", {}, {}, "", extra={"dataset_root": str(tmp_path)})
        real = Manifest("frames", 1, "frames", {}, {}, "", extra={"dataset_root": None})
        assert stage.recording_odometry_noise(simulated, GraphConfig()) is OdometryNoise.PROTOCOL
        assert stage.recording_odometry_noise(real, GraphConfig()) is OdometryNoise.REALISTIC  # a real robot's
        said = GraphConfig(view_odometry_noise=OdometryNoise.DOUBLE)
        assert stage.recording_odometry_noise(simulated, said) is OdometryNoise.DOUBLE
        # what the frames stage recorded of the run's own odometry comes first (a cached render is redrawn)
        redrawn = dataclasses.replace(simulated, extra={**simulated.extra, "odometry": {"noise": "2x", "seed": 18}})
        assert stage.simulated_odometry_noise(redrawn) is OdometryNoise.DOUBLE
        assert stage.simulated_odometry_noise(simulated) is OdometryNoise.PROTOCOL
        assert stage.simulated_odometry_noise(real) is None

    def test_image_compass_reads_the_turn_between_two_panoramas(self, tmp_path: Path) -> None:
        import cv2

        rng = np.random.default_rng(3)
        base = cv2.GaussianBlur(rng.integers(0, 255, (40, 128, 3), dtype=np.uint8), (0, 0), 2.0)
        paths = []
        for k, shift in enumerate((0, 32, -16)):  # columns rolled: a turn of shift · 360° / 128
            paths.append(str(tmp_path / f"{k}.png"))
            cv2.imwrite(paths[-1], np.roll(base, shift, axis=1))
        compass = stage.image_compass(paths)

        def yaw(a: int, b: int) -> float:
            return compass(a, b)[0]

        assert abs(yaw(1, 0)) == pytest.approx(np.pi / 2)
        assert yaw(2, 0) == pytest.approx(-yaw(1, 0) / 2)
        assert yaw(2, 1) == pytest.approx(-3 * yaw(1, 0) / 2)
        assert compass(0, 0) == (0.0, pytest.approx(1.0, abs=1e-4))
        assert compass(1, 0)[1] == pytest.approx(1.0, abs=1e-4)  # one view is the other turned

    def test_panorama_heading_on_a_rendered_run(self, sim_office_run: Path, tmp_path: Path) -> None:
        import shutil

        from vtslam_cli.core.mapping.graph_build import LoopHeading
        from vtslam_cli.core.mapping.segment import SegmentConfig
        from vtslam_cli.io.config import load_config, section
        from vtslam_cli.stages import segment

        run = tmp_path / "run"
        shutil.copytree(sim_office_run, run)
        segment.run(section(load_config(), "segment", SegmentConfig), run)
        auto = stage.run(GraphConfig(), run)
        assert read_graph_manifest(run).config["loop_heading"] == "views"  # a perspective simulation: its camera
        out = stage.run(GraphConfig(loop_heading=LoopHeading.PANORAMA), run)
        assert not out.skipped and read_graph_manifest(run).config["loop_heading"] == "panorama"
        tried = [d for d in read_decisions(run) if d.accepted or "rejected by the pose graph" in d.reason]
        assert all("heading from the images" in d.reason for d in tried)
        assert tried or any("line up at no turn" in d.reason for d in read_decisions(run))
        assert auto.loop_closures >= 1


def test_views_measure_the_loops_of_a_rendered_forward_run(sim_office_run: Path, tmp_path: Path) -> None:
    """``loop_heading: views`` on the rendered office: the simulator's camera, offsets measured from the images."""
    import shutil

    from vtslam_cli.core.mapping.graph_build import Evidence, LoopHeading
    from vtslam_cli.core.mapping.segment import SegmentConfig
    from vtslam_cli.io.config import load_config, section
    from vtslam_cli.stages import segment

    run = tmp_path / "run"
    shutil.copytree(sim_office_run, run)
    segment.run(section(load_config(), "segment", SegmentConfig), run)
    stage.run(GraphConfig(evidence=Evidence.FRAMES, loop_heading=LoopHeading.VIEWS, camera_height_m=9.0), run)
    config = read_graph_manifest(run).config
    assert config["loop_heading"] == "views" and "min_compass_agreement" not in config
    assert (config["camera_hfov_deg"], config["camera_height_m"]) == (68.9, 1.1)  # the simulator's, not 9 m
    assert config["view_odometry_noise"] == "realistic" and config["view_odometry_chi2"] > 0
    decisions = read_decisions(run)
    loops = [d for d in decisions if d.accepted]
    assert loops and all("matches agree" in d.reason and d.loop_offset != (0.0, 0.0, 0.0) for d in loops)
    ev = evaluate(run)
    assert ev.lc_precision == 1.0, ev


def test_rendered_panoramic_office_holds_the_level(tmp_path: Path) -> None:
    """Regression on a small rendered panoramic office with the ``panoramic`` preset (256×80, 600 frames).

    Level reached at the protocol's odometry (the drift a closure has to correct; at the realistic default
    the raw map is already within 0.06 m): one closure, a true revisit pair facing the other way, node ATE
    0.31 m raw → 0.13 m with the heading from the panoramas; with the odometry's (same-facing) heading the
    same closure drags the map to 0.95 m.
    """
    import shutil

    from vtslam_cli.core.appearance.embed import EmbedConfig
    from vtslam_cli.core.mapping.graph_build import LoopHeading
    from vtslam_cli.core.mapping.segment import SegmentConfig
    from vtslam_cli.core.simulation.simulation import SimulateConfig
    from vtslam_cli.io.config import load_config, section
    from vtslam_cli.stages import embed, frames, segment, simulate

    config = load_config(["panoramic"], ["simulate.frames=600", "simulate.panorama_width=256",
                                         "simulate.panorama_height=80", "embed.short_side_px=80",
                                         "simulate.odometry_noise=protocol"])
    simulate.run(section(config, "simulate", SimulateConfig), tmp_path / "seq")
    run = tmp_path / "run"
    frames.run(tmp_path / "seq", run)
    embed.run(section(config, "embed", EmbedConfig), run)
    segment.run(section(config, "segment", SegmentConfig), run)
    conf = section(config, "graph", GraphConfig)
    stage.run(conf, run)
    assert read_graph_manifest(run).config["loop_heading"] == "panorama"
    ev = evaluate(run)
    assert ev.loop_closures >= 1 and ev.lc_precision == 1.0
    assert ev.ate_raw_m is not None and ev.ate_opt_m is not None and ev.ate_opt_m <= 0.5 * ev.ate_raw_m, ev
    same_facing = tmp_path / "same_facing"
    same_facing.mkdir()
    for path in run.iterdir():
        if path.name.split(".")[0] in ("frames", "descriptors", "segments"):
            shutil.copy(path, same_facing / path.name)
    stage.run(dataclasses.replace(conf, loop_heading=LoopHeading.ODOMETRY), same_facing)
    worse = evaluate(same_facing)
    assert worse.ate_opt_m is not None and worse.ate_opt_m > 2 * ev.ate_opt_m, (worse, ev)


def test_odometry_with_a_nan_is_refused_not_replaced_by_ground_truth(tmp_path: Path, world: World) -> None:
    pose_odom = world.frames.pose_odom.copy()
    pose_odom[5, 0] = np.nan
    frames = dataclasses.replace(world.frames, pose_odom=pose_odom)
    run = write_run(dataclasses.replace(world, frames=frames), tmp_path / "nan")
    for source in (PoseSource.AUTO, PoseSource.ODOMETRY):
        with pytest.raises(InputError, match="odometry is not finite at every frame"):
            stage.run(GraphConfig(poses=source), run)
    assert stage.run(GraphConfig(poses=PoseSource.GT), run).pose_frame is PoseFrame.GT


def test_manifests_name_the_fusion_rule_only_where_it_is_set() -> None:
    from vtslam_cli.core.mapping.graph_build import LoopHeading

    plain = stage.manifest_config(GraphConfig(fuse_min_place_similarity=None), PoseFrame.ODOMETRY, LoopHeading.ODOMETRY)
    assert "fuse_min_place_similarity" not in plain
    conf = GraphConfig(frame_min_similarity=0.92, fuse_min_place_similarity=0.94)
    assert stage.manifest_config(conf, PoseFrame.ODOMETRY, LoopHeading.PANORAMA)["fuse_min_place_similarity"] == 0.94
