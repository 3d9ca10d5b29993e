"""Semantic labels of a graph: ``labels.parquet`` and ``label_embeddings.npz`` (+ manifests), and query files.

Both artefacts list the checksum of the graph's ``nodes`` table among their inputs, and the
embeddings list the labels' checksum, so a reader refuses labels left over from another graph.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from vtslam_cli.core.evaluation.semantic_eval import LabelledQuery
from vtslam_cli.core.semantics.presence import NodeObjects
from vtslam_cli.core.semantics.semantic import Vocabulary
from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.artefacts import Manifest, check_lineage, read_arrays, read_table, write_arrays, write_table
from vtslam_cli.io.schemas import LABEL_EMBEDDINGS, LABELS, NODES
from vtslam_cli.io.simulated import GROUNDTRUTH

__all__ = [
    "LabelEmbeddings",
    "NodeLabel",
    "labels_from_table",
    "labels_to_table",
    "read_label_embeddings",
    "read_labels",
    "read_queries",
    "sidecar_visible_objects",
    "write_labels",
]


@dataclasses.dataclass(frozen=True)
class NodeLabel:
    """One row of ``labels.parquet``: the aggregated objects, the room type and sentence, an image to show."""

    objects: NodeObjects
    room_type: str | None
    room_type_score: float  # share of the room type in the node's affinities, in (0, 1] (NaN when none)
    sentence: str
    image: str | None  # the keyframe image that saw most classes (or the first keyframe's)

    @property
    def node(self) -> int:
        return self.objects.node


@dataclasses.dataclass(frozen=True)
class LabelEmbeddings:
    """Sentence embeddings per node and the vocabulary's phrase embeddings and concept presence."""

    node: np.ndarray  # (K,) int64
    sentence: np.ndarray  # (K, E) float32 L2-normalised
    phrase: np.ndarray  # (P, E) float32 L2-normalised
    vocabulary: Vocabulary
    presence: np.ndarray  # (K, C) float32 in [0, 1]
    support: np.ndarray  # (K, C) float32 in [0, 1], presence weighted by keyframe frequency (tie-breaker)


def labels_to_table(labels: Sequence[NodeLabel]) -> pa.Table:
    """Columns: node, objects, counts, best_confidence, keyframes_seen, num_keyframes, room_type,
    room_type_score, sentence, image."""
    return pa.table({
        "node": pa.array([lab.node for lab in labels], pa.int64()),
        "objects": pa.array([list(lab.objects.objects) for lab in labels], pa.list_(pa.string())),
        "counts": pa.array([list(lab.objects.counts) for lab in labels], pa.list_(pa.int64())),
        "best_confidence": pa.array([list(lab.objects.best_confidence) for lab in labels], pa.list_(pa.float64())),
        "keyframes_seen": pa.array([list(lab.objects.keyframes_seen) for lab in labels], pa.list_(pa.int64())),
        "num_keyframes": pa.array([lab.objects.num_keyframes for lab in labels], pa.int64()),
        "best_keyframe": pa.array([lab.objects.best_keyframe for lab in labels], pa.int64()),
        "room_type": pa.array([lab.room_type for lab in labels], pa.string()),
        "room_type_score": pa.array([lab.room_type_score for lab in labels], pa.float64()),
        "sentence": pa.array([lab.sentence for lab in labels], pa.string()),
        "image": pa.array([lab.image for lab in labels], pa.string()),
    })


def labels_from_table(table: pa.Table) -> list[NodeLabel]:
    """Inverse of :func:`labels_to_table`."""
    try:
        rows = table.to_pylist()
        return [
            NodeLabel(
                objects=NodeObjects(
                    node=int(r["node"]),
                    objects=tuple(r["objects"] or ()),
                    counts=tuple(int(c) for c in r["counts"] or ()),
                    best_confidence=tuple(float(c) for c in r["best_confidence"] or ()),
                    keyframes_seen=tuple(int(c) for c in r["keyframes_seen"] or ()),
                    num_keyframes=int(r["num_keyframes"]),
                    best_keyframe=int(r["best_keyframe"]),
                ),
                room_type=r["room_type"],
                room_type_score=float(r["room_type_score"]),
                sentence=str(r["sentence"]),
                image=r["image"],
            )
            for r in rows
        ]
    except (KeyError, TypeError) as exc:
        raise ArtefactError(f"labels table is missing a column or holds nulls: {exc}") from None


def write_labels(
    out_dir: Path,
    labels: Sequence[NodeLabel],
    embeddings: LabelEmbeddings,
    *,
    config: Mapping[str, Any],
    inputs: Mapping[str, str],
    extra: Mapping[str, Any] | None = None,
) -> tuple[Manifest, Manifest]:
    """Write ``labels.parquet`` then ``label_embeddings.npz`` (each atomic, manifest last)."""
    labels_manifest = write_table(
        LABELS.path(out_dir), labels_to_table(labels), artefact=LABELS.name, schema_version=LABELS.schema_version,
        stage="label", config=config, inputs=inputs, extra=extra,
    )
    vocab = embeddings.vocabulary
    arrays = {
        "embeddings": np.asarray(embeddings.sentence, dtype=np.float32),
        "node": np.asarray(embeddings.node, dtype=np.int64),
        "phrase_embeddings": np.asarray(embeddings.phrase, dtype=np.float32),
        "phrases": np.asarray(vocab.phrases, dtype=np.str_),
        "phrase_concept": np.asarray(vocab.phrase_concept, dtype=np.int64),
        "concepts": np.asarray(vocab.keys, dtype=np.str_),
        "presence": np.asarray(embeddings.presence, dtype=np.float32),
        "support": np.asarray(embeddings.support, dtype=np.float32),
    }
    emb_manifest = write_arrays(
        LABEL_EMBEDDINGS.path(out_dir), arrays, artefact=LABEL_EMBEDDINGS.name,
        schema_version=LABEL_EMBEDDINGS.schema_version, stage="label", config=config,
        inputs={**dict(inputs), LABELS.name: labels_manifest.sha256}, extra=extra,
    )
    return labels_manifest, emb_manifest


def read_labels(run_dir: Path, nodes_manifest: Manifest | None = None) -> tuple[list[NodeLabel], Manifest]:
    """Read ``RUN/labels.parquet``; with the graph's nodes manifest, refuse labels of another graph."""
    table, manifest = read_table(LABELS.path(run_dir), LABELS.name, LABELS.schema_version)
    if nodes_manifest is not None:
        check_lineage({LABELS.name: manifest, NODES.name: nodes_manifest})
    return labels_from_table(table), manifest


def read_label_embeddings(run_dir: Path, labels_manifest: Manifest, rooms: Sequence[Any]) -> LabelEmbeddings:
    """Read ``RUN/label_embeddings.npz`` written with the labels of ``labels_manifest``.

    ``rooms`` are the room types of the label config the manifest records (the vocabulary's rooms).
    """
    arrays, manifest = read_arrays(LABEL_EMBEDDINGS.path(run_dir), LABEL_EMBEDDINGS.name,
                                   LABEL_EMBEDDINGS.schema_version)
    check_lineage({LABEL_EMBEDDINGS.name: manifest, LABELS.name: labels_manifest})
    if manifest.inputs.get(LABELS.name) != labels_manifest.sha256:
        raise ArtefactError(f"{LABEL_EMBEDDINGS.path(run_dir)}: made from other labels; rerun vtslam label")
    names = ("embeddings", "node", "phrase_embeddings", "phrases", "phrase_concept", "concepts", "presence", "support")
    missing = [n for n in names if n not in arrays]
    if missing:
        raise ArtefactError(f"{LABEL_EMBEDDINGS.path(run_dir)}: has no array(s) {missing}")
    vocab = Vocabulary(
        keys=tuple(str(k) for k in arrays["concepts"].tolist()),
        phrases=tuple(str(p) for p in arrays["phrases"].tolist()),
        phrase_concept=arrays["phrase_concept"].astype(np.int64),
        rooms=tuple(rooms),
    )
    return LabelEmbeddings(arrays["node"].astype(np.int64), arrays["embeddings"], arrays["phrase_embeddings"],
                           vocab, arrays["presence"], arrays["support"])


def read_queries(path: Path) -> list[LabelledQuery]:
    """Read a query file: ``queries: [{text, lang, expect}]``; ``expect`` a category, a list, or ``none``."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"query file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read query file {path}: {exc}") from None
    except yaml.YAMLError:
        raise InputError(f"query file {path} is not valid YAML") from None
    entries = data.get("queries") if isinstance(data, dict) else None
    if not isinstance(entries, list) or not entries:
        raise InputError(f"query file {path} must hold a non-empty list under 'queries'")
    out = []
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict) or not isinstance(entry.get("text"), str) or "expect" not in entry:
            raise InputError(f"query file {path}: entry {i} needs 'text' (string) and 'expect'")
        expect = entry["expect"]
        if expect is None or (isinstance(expect, str) and expect.lower() == "none"):
            categories: tuple[str, ...] = ()
        elif isinstance(expect, str):
            categories = (expect,)
        elif isinstance(expect, list) and expect and all(isinstance(e, str) for e in expect):
            categories = tuple(expect)
        else:
            raise InputError(f"query file {path}: entry {i} 'expect' must be a category, a list of them, or none")
        out.append(LabelledQuery(entry["text"], str(entry.get("lang", "und")), categories))
    return out


def sidecar_visible_objects(image_paths: Sequence[str | None]) -> list[list[tuple[str, float]] | None]:
    """Visible COCO classes of each image and the share of the image each covers, from its sequence's simulator
    sidecar (None where the image is unknown; area NaN where the sidecar predates ``visible_object_areas``).

    An image ``<sequence>/std_cam/<name>`` is looked up by name in ``<sequence>/groundtruth/frames.parquet``;
    each sidecar is read once.
    """
    cache: dict[Path, dict[str, list[tuple[str, float]]] | None] = {}
    out: list[list[tuple[str, float]] | None] = []
    for raw in image_paths:
        if not raw:
            out.append(None)
            continue
        path = Path(raw)
        sidecar = path.parent.parent / GROUNDTRUTH
        if sidecar not in cache:
            cache[sidecar] = None
            if sidecar.is_file():
                cache[sidecar] = _read_sidecar(sidecar)
        lookup = cache[sidecar]
        out.append(None if lookup is None else lookup.get(path.name))
    return out


def _read_sidecar(sidecar: Path) -> dict[str, list[tuple[str, float]]]:
    try:
        names = pq.read_schema(sidecar).names
        columns = ["image_name", "visible_objects"] + (["visible_object_areas"] if "visible_object_areas" in names
                                                        else [])
        table = pq.read_table(sidecar, columns=columns)
    except (pa.ArrowInvalid, OSError, KeyError) as exc:
        raise InputError(f"{sidecar}: unreadable ground-truth sidecar ({exc})") from None
    objects = table.column("visible_objects").to_pylist()
    areas = (table.column("visible_object_areas").to_pylist() if "visible_object_areas" in columns
             else [None] * len(objects))
    lookup: dict[str, list[tuple[str, float]]] = {}
    for name, frame_objects, frame_areas in zip(table.column("image_name").to_pylist(), objects, areas, strict=True):
        frame_objects = list(frame_objects or [])
        if frame_areas is None or len(frame_areas) != len(frame_objects):
            frame_areas = [math.nan] * len(frame_objects)
        lookup[str(name)] = [(str(o), math.nan if a is None else float(a))
                             for o, a in zip(frame_objects, frame_areas, strict=True)]
    return lookup
