import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.support import graph_world
from tests.support.synthetic_maps import (
    EITHER_WAY,
    loop_route,
    make_recording,
    make_world,
    snake_route,
    write_recording,
)
from vtslam_cli.core.geometry import apply_se2, fit_se2
from vtslam_cli.core.mapping.align import AlignConfig
from vtslam_cli.core.mapping.graph import PoseFrame
from vtslam_cli.core.mapping.graph_build import GraphConfig
from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.artefacts import read_table
from vtslam_cli.io.frames_table import read_frames
from vtslam_cli.io.graph_store import read_decisions, read_graph, read_graph_manifest, read_trajectory
from vtslam_cli.io.schemas import SEGMENTS
from vtslam_cli.stages import align as align_stage
from vtslam_cli.stages import build_graph, evaluate_map
from vtslam_cli.stages.align import Incremental
from vtslam_cli.stages.fused_truth import visited_categories


def _three_runs(root: Path, per_frame: bool) -> list[Path]:
    world = make_world()
    specs = [
        ("a", snake_route(world, "rows") + loop_route(world, 1), (0.0, 0.0, 0.0)),
        ("b", snake_route(world, "cols") + loop_route(world, 1), (1.0, 5.0, -3.0)),
        ("c", loop_route(world), (-2.5, -4.0, 7.0)),
    ]
    out = []
    for seed, (name, route, frame) in enumerate(specs):
        rec = make_recording(world, route, seed=seed, sequence=name, drift_m=0.1, world_from_frame=frame)
        out.append(write_recording(root / name, rec.graph, per_frame=per_frame))
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> list[Path]:
    """Three build-graph run folders of one world, each recording in its own odometry frame."""
    return _three_runs(tmp_path_factory.mktemp("runs"), per_frame=False)


@pytest.fixture(scope="module")
def runs_per_frame(tmp_path_factory) -> list[Path]:
    """The same with frames, segments, decisions and trajectories (the optimisation runs on odometry)."""
    return _three_runs(tmp_path_factory.mktemp("runs-per-frame"), per_frame=True)


def test_output_is_an_ordinary_graph_and_reruns_skip(runs, tmp_path):
    out = tmp_path / "ab"
    first = align_stage.run(AlignConfig(), runs[:2], out)
    assert not first.skipped and first.nodes > 0
    graph = read_graph(out)
    assert graph.pose_frame is PoseFrame.ALIGNED and graph.num_nodes == first.nodes
    extra = read_graph_manifest(out).extra
    assert extra["pose_frame"] == "aligned"
    assert extra["recordings"] == [str(r.resolve()) for r in runs[:2]]
    assert extra["aligned_from"] == extra["recordings"]
    # Frames are unique across recordings: recording r owns [offset_r, offset_r + count_r).
    offsets, counts = extra["frame_offsets"], extra["frame_counts"]
    assert offsets[0] == 0 and offsets[1] == counts[0]
    frames = np.array([f for row in graph.keyframes for f in row])
    assert frames.max() < offsets[1] + counts[1] and len(np.unique(frames)) == len(frames)
    second = align_stage.run(AlignConfig(), runs[:2], out)
    assert second.skipped and second.nodes == first.nodes and second.inputs == first.inputs
    third = align_stage.run(AlignConfig(), runs[:2], out, overwrite=True)
    assert not third.skipped


def test_a_changed_config_or_input_reruns(tmp_path):
    world = make_world()
    a = write_recording(tmp_path / "a", make_recording(world, snake_route(world), seed=1, sequence="a").graph)
    b = write_recording(tmp_path / "b", make_recording(world, snake_route(world, "cols"), seed=2, sequence="b").graph)
    out = tmp_path / "ab"
    align_stage.run(AlignConfig(), [a, b], out)
    assert align_stage.run(AlignConfig(), [a, b], out).skipped
    assert not align_stage.run(AlignConfig(match_distance_m=1.5), [a, b], out).skipped
    assert not align_stage.run(AlignConfig(match_distance_m=1.5), [a, b], out, assume_same_frame=True).skipped
    write_recording(b, make_recording(world, snake_route(world, "cols"), seed=3, sequence="b").graph)
    assert not align_stage.run(AlignConfig(), [a, b], out).skipped
    assert align_stage.run(AlignConfig(), [a, b], out).skipped


def _same_map(a: Path, b: Path) -> None:
    """Two fused folders hold the same map: graph, descriptors and per-frame tables, value for value."""
    ga, gb = read_graph(a), read_graph(b)
    for field in ("node_id", "pose", "cov", "gt_xy", "edge_u", "edge_v", "edge_length_m", "descriptors",
                  "descriptor_node", "descriptor_frame"):
        np.testing.assert_array_equal(getattr(ga, field), getattr(gb, field), err_msg=field)
    for field in ("keyframes", "keyframe_images", "segments", "room", "edge_kind", "sequence"):
        assert getattr(ga, field) == getattr(gb, field), field
    for name in ("frames", "segments", "decisions", "trajectory"):
        if (a / f"{name}.parquet").is_file() or (b / f"{name}.parquet").is_file():
            ta, tb = (pq.read_table(d / f"{name}.parquet") for d in (a, b))
            assert ta.schema == tb.schema and repr(ta.to_pylist()) == repr(tb.to_pylist()), name  # NaN == NaN


@pytest.mark.parametrize("kind", ["graphs", "per-frame"])
def test_incremental_is_all_at_once_when_the_sources_are_unchanged(runs, runs_per_frame, tmp_path, kind):
    runs = runs if kind == "graphs" else runs_per_frame
    once = align_stage.run(AlignConfig(), runs, tmp_path / "abc")
    align_stage.run(AlignConfig(), runs[:2], tmp_path / "ab")
    then = align_stage.run(AlignConfig(), [tmp_path / "ab", runs[2]], tmp_path / "ab+c")
    assert [e.mode for e in then.expansions] == [Incremental.EXPANDED] and not then.warnings
    assert then.expansions[0].sources == tuple(str(r.resolve()) for r in runs[:2])
    assert then.recordings == once.recordings and then.inputs == once.inputs
    _same_map(tmp_path / "abc", tmp_path / "ab+c")
    extra = read_graph_manifest(tmp_path / "ab+c").extra
    assert extra["incremental"] == "expanded" and extra["aligned_from"] == [str(r.resolve()) for r in runs]
    # The aligned map's sources come first whatever its place among the inputs.
    align_stage.run(AlignConfig(), [runs[2], tmp_path / "ab"], tmp_path / "c+ab")
    _same_map(tmp_path / "abc", tmp_path / "c+ab")
    assert align_stage.run(AlignConfig(), [tmp_path / "ab", runs[2]], tmp_path / "ab+c").skipped
    # Nested: a map aligned from an aligned map (kept whole) expands through both levels.
    align_stage.run(AlignConfig(), [tmp_path / "ab", runs[2]], tmp_path / "(ab)c", expand=False)
    dirs, expansions = align_stage.expand_inputs([(tmp_path / "(ab)c").resolve()])
    assert dirs == [r.resolve() for r in runs] and expansions[0].mode is Incremental.EXPANDED
    # A recording reached through two maps is refused, as one given twice.
    align_stage.run(AlignConfig(), [runs[0], runs[2]], tmp_path / "ac")
    with pytest.raises(InputError, match="more than one input"):
        align_stage.run(AlignConfig(), [tmp_path / "ab+c", tmp_path / "ac"], tmp_path / "twice")


@pytest.mark.parametrize("kind", ["graphs", "per-frame"])
def test_incremental_fallback_is_close_to_all_at_once(runs, runs_per_frame, tmp_path, kind):
    runs = runs if kind == "graphs" else runs_per_frame
    once = align_stage.run(AlignConfig(), runs, tmp_path / "abc")
    align_stage.run(AlignConfig(), runs[:2], tmp_path / "ab")
    then = align_stage.run(AlignConfig(), [tmp_path / "ab", runs[2]], tmp_path / "ab+c", expand=False)
    assert [e.mode for e in then.expansions] == [Incremental.FALLBACK] and "turned off" in then.warnings[0]
    assert read_graph_manifest(tmp_path / "ab+c").extra["incremental"] == "fallback"
    assert then.recordings == once.recordings
    assert abs(then.nodes - once.nodes) <= 0.05 * once.nodes
    # Up to the gauge (the prior sits on a fused node the second time), the maps overlay.
    _assert_overlay(read_graph(tmp_path / "abc"), read_graph(tmp_path / "ab+c"))


def _assert_overlay(a, b, median_m: float = 0.2) -> None:
    """Both maps, each fitted onto its ground truth, overlay: median nearest-node distance both ways."""
    xy_a = apply_se2(fit_se2(a.pose[:, :2], a.gt_xy), a.pose[:, :2])
    xy_b = apply_se2(fit_se2(b.pose[:, :2], b.gt_xy), b.pose[:, :2])
    dist = np.linalg.norm(xy_a[:, None] - xy_b[None], axis=2)
    assert np.median(dist.min(axis=1)) < median_m and np.median(dist.min(axis=0)) < median_m


@pytest.mark.parametrize("plans", ["shared", "own"])
def test_ground_truth_moves_into_the_first_recordings_frame(tmp_path, plans):
    """With one floor plan, each recording's ground truth is in its own trajectory frame and the plan's
    transforms relate them; with a floor plan each (as COLD's sequences), the frames already agree."""
    world = make_world()
    graphs = []
    for seed, (name, to_map) in enumerate((("a", (0.3, 10.0, 2.0)), ("b", (-1.2, -4.0, 6.0)))):
        grid, written = None, to_map
        if plans == "own":  # one trajectory frame (a's), each plan drawn in its own map frame
            grid, to_map = np.full((8, 8), 200 + seed, np.uint8), (0.3, 10.0, 2.0)
            written = to_map if seed == 0 else (0.9, -30.0, 1.0)
        rec = make_recording(world, snake_route(world, "rows" if seed == 0 else "cols"), seed=seed, sequence=name)
        # World = floor-plan frame; this recording's trajectory frame is to_map⁻¹ of it.
        theta, tx, ty = to_map
        c, s = np.cos(-theta), np.sin(-theta)
        inverse = np.array([-theta, -(c * tx - s * ty), -(s * tx + c * ty)])
        graph = rec.graph.with_poses(rec.graph.pose)
        graph = type(graph)(**{**graph.__dict__, "gt_xy": apply_se2(inverse, rec.graph.gt_xy)})
        graphs.append(write_recording(tmp_path / name, graph, traj_to_map=written, grid=grid))
    result = align_stage.run(EITHER_WAY, graphs, tmp_path / "ab")
    fused = read_graph(tmp_path / "ab")
    fit = fit_se2(fused.pose[:, :2], fused.gt_xy)
    residual = np.linalg.norm(apply_se2(fit, fused.pose[:, :2]) - fused.gt_xy, axis=1)
    assert np.sqrt(np.mean(residual**2)) < 0.5, "gt of the two recordings disagree"
    assert result.fused_nodes > 0.8 * result.nodes
    extra = read_graph_manifest(tmp_path / "ab").extra
    assert extra["floorplan"].endswith("a-floorplan") and extra["gt_traj_to_map"] == pytest.approx([0.3, 10.0, 2.0])


@pytest.mark.parametrize("case", ["one", "twice", "out-is-input", "missing", "repeated-recording"])
def test_bad_inputs(runs, tmp_path, case):
    out = tmp_path / "out"
    if case == "one":
        args, match = [runs[0]], "at least two"
    elif case == "twice":
        args, match = [runs[0], runs[0]], "twice"
    elif case == "out-is-input":
        args, match, out = runs[:2], "one of the inputs", runs[1]
    elif case == "missing":
        args, match = [runs[0], tmp_path / "absent"], "not a run folder"
    else:
        align_stage.run(AlignConfig(), runs[:2], tmp_path / "ab")
        args, match = [tmp_path / "ab", runs[1]], "more than one input"
    with pytest.raises(InputError, match=match):
        align_stage.run(AlignConfig(), args, out)
    if case != "out-is-input":
        assert not out.exists()


def test_a_folder_without_a_graph(runs, tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(ArtefactError, match="not found"):
        align_stage.run(AlignConfig(), [runs[0], tmp_path / "empty"], tmp_path / "out")


def test_manifest_records_registrations(runs, tmp_path):
    result = align_stage.run(AlignConfig(), runs[:2], tmp_path / "ab")
    extra = json.loads((tmp_path / "ab" / "nodes.manifest.json").read_text())["extra"]
    assert [i["sequence"] for i in extra["inputs"]] == ["a", "b"]
    assert extra["inputs"][0]["estimated"] is False and extra["inputs"][1]["estimated"] is True
    assert result.inputs[1].inliers >= 4
    # b's frame is (1.0, 5.0, −3.0) away from the world, a's is the world (up to drift): b → a is about that.
    assert result.inputs[1].transform == pytest.approx((1.0, 5.0, -3.0), abs=0.5)


def test_per_frame_artefacts_are_combined(tmp_path):
    """With frames, segments, decisions and trajectories, the fused folder is a whole run folder."""
    world = make_world()
    runs = []
    for seed, (name, route, frame) in enumerate((("a", snake_route(world, "rows"), (0.0, 0.0, 0.0)),
                                                 ("b", snake_route(world, "cols"), (0.8, 2.0, -1.0)))):
        rec = make_recording(world, route, seed=seed, sequence=name, world_from_frame=frame)
        runs.append(write_recording(tmp_path / name, rec.graph, per_frame=True, t0_s=100.0))
    result = align_stage.run(AlignConfig(), runs, tmp_path / "ab")
    assert {p.name for p in result.per_frame} == {"frames.parquet", "segments.parquet", "decisions.parquet",
                                                   "trajectory.parquet"}
    graph = read_graph(tmp_path / "ab")
    frames, _ = read_frames(tmp_path / "ab")
    counts = [r.frames for r in result.recordings]
    assert len(frames) == sum(counts)
    assert np.all(np.diff(frames.timestamp_s) > 0)  # one timeline: b's clock was shifted after a's
    # Keyframe images are absolute paths of the right recording.
    for row_frames, row_images in zip(graph.keyframes, graph.keyframe_images, strict=True):
        for f, image in zip(row_frames, row_images, strict=True):
            assert image == (f"/data/a/f{f}.jpeg" if f < counts[0] else f"/data/b/f{f - counts[0]}.jpeg")
    segments = read_table(SEGMENTS.path(tmp_path / "ab"), SEGMENTS.name, SEGMENTS.schema_version)[0]
    assert len(np.unique(segments.column("segment").to_numpy())) == segments.num_rows
    assert sorted({s for row in graph.segments for s in row}) == sorted(segments.column("segment").to_pylist())
    decisions = read_decisions(tmp_path / "ab")
    fused = [d for d in decisions if d.reason.startswith("align:")]
    assert len(fused) == result.merged_input_nodes and all(d.accepted for d in fused)
    # A fusion records the frames its "same place" factor ties as one spot (the two members' most alike shared
    # views), so that evaluate map judges it like a loop closure: two frames of the fused node's segments.
    span = {int(sg): (int(a), int(b)) for sg, a, b in zip(segments.column("segment").to_pylist(),
                                                         segments.column("start").to_pylist(),
                                                         segments.column("end").to_pylist(), strict=True)}
    node_segments = {int(n): row for n, row in zip(graph.node_id.tolist(), graph.segments, strict=True)}
    assert fused and all(d.frame_new != d.frame_old for d in fused)
    for d in fused:
        assert any(span[sg][0] <= d.frame_new <= span[sg][1] for sg in node_segments[d.node])
        assert any(span[sg][0] <= d.frame_old <= span[sg][1] for sg in node_segments[d.node])
    scored = evaluate_map.evaluate(tmp_path / "ab")
    assert scored.loop_closures_unpaired == 0
    # a fused map's own figures: every fusion and every edge judged against both recordings' ground truth
    assert scored.fusion is not None and scored.fusion["recordings"] == 2
    assert scored.fusion["fusions"] == len(fused) and scored.edges_without_traversal == 0
    assert scored.fusion["fusion_precision"] >= 0.9 and scored.fusion["cross_revisits"] > 0
    single = evaluate_map.evaluate(runs[0])
    assert single.fusion is None and single.edges_without_traversal == 0
    # the fused map's node ATE against the maps it fused, each scored on its own
    own = [evaluate_map.evaluate(run).ate_opt_m for run in runs]
    assert scored.fusion["input_node_ate_m"] == pytest.approx(own)
    assert list(scored.fusion["input_nodes"]) == [read_graph(run).num_nodes for run in runs]
    assert scored.fusion["ate_over_inputs_mean"] == pytest.approx(scored.ate_opt_m / np.mean(own))
    # evaluate query counts every room category a recording visited (a lost room is a miss)
    assert set(visited_categories(tmp_path / "ab")) == {c for c in frames.category if c} and frames.category[0]
    assert visited_categories(runs[0]) == ()
    assert set(d.node for d in decisions) <= set(graph.node_id.tolist())
    # Matched frames are renumbered into the fused folder's frames, like its keyframes.
    own_a, own_b = (read_decisions(run) for run in runs)
    expected = [d.frame_new for d in own_a] + [d.frame_new + counts[0] for d in own_b]
    assert [d.frame_new for d in decisions if not d.reason.startswith("align:")] == expected
    assert min(expected) >= 0 and max(expected) >= counts[0]
    trajectory = read_trajectory(tmp_path / "ab")
    assert set(trajectory.node.tolist()) <= set(graph.node_id.tolist())
    # Every frame sits where its fused node's member ended up (the synthetic frames sit on their node).
    rows = graph.rows_of(trajectory.node)
    assert np.median(np.linalg.norm(trajectory.opt[:, :2] - graph.pose[rows, :2], axis=1)) < 0.5
    assert align_stage.run(AlignConfig(), runs, tmp_path / "ab").skipped
    (tmp_path / "ab" / "segments.parquet").unlink()
    assert not align_stage.run(AlignConfig(), runs, tmp_path / "ab").skipped


def test_an_input_rebuilt_since_alignment_has_no_reference_ate(tmp_path):
    """The fused map is judged against the maps it fused: once an input's nodes change, its ATE is another
    map's, and the ratios are unknown rather than wrong."""
    world = make_world()
    runs = [write_recording(tmp_path / name, make_recording(world, snake_route(world, way), seed=seed,
                                                            sequence=name).graph, per_frame=True)
            for seed, (name, way) in enumerate((("a", "rows"), ("b", "cols")))]
    align_stage.run(AlignConfig(), runs, tmp_path / "ab")
    assert evaluate_map.evaluate(tmp_path / "ab").fusion["ate_over_inputs_mean"] is not None
    moved = make_recording(world, snake_route(world, "cols"), seed=7, sequence="b").graph
    write_recording(tmp_path / "b", moved, per_frame=True)
    fusion = evaluate_map.evaluate(tmp_path / "ab").fusion
    assert fusion["input_node_ate_m"][0] is not None and fusion["input_node_ate_m"][1] is None
    assert fusion["ate_over_inputs_mean"] is None and fusion["ate_over_inputs_weighted"] is None
    shutil.rmtree(tmp_path / "a")
    assert list(evaluate_map.evaluate(tmp_path / "ab").fusion["input_node_ate_m"]) == [None, None]


def test_an_input_whose_segments_were_recomputed_is_refused(runs_per_frame, tmp_path):
    """Its graph's segment ids would no longer name the segments (and representatives) present."""
    world = graph_world.make_world(rooms_per_side=2, laps=1, seed=5)
    stale = graph_world.write_run(world, tmp_path / "b")
    build_graph.run(GraphConfig(), stale)
    moved = np.clip(world.seg_rep + 1, world.seg_start, world.seg_end)  # segmented again since
    graph_world.write_run(dataclasses.replace(world, seg_rep=moved), stale)
    with pytest.raises(ArtefactError, match=f"{stale.name}: nodes is stale"):
        align_stage.run(AlignConfig(), [runs_per_frame[0], stale], tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_alignment_view_refuses_a_single_recording(runs):
    with pytest.raises(InputError, match="not the output of vtslam align"):
        align_stage.alignment_view(runs[0])


@pytest.mark.parametrize("change", ["deleted", "rebuilt"])
def test_a_missing_or_changed_source_falls_back_with_a_warning(tmp_path, change):
    runs = _three_runs(tmp_path / "runs", per_frame=True)
    once = align_stage.run(AlignConfig(), runs, tmp_path / "abc")
    align_stage.run(AlignConfig(), runs[:2], tmp_path / "ab")
    expanded = align_stage.run(AlignConfig(), [tmp_path / "ab", runs[2]], tmp_path / "ab+c")
    assert expanded.expansions[0].mode is Incremental.EXPANDED
    if change == "deleted":
        shutil.rmtree(runs[1])
    else:  # the same recording's graph built again, differently: the map no longer describes it
        world = make_world()
        rec = make_recording(world, snake_route(world, "cols") + loop_route(world, 1), seed=7, sequence="b",
                             drift_m=0.1, world_from_frame=(1.0, 5.0, -3.0))
        write_recording(runs[1], rec.graph, per_frame=True)
    then = align_stage.run(AlignConfig(), [tmp_path / "ab", runs[2]], tmp_path / "ab+c")
    assert not then.skipped, "the expanded result must not be reused once a source changed"
    assert [e.mode for e in then.expansions] == [Incremental.FALLBACK]
    assert len(then.warnings) == 1 and ("missing" if change == "deleted" else "changed") in then.warnings[0]
    assert str(runs[1].resolve()) in then.warnings[0]
    extra = read_graph_manifest(tmp_path / "ab+c").extra
    assert extra["incremental"] == "fallback" and extra["aligned_from"] == [str((tmp_path / "ab").resolve()),
                                                                              str(runs[2].resolve())]
    assert [r.run_dir for r in then.recordings] == [r.run_dir for r in once.recordings]
    assert abs(then.nodes - once.nodes) <= 0.1 * once.nodes
    again = align_stage.run(AlignConfig(), [tmp_path / "ab", runs[2]], tmp_path / "ab+c")
    assert again.skipped and again.warnings == then.warnings


def test_independent_of_the_order_of_the_recordings(runs_per_frame, tmp_path):
    """a, b, c and c, b, a give one map up to the gauge (the first input sets the frame)."""
    forward = align_stage.run(AlignConfig(), runs_per_frame, tmp_path / "abc")
    backward = align_stage.run(AlignConfig(), runs_per_frame[::-1], tmp_path / "cba")
    assert abs(forward.nodes - backward.nodes) <= 0.05 * forward.nodes
    _assert_overlay(read_graph(tmp_path / "abc"), read_graph(tmp_path / "cba"))


def _write_frame_descriptors(run_dir: Path, nudge: float = 0.0) -> None:
    """descriptors.npz as the embed stage writes it: one row per frame (here each keyframe's own row,
    the first one nudged by ``nudge`` and normalised again)."""
    from vtslam_cli.io.descriptors import write_descriptors
    from vtslam_cli.io.schemas import DESCRIPTORS

    graph = read_graph(run_dir)
    order = np.argsort(graph.descriptor_frame)
    desc, frame = graph.descriptors[order].copy(), graph.descriptor_frame[order]
    desc[0] += nudge
    desc[0] /= np.linalg.norm(desc[0])
    write_descriptors(DESCRIPTORS.path(run_dir), [desc], count=len(desc), dim=desc.shape[1], frame=frame,
                      stage="embed", config={}, inputs={})


def test_frame_descriptors_are_matched_and_checked(runs_per_frame, tmp_path):
    """With descriptors.npz the recordings' frames are matched (here they are the keyframes, so the map is the
    one keyframes give); the descriptors are an input: changing them reruns."""
    from vtslam_cli.core.mapping.align import MatchViews

    copies = []
    for d in runs_per_frame:
        shutil.copytree(d, tmp_path / d.name)
        _write_frame_descriptors(tmp_path / d.name)
        copies.append(tmp_path / d.name)
    frames = align_stage.run(AlignConfig(), copies, tmp_path / "frames")
    manifest = read_graph_manifest(tmp_path / "frames")
    assert all(f"descriptors[{i}]" in manifest.inputs for i in range(3))
    keyframes = align_stage.run(AlignConfig(match_views=MatchViews.KEYFRAMES), copies, tmp_path / "keyframes")
    assert frames.nodes == keyframes.nodes
    np.testing.assert_allclose(read_graph(tmp_path / "frames").pose, read_graph(tmp_path / "keyframes").pose,
                               atol=1e-6)
    assert align_stage.run(AlignConfig(), copies, tmp_path / "frames").skipped
    _write_frame_descriptors(copies[1], nudge=0.01)
    assert not align_stage.run(AlignConfig(), copies, tmp_path / "frames").skipped


def test_undone_fusions_are_logged_and_explained(runs_per_frame, tmp_path, monkeypatch):
    """Fusions the guard undoes (here: every tie's members made to look 10 m apart, one round) are each a
    rejected decision that ``vtslam explain`` shows on the node that left and on the place it left."""
    from vtslam_cli.core.mapping.align import guard
    from vtslam_cli.stages.explain import explain

    out = tmp_path / "guarded"
    with monkeypatch.context() as patch:
        patch.setattr(guard, "translation_residuals", lambda factors, poses: np.full(len(factors), 10.0))
        align_stage.run(AlignConfig(guard_max_rounds=1), runs_per_frame[:2], out)
    undone = read_graph_manifest(out).extra["undone_fusions"]
    logged = [d for d in read_decisions(out) if d.reason.startswith("align guard")]
    assert undone and len(logged) == len(undone)
    assert not any(d.accepted for d in logged)
    first = logged[0]
    assert first.reason in [d.reason for d in explain(out, first.node).own]
    assert first.reason in [d.reason for d in explain(out, first.best_candidate).considered]
    relaxed = tmp_path / "relaxed"
    align_stage.run(AlignConfig(guard_max_rounds=0), runs_per_frame[:2], relaxed)
    assert read_graph_manifest(relaxed).extra["undone_fusions"] == []


def test_recordings_are_named_apart():
    """Two COLD sequences both read from a folder "data" are named by the folder above; distinct names stay."""
    from vtslam_cli.stages.align_inputs import recording_names

    roots = [Path("/cold/saarbruecken_seq1/data"), Path("/cold/saarbruecken_seq2/data")]
    assert recording_names(["data", "data"], roots) == ["saarbruecken_seq1", "saarbruecken_seq2"]
    assert recording_names(["a", "b"], roots) == ["a", "b"]
    assert recording_names(["", "b"], [Path("/runs/x"), Path("/runs/y")]) == ["x", "b"]
