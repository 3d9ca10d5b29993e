import dataclasses
from pathlib import Path

import numpy as np
import pytest

from tests.support.semantic_maps import make_world_graph, write_world
from vtslam_cli.core.mapping.graph import Decision, DecisionKind
from vtslam_cli.core.mapping.segment import Segments
from vtslam_cli.core.semantics.config import FrameSource, LabelConfig
from vtslam_cli.errors import ArtefactError, ConfigError, InputError
from vtslam_cli.io.artefacts import read_manifest, write_table
from vtslam_cli.io.config import load_config, section
from vtslam_cli.io.graph_store import read_graph, read_graph_manifest, write_graph
from vtslam_cli.io.labels_store import read_labels
from vtslam_cli.io.schemas import FRAMES, NODES, SEGMENTS
from vtslam_cli.io.segments_table import read_segments, segments_table
from vtslam_cli.stages import label as label_stage


def _conf(**changes: object) -> LabelConfig:
    conf = section(load_config(), "label", LabelConfig)
    return dataclasses.replace(conf, **changes)


def test_groundtruth_labels_then_skip_then_rerun_on_change(tmp_path: Path) -> None:
    run = write_world(tmp_path / "run")
    conf = _conf(detector="groundtruth")
    first = label_stage.run(conf, run)
    assert not first.skipped and first.nodes == 18 and first.detector == "groundtruth"
    labels, _ = read_labels(run)
    by_room = {lab.room_type for lab in labels}
    assert {"kitchen", "toilet", "office", "conference room", "corridor"} <= by_room
    kitchen = next(lab for lab in labels if lab.room_type == "kitchen")
    assert (kitchen.sentence.startswith("a kitchen with ") and "refrigerator" in kitchen.sentence) or \
        "microwave" in kitchen.sentence
    assert label_stage.run(conf, run).skipped
    assert not label_stage.run(dataclasses.replace(conf, min_keyframes=2), run).skipped
    assert not label_stage.run(dataclasses.replace(conf, min_keyframes=2), run, overwrite=True).skipped


def test_labels_are_deterministic(tmp_path: Path) -> None:
    conf = _conf(detector="groundtruth")
    for name in ("a", "b"):
        label_stage.run(conf, write_world(tmp_path / name))
    assert (tmp_path / "a" / "labels.parquet").read_bytes() == (tmp_path / "b" / "labels.parquet").read_bytes()


def test_groundtruth_without_sidecar_is_one_clear_error(tmp_path: Path) -> None:
    run = write_world(tmp_path / "run", with_objects=False)
    with pytest.raises(InputError, match="groundtruth"):
        label_stage.run(_conf(detector="groundtruth"), run)
    assert not (run / "labels.parquet").exists()


def test_ssd_on_real_photographs(tmp_path: Path) -> None:
    data = pytest.importorskip("skimage.data")
    import cv2

    images = []
    for i, photo in enumerate((data.chelsea(), data.coffee())):
        path = tmp_path / "seq" / "std_cam" / f"t{i}.jpeg"
        path.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(path), np.ascontiguousarray(photo[:, :, ::-1]))
        images.append(str(path))
    run = write_world(tmp_path / "run", rooms=("KT",), keyframes=1, image_paths=images)
    result = label_stage.run(_conf(), run)
    labels, manifest = read_labels(run)
    assert manifest.extra["detector"] == "ssd-mobilenet-v2-coco"
    assert "cat" not in labels[0].objects.objects  # label.ignore_classes: no cat lives on an office floor
    assert "cup" in labels[1].objects.objects and labels[1].image == images[1]
    assert "cup" in result.classes
    label_stage.run(_conf(ignore_classes=()), run)
    assert "cat" in read_labels(run)[0][0].objects.objects


def test_missing_image_is_an_input_error(tmp_path: Path) -> None:
    run = write_world(tmp_path / "run", rooms=("KT",), keyframes=1,
                      image_paths=[str(tmp_path / "absent0.jpeg"), str(tmp_path / "absent1.jpeg")])
    with pytest.raises(InputError, match=r"image not found: .*absent0\.jpeg"):  # io.images.read_image_bgr's message
        label_stage.run(_conf(), run)


def _world_with_segments(run_dir: Path, frames_per_node: int = 4) -> tuple[Path, list[list[str]]]:
    """The synthetic world rebuilt as build-graph would leave it: one segment of ``frames_per_node``
    frames per node, of which only the first is a keyframe, and segments.parquet among the graph's inputs."""
    run = write_world(run_dir, keyframes=frames_per_node)
    graph, visible = make_world_graph(keyframes=frames_per_node)
    k = graph.num_nodes
    start = np.arange(k, dtype=np.int64) * frames_per_node
    segments = Segments(start, start + frames_per_node - 1, start.copy(), tuple(np.array([s]) for s in start))
    seg_manifest = write_table(SEGMENTS.path(run), segments_table(segments), artefact=SEGMENTS.name,
                               schema_version=SEGMENTS.schema_version, stage="segment", config={}, inputs={})
    frames_manifest = read_manifest(FRAMES.path(run), FRAMES.name, FRAMES.schema_version)
    graph = dataclasses.replace(graph, keyframes=tuple((int(s),) for s in start),
                                keyframe_images=tuple((f"t{int(s)}.jpeg",) for s in start))
    write_graph(run, graph, stage="build-graph", config={"seed": 0},
                inputs={FRAMES.name: frames_manifest.sha256, SEGMENTS.name: seg_manifest.sha256})
    return run, visible


def test_segment_frames_are_labelled_with_a_stride(tmp_path: Path) -> None:
    run, visible = _world_with_segments(tmp_path / "run")
    conf = _conf(detector="groundtruth", frame_stride=2)
    result = label_stage.run(conf, run)
    assert result.frames == FrameSource.SEGMENTS.value
    labels, manifest = read_labels(run)
    assert manifest.extra["frames_labelled"] == 2 * len(labels)
    for row, lab in enumerate(labels):
        seen = {o for f in (4 * row, 4 * row + 2) for o in visible[f]}
        assert lab.objects.num_keyframes == 2 and set(lab.objects.objects) == seen, row
    assert label_stage.run(conf, run).skipped
    every = label_stage.run(dataclasses.replace(conf, frame_stride=1), run)
    assert not every.skipped and read_labels(run)[1].extra["frames_labelled"] == 4 * len(labels)
    only_keyframes = label_stage.run(dataclasses.replace(conf, frames=FrameSource.KEYFRAMES), run)
    assert only_keyframes.frames == "keyframes"
    assert all(lab.objects.num_keyframes == 1 for lab in read_labels(run)[0])


def test_a_stay_is_not_labelled_where_its_node_has_other_frames(tmp_path: Path) -> None:
    """The way back out of a place faces its exit and sees the room beyond: a node that took in a stay
    (``graph.same_place_m``) is labelled from its other segments' frames, the stay's keyframe left out;
    the same segment fused by a loop closure is labelled with the rest."""
    run, visible = _world_with_segments(tmp_path / "run")
    graph, inputs = read_graph(run), read_graph_manifest(run).inputs
    segments, keyframes = list(graph.segments), list(graph.keyframes)
    segments[1], keyframes[1] = (1, 3), (4, 12)  # node 1 (a room) took in segment 3 (another room's frames)
    images = tuple(tuple(f"t{f}.jpeg" for f in kf) for kf in keyframes)
    graph = dataclasses.replace(graph, segments=tuple(segments), keyframes=tuple(keyframes), keyframe_images=images)
    own, beyond = ({o for f in range(a, a + 4) for o in visible[f]} for a in (4, 12))
    assert beyond - own
    node = int(graph.node_id[1])
    for kind, seen, frames in ((DecisionKind.STAY, own, 4), (DecisionKind.LOOP, own | beyond, 8)):
        taken_in = Decision(3, node, (), -1, float("nan"), float("nan"), float("nan"), kind is DecisionKind.LOOP,
                            kind, "taken in by node 1")
        write_graph(run, graph, stage="build-graph", config={"seed": 0}, inputs=inputs, decisions=[taken_in])
        label_stage.run(_conf(detector="groundtruth", frame_stride=1), run, overwrite=True)
        label = read_labels(run)[0][1]
        assert label.node == node and set(label.objects.objects) == seen, kind
        assert label.objects.num_keyframes == frames, kind


def test_graph_without_segments_is_labelled_from_keyframes(tmp_path: Path) -> None:
    result = label_stage.run(_conf(detector="groundtruth"), write_world(tmp_path / "run"))
    assert result.frames == "keyframes"


def test_segments_changed_after_the_graph_are_refused(tmp_path: Path) -> None:
    run, _ = _world_with_segments(tmp_path / "run")
    segments = Segments(np.array([0]), np.array([71]), np.array([0]), (np.array([0]),))
    write_table(SEGMENTS.path(run), segments_table(segments), artefact=SEGMENTS.name,
                schema_version=SEGMENTS.schema_version, stage="segment", config={}, inputs={})
    with pytest.raises(ArtefactError, match="segments"):
        label_stage.run(_conf(detector="groundtruth"), run)
    assert not (run / "labels.parquet").exists()


def test_fused_graph_is_labelled_from_the_segments_made_from_it(tmp_path: Path) -> None:
    """align writes a fused graph's segments after the graph, with the graph's checksum among their inputs."""
    run, _ = _world_with_segments(tmp_path / "run")
    graph_manifest = read_graph_manifest(run)
    segments, _ = read_segments(run)
    write_graph(run, read_graph(run), stage="align", config={"seed": 0},
                inputs={FRAMES.name: graph_manifest.inputs[FRAMES.name]})
    unrelated = label_stage.run(_conf(detector="groundtruth"), run)
    assert unrelated.frames == "keyframes" and "neither the graph's input nor made from it" in unrelated.fallback
    write_table(SEGMENTS.path(run), segments_table(segments), artefact=SEGMENTS.name,
                schema_version=SEGMENTS.schema_version, stage="align", config={},
                inputs={NODES.name: read_graph_manifest(run).sha256})
    fused = label_stage.run(_conf(detector="groundtruth", frame_stride=1), run)
    assert fused.frames == "segments" and fused.fallback is None
    assert read_labels(run)[1].extra["frames_labelled"] == 4 * fused.nodes


def test_missing_segments_say_why_keyframes_were_used(tmp_path: Path) -> None:
    result = label_stage.run(_conf(detector="groundtruth"), write_world(tmp_path / "run"))
    assert result.fallback == "no segments.parquet next to the graph"
    assert label_stage.run(_conf(detector="groundtruth", frames=FrameSource.KEYFRAMES),
                           tmp_path / "run").fallback is None


def test_label_refuses_a_missing_vocabulary_before_any_work() -> None:
    with pytest.raises(ConfigError, match="no vocabulary file for 'xx'"):
        label_stage.check_config(LabelConfig(languages=("es", "xx")))
    label_stage.check_config(LabelConfig())
