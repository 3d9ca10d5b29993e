"""Stage ``label``: detect objects in every keyframe of every node, aggregate, describe and embed.

Reads the graph of a run folder (``nodes.parquet`` …), writes ``labels.parquet`` and
``label_embeddings.npz`` (by default next to the graph). No image stitching: the detector sees each
frame as recorded. With ``label.frames: segments`` it sees every ``frame_stride``-th frame of each
node's segments besides the keyframes: the ``segments.parquet`` the graph was built from, or the one
``vtslam align`` wrote next to a fused graph (its recordings' segments, renumbered, made from that very
graph), so a fused map is labelled from its recordings' frames. Without either the keyframes are used,
and :attr:`LabelOutputs.fallback` says why. A segment the decision log calls a ``stay`` (the way back
out past the spot the one before it stood on, ``graph.same_place_m``), or a ``tie`` that stayed so, faces the
place's exit, and what it sees lies mostly beyond the place: its frames are not labelled, unless its node has
no others. Image detections are judged over time
(:func:`~vtslam_cli.core.semantics.temporal.vote_detections` over each node's frames in time order).
"""

from __future__ import annotations

import collections
import dataclasses
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vtslam_cli.core.evaluation.semantic_eval import RoomTypeEvaluation, evaluate_room_types
from vtslam_cli.core.mapping.graph import Graph, further_visits
from vtslam_cli.core.memory import label_peak_bytes
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.core.result import Result, Section, stage_title
from vtslam_cli.core.semantics.config import FrameSource, LabelConfig
from vtslam_cli.core.semantics.presence import NodeAreas, NodeDetections, node_frames, presence_from_detections
from vtslam_cli.core.semantics.room_shape import CorridorShape, corridor_shaped, place_shapes
from vtslam_cli.core.semantics.semantic import build_vocabulary, describe
from vtslam_cli.core.semantics.temporal import vote_mask
from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.artefacts import Manifest, check_lineage, file_sha256, is_fresh, locks_output, read_manifest
from vtslam_cli.io.frames_table import read_frames
from vtslam_cli.io.graph_store import read_decisions, read_graph, read_graph_manifest, read_trajectory
from vtslam_cli.io.images import read_image_bgr
from vtslam_cli.io.labels_store import LabelEmbeddings, NodeLabel, read_labels, sidecar_visible_objects, write_labels
from vtslam_cli.io.resources import check_memory
from vtslam_cli.io.schemas import DECISIONS, FRAMES, LABEL_EMBEDDINGS, LABELS, NODES, SEGMENTS, TRAJECTORY
from vtslam_cli.io.segments_table import read_segments
from vtslam_cli.io.vocabulary_files import read_languages
from vtslam_cli.models.detectors import DetectorKind, load_detector, parse_detector
from vtslam_cli.models.text import TextEncoder, load_text_encoder

if TYPE_CHECKING:
    from vtslam_cli.stages.query import SemanticMap

__all__ = ["LabelOutputs", "check_config", "evaluate", "evaluate_semantic_map", "frame_image_paths",
           "labelled_frames", "run"]


@dataclasses.dataclass(frozen=True)
class LabelOutputs:
    """Where the labels went and what they hold."""

    labels_path: Path
    embeddings_path: Path
    nodes: int
    labelled_nodes: int  # nodes with at least one object
    classes: tuple[str, ...]  # every class seen, sorted
    room_types: dict[str, int]  # nodes per inferred room type
    detector: str
    text_encoder: str
    frames: str  # the FrameSource the detector saw (segments falls back to keyframes, see the module docstring)
    skipped: bool
    fallback: str | None = None  # why label.frames segments fell back to the keyframes (None: it did not)

    def as_result(self) -> Result:
        """``vtslam label``'s report: nodes labelled, classes and room types seen, detector, frames used."""
        row = (
            str(self.nodes), str(self.labelled_nodes), ", ".join(self.classes) or "—",
            ", ".join(f"{k} {v}" for k, v in self.room_types.items()), f"{self.detector} / {self.text_encoder}",
            self.frames if self.fallback is None else f"{self.frames} ({self.fallback})",
        )
        payload = {
            "nodes": self.nodes, "labelled_nodes": self.labelled_nodes, "classes": list(self.classes),
            "room_types": self.room_types, "detector": self.detector, "text_encoder": self.text_encoder,
            "frames": self.frames, "labels": str(self.labels_path), "embeddings": str(self.embeddings_path),
            "skipped": self.skipped, "frames_fallback": self.fallback,
        }
        return Result(
            payload,
            (Section(stage_title(f"{self.labels_path}", self.skipped),
                     ("nodes", "with objects", "classes seen", "room types", "detector / text encoder", "frames"),
                     (row,)),),
            lines=() if self.fallback is None else (
                f"label.frames is segments, but {self.fallback}: labelled from the keyframes",),
        )


def _frames_manifest(graph_dir: Path) -> Manifest | None:
    path = FRAMES.path(graph_dir)
    return read_manifest(path, FRAMES.name, FRAMES.schema_version) if path.exists() else None


def frame_image_paths(graph: Graph, graph_dir: Path, frames_per_node: list[tuple[int, ...]]
                      ) -> list[list[str | None]]:
    """Absolute image path of every listed frame of every node (None where unknown).

    A keyframe whose ``keyframe_images`` entry is an absolute path uses it as it is; other frames are
    resolved through the run's frames table (frame index → ``image_path``).
    """
    by_frame: dict[int, str | None] | None = None
    out: list[list[str | None]] = []
    for frames, keyframes, images in zip(frames_per_node, graph.keyframes, graph.keyframe_images, strict=True):
        named = {int(f): images[i] for i, f in enumerate(keyframes) if i < len(images)}
        row: list[str | None] = []
        for frame in frames:
            name = named.get(int(frame), "")
            if name and Path(name).is_absolute():
                row.append(name)
                continue
            if by_frame is None:
                by_frame = {}
                if FRAMES.path(graph_dir).exists():
                    table, _ = read_frames(graph_dir)
                    by_frame = dict(enumerate(table.image_path))
            row.append(by_frame.get(int(frame)))
        out.append(row)
    return out


def _segments_fallback(conf: LabelConfig, graph_dir: Path, nodes_manifest: Manifest) -> str | None:
    """Why ``label.frames: segments`` cannot be honoured here (None: it can, or keyframes were asked for).

    The segments must be those the graph was built from (their checksum among the nodes' inputs) or
    be made from this graph (``vtslam align`` writes a fused graph's segments with the graph's checksum
    among theirs).
    """
    if conf.frames is not FrameSource.SEGMENTS:
        return None
    path = SEGMENTS.path(graph_dir)
    if not path.exists():
        return f"no {path.name} next to the graph"
    if SEGMENTS.name in nodes_manifest.inputs:
        return None
    manifest = read_manifest(path, SEGMENTS.name, SEGMENTS.schema_version)
    if manifest.inputs.get(NODES.name) == nodes_manifest.sha256:
        return None
    return f"{path.name} is neither the graph's input nor made from it"


def _uses_segments(conf: LabelConfig, graph_dir: Path, nodes_manifest: Manifest) -> bool:
    return conf.frames is FrameSource.SEGMENTS and _segments_fallback(conf, graph_dir, nodes_manifest) is None


def labelled_frames(conf: LabelConfig, graph: Graph, graph_dir: Path, nodes_manifest: Manifest
                    ) -> tuple[list[tuple[int, ...]], FrameSource]:
    """The frames the detector sees at each node, and the source they came from.

    ``segments`` needs the ``segments.parquet`` the graph was built from or made from it (see
    :func:`_segments_fallback`); without it the keyframes are used. A node's stays and ties that stayed
    (:func:`_stay_segments`, see the module docstring) and their keyframes are left out where it has other
    segments.
    """
    keyframes = [tuple(int(f) for f in kf) for kf in graph.keyframes]
    if not _uses_segments(conf, graph_dir, nodes_manifest):
        return keyframes, FrameSource.KEYFRAMES
    path = SEGMENTS.path(graph_dir)
    segments, manifest = read_segments(graph_dir)
    check_lineage({NODES.name: nodes_manifest, SEGMENTS.name: manifest})
    stays = _stay_segments(graph_dir)
    out = []
    for node, (kf, segs) in enumerate(zip(keyframes, graph.segments, strict=True)):
        bad = [s for s in segs if not 0 <= s < len(segments)]
        if bad:
            raise ArtefactError(f"{NODES.path(graph_dir)}: node row {node} lists segments {bad} that "
                                f"{path} (with {len(segments)} segments) lacks")
        ranges = [(int(segments.start[s]), int(segments.end[s])) for s in segs]
        inward = [r for s, r in zip(segs, ranges, strict=True) if s not in stays]
        if inward and len(inward) < len(ranges):
            ranges = inward
            kf = tuple(f for f in kf if any(a <= f <= b for a, b in ranges))
        out.append(node_frames(kf, ranges, conf.frame_stride))
    return out, FrameSource.SEGMENTS


def _stay_segments(graph_dir: Path) -> set[int]:
    """The segments the graph's decision log shows joining the place just left without a fusion
    (:func:`~vtslam_cli.core.mapping.graph.further_visits`; none without a log)."""
    if not DECISIONS.path(graph_dir).exists():
        return set()
    return further_visits(read_decisions(graph_dir))


def _groundtruth_detections(graph: Graph, graph_dir: Path, frames_per_node: list[tuple[int, ...]],
                            images: list[list[str | None]], progress: ProgressFn
                            ) -> tuple[NodeDetections, NodeAreas]:
    """Per node, per listed frame: the simulator's visible objects with confidence 1, and their box areas."""
    flat = [p for row in images for p in row]
    visible = sidecar_visible_objects(flat)
    frames_objects: list[list[str]] | None = None
    if any(v is None for v in visible) and FRAMES.path(graph_dir).exists():
        frames, _ = read_frames(graph_dir)
        frames_objects = frames.visible_objects
    detections: list[list[list[tuple[str, float]]]] = []
    areas: list[list[list[float]]] = []
    k = 0
    missing = 0
    for frames in frames_per_node:
        node_dets, node_areas = [], []
        for frame in frames:
            seen = visible[k]
            if seen is None and frames_objects is not None and 0 <= int(frame) < len(frames_objects):
                seen = [(str(o), math.nan) for o in frames_objects[int(frame)]]
            if seen is None:
                missing += 1
                seen = []
            node_dets.append([(name, 1.0) for name, _ in seen])
            node_areas.append([area for _, area in seen])
            k += 1
        detections.append(node_dets)
        areas.append(node_areas)
        progress(len(detections), graph.num_nodes, "ground truth")
    if flat and missing == len(flat):
        raise InputError(
            "detector groundtruth needs the simulator's visible objects (groundtruth/frames.parquet next to "
            "std_cam/, or visible_objects in the run's frames table); this graph's frames have none"
        )
    return detections, areas


def _image_detections(conf: LabelConfig, images: list[list[str | None]],
                      progress: ProgressFn) -> tuple[NodeDetections, NodeAreas, str]:
    """Per node, per listed frame: the detector's classes and confidences, and their box areas."""
    detector = load_detector(parse_detector(conf.detector), min_confidence=conf.min_confidence,
                             nms_iou=conf.nms_iou, tiles=conf.tiles)
    ignored = set(conf.ignore_classes)
    total = sum(len(row) for row in images)
    done = 0
    detections: list[list[list[tuple[str, float]]]] = []
    areas: list[list[list[float]]] = []
    for row in images:
        node_dets, node_areas = [], []
        for path in row:
            if path is None:
                raise InputError("a frame has no image path (the dataset has no images); use "
                                 "--detector groundtruth on simulated data")
            found = [d for d in detector.detect(read_image_bgr(path)) if d.label not in ignored]
            node_dets.append([(d.label, d.confidence) for d in found])
            node_areas.append([max(0.0, d.box[2] - d.box[0]) * max(0.0, d.box[3] - d.box[1]) for d in found])
            done += 1
            progress(done, total, Path(path).name)
        mask = vote_mask(node_dets, window=conf.vote_window, min_votes=conf.vote_min,
                         min_confidence=conf.min_confidence)
        detections.append([[d for d, keep in zip(f, m, strict=True) if keep] for f, m in zip(node_dets, mask,
                                                                                            strict=True)])
        areas.append([[a for a, keep in zip(f, m, strict=True) if keep] for f, m in zip(node_areas, mask,
                                                                                       strict=True)])
    return detections, areas, detector.name


def _corridor_nodes(conf: LabelConfig, graph: Graph, graph_dir: Path) -> list[bool] | None:
    """Which nodes the map's shape calls corridors (from ``trajectory.parquet``'s optimised poses); None without it."""
    if not conf.corridor_room or not TRAJECTORY.path(graph_dir).exists():
        return None
    trajectory = read_trajectory(graph_dir)
    positions = [trajectory.opt[trajectory.node == node, :2] for node in graph.node_id.tolist()]
    thresholds = CorridorShape(conf.corridor_min_length_m, conf.corridor_min_elongation, conf.corridor_min_neighbours)
    return [corridor_shaped(shape, thresholds)
            for shape in place_shapes(graph.node_id, graph.edge_u, graph.edge_v, positions)]


def check_config(conf: LabelConfig) -> None:
    """Refuse an unknown detector, a missing model file or vocabulary file before any work starts."""
    read_languages(conf.languages)
    spec = parse_detector(conf.detector)
    if spec.kind is DetectorKind.YOLO_ONNX and (spec.path is None or not spec.path.is_file()):
        raise InputError(f"YOLO ONNX model not found: {spec.path}")


def _config_and_inputs(conf: LabelConfig, graph_dir: Path) -> tuple[dict[str, Any], dict[str, str], Manifest]:
    nodes_manifest = read_graph_manifest(graph_dir)
    frames_manifest = _frames_manifest(graph_dir)
    manifests = {NODES.name: nodes_manifest}
    if frames_manifest is not None:
        manifests[FRAMES.name] = frames_manifest
    if _uses_segments(conf, graph_dir, nodes_manifest):
        manifests[SEGMENTS.name] = read_manifest(SEGMENTS.path(graph_dir), SEGMENTS.name, SEGMENTS.schema_version)
        if DECISIONS.path(graph_dir).exists():  # its stays are not labelled (labelled_frames)
            manifests[DECISIONS.name] = read_manifest(DECISIONS.path(graph_dir), DECISIONS.name,
                                                      DECISIONS.schema_version)
    if conf.corridor_room and TRAJECTORY.path(graph_dir).exists():
        manifests[TRAJECTORY.name] = read_manifest(TRAJECTORY.path(graph_dir), TRAJECTORY.name,
                                                   TRAJECTORY.schema_version)
    check_lineage(manifests)
    inputs = {name: m.sha256 for name, m in manifests.items()}
    check_config(conf)
    inputs.update(read_languages(conf.languages)[1])
    spec = parse_detector(conf.detector)
    if spec.kind is DetectorKind.YOLO_ONNX and spec.path is not None:
        inputs["detector_model"] = file_sha256(spec.path)
    config = {"label": dataclasses.asdict(conf), "graph_dir": str(Path(graph_dir).resolve())}
    return config, inputs, nodes_manifest


def _summary(labels: list[NodeLabel], out_dir: Path, detector: str, encoder: str, frames: str,
             skipped: bool, fallback: str | None) -> LabelOutputs:
    classes = sorted({o for lab in labels for o in lab.objects.objects})
    room_types = collections.Counter(lab.room_type or "unknown" for lab in labels)
    return LabelOutputs(
        labels_path=LABELS.path(out_dir),
        embeddings_path=LABEL_EMBEDDINGS.path(out_dir),
        nodes=len(labels),
        labelled_nodes=sum(1 for lab in labels if lab.objects.objects),
        classes=tuple(classes),
        room_types=dict(sorted(room_types.items())),
        detector=detector,
        text_encoder=encoder,
        frames=frames,
        skipped=skipped,
        fallback=fallback,
    )


@locks_output("out_dir", "graph_dir")
def run(
    conf: LabelConfig,
    graph_dir: Path,
    out_dir: Path | None = None,
    *,
    overwrite: bool = False,
    progress: ProgressFn | None = None,
    encoder: TextEncoder | None = None,
) -> LabelOutputs:
    """Label every node of the graph in ``graph_dir``; write into ``out_dir`` (default: ``graph_dir``).

    ``encoder`` lets a caller reuse a loaded text encoder (it must be ``conf.text_encoder``).
    """
    graph_dir = Path(graph_dir)
    out_dir = graph_dir if out_dir is None else Path(out_dir)
    progress = progress or no_progress
    config, inputs, nodes_manifest = _config_and_inputs(conf, graph_dir)
    if not overwrite and is_fresh(LABELS.path(out_dir), config, inputs, LABELS.schema_version):
        labels, labels_manifest = read_labels(out_dir, nodes_manifest)
        if is_fresh(LABEL_EMBEDDINGS.path(out_dir), config, {**inputs, LABELS.name: labels_manifest.sha256},
                    LABEL_EMBEDDINGS.schema_version):
            extra = labels_manifest.extra
            return _summary(labels, out_dir, str(extra.get("detector")), str(extra.get("text_encoder")),
                            str(extra.get("frames", FrameSource.KEYFRAMES.value)), True,
                            extra.get("frames_fallback"))
    graph = read_graph(graph_dir)
    frames_per_node, source = labelled_frames(conf, graph, graph_dir, nodes_manifest)
    fallback = _segments_fallback(conf, graph_dir, nodes_manifest)
    images = frame_image_paths(graph, graph_dir, frames_per_node)
    spec = parse_detector(conf.detector)
    check_memory(label_peak_bytes(spec.kind is not DetectorKind.GROUNDTRUTH, sum(map(len, frames_per_node))),
                 f"vtslam label ({spec.kind.value}, {conf.text_encoder.value})", "label on a machine with more memory")
    if spec.kind is DetectorKind.GROUNDTRUTH:
        detections, areas = _groundtruth_detections(graph, graph_dir, frames_per_node, images, progress)
        detector_name = spec.kind.value
    else:
        detections, areas, detector_name = _image_detections(conf, images, progress)
    if encoder is None:
        encoder = load_text_encoder(conf.text_encoder)
    elif encoder.name != conf.text_encoder.value:
        raise InputError(f"text encoder {encoder.name!r} given, the config asks for {conf.text_encoder.value!r}")
    vocabulary = build_vocabulary(conf.rooms, conf.object_names, languages=read_languages(conf.languages)[0])
    room_names = [r.name for r in conf.rooms]
    nodes = presence_from_detections(graph.node_id.tolist(), detections, conf, vocabulary, areas,
                                     corridor=_corridor_nodes(conf, graph, graph_dir))
    labels: list[NodeLabel] = []
    for row, objects in enumerate(nodes.objects):
        affinity = nodes.room_affinity[row]
        room_type = room_names[int(np.argmax(affinity))] if affinity.sum() > 0 else None
        score = float(affinity.max() / affinity.sum()) if room_type else float("nan")
        image_row = images[row]
        image = image_row[objects.best_keyframe] if objects.best_keyframe >= 0 else next(
            (p for p in image_row if p), None)
        labels.append(NodeLabel(objects, room_type, score,
                                describe(objects.objects, room_type, conf.max_sentence_objects), image))
    sentence_emb = encoder.encode([lab.sentence for lab in labels])
    phrase_emb = encoder.encode(list(vocabulary.phrases))
    embeddings = LabelEmbeddings(
        node=graph.node_id.copy(),
        sentence=sentence_emb.reshape(len(labels), -1) if labels else np.zeros((0, encoder.dim), np.float32),
        phrase=phrase_emb,
        vocabulary=vocabulary,
        presence=nodes.presence,
        support=nodes.support,
    )
    extra = {"detector": detector_name, "text_encoder": encoder.name, "embedding_dim": int(encoder.dim),
             "pose_frame": graph.pose_frame.value, "nodes": graph.num_nodes, "frames": source.value,
             "frames_labelled": sum(len(f) for f in frames_per_node), "frames_fallback": fallback,
             "odometry": nodes_manifest.extra.get("odometry")}
    write_labels(out_dir, labels, embeddings, config=config, inputs=inputs, extra=extra)
    return _summary(labels, out_dir, detector_name, encoder.name, source.value, False, fallback)


def evaluate(run_dir: Path) -> RoomTypeEvaluation:
    """Room-type accuracy of ``RUN/labels.parquet`` against its graph's ground-truth node categories
    (:func:`evaluate_semantic_map`)."""
    from vtslam_cli.stages.query import load_semantic_map

    return evaluate_semantic_map(load_semantic_map(run_dir))


def evaluate_semantic_map(smap: SemanticMap) -> RoomTypeEvaluation:
    """Room-type accuracy of a labelled map, the truth being the room type (of the building's list the labels
    were made with) that each node's ground-truth category is."""
    if not any(smap.graph.category):
        raise InputError(f"{smap.run_dir}: the map's nodes carry no ground-truth room categories to evaluate against")
    return evaluate_room_types([lab.room_type for lab in smap.labels], smap.graph.category,
                               [room.names for room in smap.rooms])
