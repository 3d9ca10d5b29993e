"""Stage ``train``: a room-category head on a backbone, split by sequence; writes a model folder.

``MODEL_DIR`` receives ``model.pt`` (TorchScript: normalised (B, 3, h, w) RGB → (B, descriptor_dim)
unit-norm descriptors) whose manifest holds what a consumer needs (classes, input size,
normalisation, backbone, metrics), ``epochs.parquet``, ``predictions.parquet`` and
``confusion.parquet`` (test sequences), and with a frozen backbone ``features/<sequence>-<key>.npz``
(backbone features and thumbnails, cached once per sequence, backbone and input size; the cache
folder can be shared between model folders with ``train.feature_cache_dir``). The model is written
last, so an interrupted run leaves no model that looks finished.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import torch

from vtslam_cli.core.appearance.training import (
    Role,
    SequenceRef,
    TrainConfig,
    check_split,
    class_index,
    class_metrics,
    confusion_matrix,
    peak_memory_bytes,
)
from vtslam_cli.core.frames import Frames
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.core.result import Result, Section, stage_title
from vtslam_cli.errors import InputError
from vtslam_cli.io.artefacts import (
    atomic_path,
    is_fresh,
    json_sha256,
    locks_output,
    read_arrays,
    read_manifest,
    write_arrays,
    write_manifest,
    write_table,
)
from vtslam_cli.io.datasets import dataset_fingerprint, read_dataset
from vtslam_cli.io.resources import check_memory
from vtslam_cli.io.schemas import TRAIN_CONFUSION, TRAIN_EPOCHS, TRAIN_FEATURES, TRAIN_PREDICTIONS, TRAINED_MODEL
from vtslam_cli.models.heads import CnnHead, build_head
from vtslam_cli.models.training import (
    Backbone,
    FeatureData,
    FitResult,
    ImageData,
    TrainingData,
    backbone_identity,
    export_descriptor_net,
    extract_features,
    fit,
    input_size_for,
    load_backbone,
    predict,
    read_image,
)

__all__ = ["TrainOutputs", "TrainSummary", "feature_cache_path", "run"]


@dataclasses.dataclass(frozen=True)
class TrainSummary:
    """What the run learnt and how well it does on the held-out sequences."""

    classes: list[str]
    head: str
    backbone: str
    frozen_backbone: bool
    input_size: list[int]
    dim: int
    sequences: dict[str, list[str]]  # role → sequence names
    frames: dict[str, int]  # role → labelled frames used
    excluded_frames: dict[str, int]  # role → frames without images, labels, or of a class not trained
    epochs: int
    kept_epoch: int
    train_accuracy: float  # of the kept epoch's training pass (dropout on)
    val_accuracy: float
    test_accuracy: float
    test_balanced_accuracy: float
    test_recall: dict[str, float]
    test_support: dict[str, int]
    test_accuracy_by_sequence: dict[str, float]
    train_seconds: float


@dataclasses.dataclass(frozen=True)
class TrainOutputs:
    """The model folder's artefacts, the summary, and whether an up-to-date result was reused."""

    model_dir: Path
    model_path: Path
    epochs_path: Path
    predictions_path: Path
    confusion_path: Path
    summary: TrainSummary
    skipped: bool

    def as_result(self, figures: Sequence[Path]) -> Result:
        """``vtslam train``'s report, ``figures`` being the figures drawn of it: accuracy per set (and per test
        sequence), recall per category, and the encoder name that embeds with the model."""
        summary = self.summary
        accuracy = {role: f"{value:.3f}" for role, value in
                    (("train", summary.train_accuracy), ("val", summary.val_accuracy),
                     ("test", summary.test_accuracy))}
        sets = [(role, ", ".join(summary.sequences[role]), str(summary.frames[role]),
                 str(summary.excluded_frames[role]), accuracy[role]) for role in ("train", "val", "test")]
        if len(summary.test_accuracy_by_sequence) > 1:
            sets += [("", f"  {name}", "", "", f"{value:.3f}")
                     for name, value in summary.test_accuracy_by_sequence.items()]
        recall = tuple((name, str(summary.test_support[name]),
                        "—" if math.isnan(summary.test_recall[name]) else f"{summary.test_recall[name]:.3f}")
                       for name in summary.classes)
        payload = {**dataclasses.asdict(summary), "model": str(self.model_path),
                   "encoder": f"trained:{self.model_dir}", "figures": [str(p) for p in figures],
                   "skipped": self.skipped}
        return Result(
            payload,
            (Section(stage_title(f"{summary.head} head on {summary.backbone} → {self.model_path}", self.skipped),
                     ("set", "sequences", "frames", "excluded", "accuracy"), tuple(sets),
                     right=("frames", "excluded", "accuracy")),
             Section("test recall per category", ("category", "frames", "recall"), recall, right=("frames", "recall"),
                     notes=(f"balanced accuracy {summary.test_balanced_accuracy:.3f}; "
                            f"weights of epoch {summary.kept_epoch} of {summary.epochs}",))),
            lines=(f"descriptor: {summary.dim}-d, input {summary.input_size[0]}×{summary.input_size[1]}; "
                   f"use --encoder trained:{self.model_dir}; figures: {', '.join(str(p) for p in figures)}",),
        )


def feature_cache_path(cache_dir: Path, sequence: str, config: dict[str, Any]) -> Path:
    """``CACHE/<sequence>-<key>.npz``: ``key`` hashes what the features depend on (backbone, sizes).

    Characters of the sequence name other than letters, digits, ``-`` and ``_`` become ``_``.
    """
    key = json_sha256(config)[:12]
    return Path(cache_dir) / f"{re.sub(r'[^A-Za-z0-9_-]', '_', sequence)}-{key}.npz"


def _assign(conf: TrainConfig, train: Sequence[Path], val: Sequence[Path], test: Sequence[Path]) -> list[SequenceRef]:
    """Every given folder with its set: from the option that named it, or from the config's name lists."""
    by_config = {name: Role.VAL for name in conf.val_sequences} | {name: Role.TEST for name in conf.test_sequences}
    refs: list[SequenceRef] = []
    seen_names: set[str] = set()
    for role, folders in ((Role.TRAIN, train), (Role.VAL, val), (Role.TEST, test)):
        for folder in folders:
            folder = Path(folder)
            if not folder.is_dir():
                read_dataset(folder)  # raises the reader's one-line error
            name = folder.resolve().name
            configured = by_config.get(name)
            if configured is not None and role is not Role.TRAIN and configured is not role:
                raise InputError(f"sequence {name!r} is given as --{role.value} but the config puts it in "
                                 f"the {configured.value} set")
            seen_names.add(name)
            refs.append(SequenceRef(name, dataset_fingerprint(folder), configured or role))
    unknown = sorted(set(by_config) - seen_names)
    if unknown:
        raise InputError(f"train.val_sequences / train.test_sequences name {', '.join(unknown)}, which is not "
                         "among the given dataset folders")
    return refs


def _labelled(frames: Frames, classes: Mapping[str, int]) -> tuple[np.ndarray, int]:
    """Indices of the frames that have an image and a category of ``classes``; how many have not."""
    keep = [
        i for i, (path, category) in enumerate(zip(frames.image_path, frames.category, strict=True))
        if path is not None and category in classes
    ]
    return np.asarray(keep, dtype=np.int64), len(frames) - len(keep)


def _config_record(conf: TrainConfig, refs: Sequence[SequenceRef]) -> dict[str, Any]:
    record = dataclasses.asdict(conf)
    for key in ("workers", "feature_cache_dir"):  # change how, not what, the model learns
        record.pop(key)
    record["head"] = conf.head.value
    record["split"] = {ref.name: ref.role.value for ref in refs}
    return record


def _cached_features(
    backbone: Backbone,
    ref: SequenceRef,
    frames: Frames,
    input_size: tuple[int, int],
    conf: TrainConfig,
    cache_dir: Path,
    progress: ProgressFn,
) -> tuple[np.ndarray, np.ndarray]:
    """Backbone features and thumbnails of every frame of one sequence, read from or written to the cache."""
    config = {"backbone": backbone.identity, "input_size": list(input_size), "recon_size": list(conf.recon_size)}
    path = feature_cache_path(cache_dir, ref.name, config)
    inputs = {"dataset": ref.fingerprint}
    if is_fresh(path, config, inputs, TRAIN_FEATURES.schema_version):
        arrays, _ = read_arrays(path, TRAIN_FEATURES.name, TRAIN_FEATURES.schema_version)
        if len(arrays["features"]) == len(frames):
            return arrays["features"], arrays["thumbnails"]
    paths = [str(p) for p in frames.image_path]
    features, thumbs = extract_features(
        backbone, paths, input_size, conf.recon_size, batch_size=32, workers=conf.workers,
        progress=lambda done, total, note="": progress(done, total, f"{ref.name}: backbone features"),
    )
    write_arrays(
        path, {"features": features, "thumbnails": thumbs, "frame": np.arange(len(frames), dtype=np.int64)},
        artefact=TRAIN_FEATURES.name, schema_version=TRAIN_FEATURES.schema_version, stage="train",
        config=config, inputs=inputs, extra={"sequence": ref.name, "dim": backbone.dim},
    )
    return features, thumbs


def _summary_from_manifest(extra: dict[str, Any]) -> TrainSummary | None:
    """The summary a finished run recorded; None when the manifest predates a field of it."""
    try:
        return TrainSummary(**extra["summary"])
    except (KeyError, TypeError):
        return None


def _outputs(model_dir: Path, summary: TrainSummary, skipped: bool) -> TrainOutputs:
    return TrainOutputs(
        model_dir=model_dir,
        model_path=TRAINED_MODEL.path(model_dir),
        epochs_path=TRAIN_EPOCHS.path(model_dir),
        predictions_path=TRAIN_PREDICTIONS.path(model_dir),
        confusion_path=TRAIN_CONFUSION.path(model_dir),
        summary=summary,
        skipped=skipped,
    )


@dataclasses.dataclass(frozen=True)
class _Sequences:
    """The run's sequences, read, by set, and which of their frames enter it."""

    groups: dict[Role, list[SequenceRef]]
    frames: dict[str, Frames]  # sequence name → its frames
    classes: list[str]  # the training sequences' categories, sorted: the classifier's classes
    selected: dict[str, np.ndarray]  # sequence name → (M,) int64 frames with an image and a trained class
    excluded: dict[str, int]  # role → frames left out

    def labels(self, role: Role) -> np.ndarray:
        """(M,) int64 class index of every selected frame of the set, sequences in order."""
        ids = {name: i for i, name in enumerate(self.classes)}
        return np.concatenate([
            class_index([str(self.frames[r.name].category[i]) for i in self.selected[r.name]], ids)
            for r in self.groups[role]
        ])


def _read_sequences(refs: Sequence[SequenceRef], groups: dict[Role, list[SequenceRef]], folders: Mapping[str, Path]
                    ) -> _Sequences:
    """Read every sequence; refuse one without images and training sets with fewer than two categories."""
    frames = {ref.name: read_dataset(folders[ref.name]) for ref in refs}
    for ref in refs:
        if not frames[ref.name].has_images:
            raise InputError(f"{folders[ref.name]}: sequence {ref.name!r} has no images (std_cam/) to train on")
    classes = sorted({c for ref in groups[Role.TRAIN] for c in frames[ref.name].category if c is not None})
    if len(classes) < 2:
        raise InputError(f"training sequences hold {len(classes)} room categor(ies) "
                         f"({', '.join(classes) or 'no labels'}); a classifier needs at least two")
    ids = {name: i for i, name in enumerate(classes)}
    selected: dict[str, np.ndarray] = {}
    excluded: dict[str, int] = {role.value: 0 for role in Role}
    for ref in refs:
        selected[ref.name], dropped = _labelled(frames[ref.name], ids)
        excluded[ref.role.value] += dropped
    return _Sequences(groups, frames, classes, selected, excluded)


def _role_data(role: Role, seqs: _Sequences, conf: TrainConfig, backbone: Backbone, input_size: tuple[int, int],
               cache_dir: Path, progress: ProgressFn) -> TrainingData:
    """One set's frames: image paths when the backbone learns too, else its cached backbone features."""
    members = seqs.groups[role]
    labels = seqs.labels(role)
    if not conf.frozen_backbone:
        paths = [str(seqs.frames[r.name].image_path[i]) for r in members for i in seqs.selected[r.name]]
        return ImageData(paths, labels, input_size, conf.recon_size, conf.workers)
    features, thumbs = [], []
    for r in members:
        seq_features, seq_thumbs = _cached_features(backbone, r, seqs.frames[r.name], input_size, conf, cache_dir,
                                                    progress)
        features.append(seq_features[seqs.selected[r.name]])
        thumbs.append(seq_thumbs[seqs.selected[r.name]])
    return FeatureData(np.concatenate(features), np.concatenate(thumbs), labels)


def _accuracy_by_sequence(seqs: _Sequences, predicted: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Test accuracy of each test sequence that has selected frames."""
    members = seqs.groups[Role.TEST]
    sequence = np.concatenate([np.full(len(seqs.selected[r.name]), k) for k, r in enumerate(members)])
    return {r.name: float(np.mean(predicted[sequence == k] == truth[sequence == k]))
            for k, r in enumerate(members) if np.any(sequence == k)}


def _write_tables(out_dir: Path, common: dict[str, Any], conf: TrainConfig, result: FitResult, seqs: _Sequences,
                  probabilities: np.ndarray, predicted: np.ndarray, truth: np.ndarray, matrix: np.ndarray) -> None:
    """``epochs.parquet`` (the learning curve), ``predictions.parquet`` and ``confusion.parquet`` (the test)."""
    classes = seqs.classes
    history = {field.name: [getattr(r, field.name) for r in result.history]
               for field in dataclasses.fields(result.history[0])}
    history["kept"] = [r.epoch == result.kept_epoch for r in result.history]
    write_table(TRAIN_EPOCHS.path(out_dir), pa.table(history), artefact=TRAIN_EPOCHS.name,
                schema_version=TRAIN_EPOCHS.schema_version, extra={"head": conf.head.value}, **common)
    test_rows = [(r.name, int(i)) for r in seqs.groups[Role.TEST] for i in seqs.selected[r.name]]
    write_table(
        TRAIN_PREDICTIONS.path(out_dir),
        pa.table({
            "sequence": pa.array([s for s, _ in test_rows], pa.string()),
            "frame": pa.array([i for _, i in test_rows], pa.int64()),
            "image_name": pa.array([seqs.frames[s].image_name[i] for s, i in test_rows], pa.string()),
            "category": pa.array([classes[k] for k in truth], pa.string()),
            "predicted": pa.array([classes[k] for k in predicted], pa.string()),
            "confidence": pa.array(probabilities.max(axis=1).astype(np.float64)),
            "correct": pa.array(truth == predicted),
        }),
        artefact=TRAIN_PREDICTIONS.name, schema_version=TRAIN_PREDICTIONS.schema_version, **common,
    )
    rows, cols = np.meshgrid(np.arange(len(classes)), np.arange(len(classes)), indexing="ij")
    write_table(
        TRAIN_CONFUSION.path(out_dir),
        pa.table({
            "true": pa.array([classes[k] for k in rows.ravel()], pa.string()),
            "predicted": pa.array([classes[k] for k in cols.ravel()], pa.string()),
            "count": pa.array(matrix.ravel().astype(np.int64)),
        }),
        artefact=TRAIN_CONFUSION.name, schema_version=TRAIN_CONFUSION.schema_version,
        extra={"classes": classes}, **common,
    )


def _write_model(model_path: Path, common: dict[str, Any], conf: TrainConfig, backbone: Backbone, head: CnnHead,
                 input_size: tuple[int, int], summary: TrainSummary) -> None:
    """The TorchScript descriptor net and the manifest a consumer reads (classes, sizes, normalisation, metrics)."""
    with atomic_path(model_path) as tmp:
        export_descriptor_net(backbone.module, head, input_size, lambda module: torch.jit.save(module, os.fspath(tmp)))
    write_manifest(
        model_path, artefact=TRAINED_MODEL.name, schema_version=TRAINED_MODEL.schema_version, **common,
        extra={
            "encoder": "trained",
            "backbone": conf.backbone,
            "backbone_identity": backbone.identity,
            "head": conf.head.value,
            "input_size": list(input_size),
            "mean": list(backbone.mean),
            "std": list(backbone.std),
            "dim": conf.descriptor_dim,
            "classes": summary.classes,
            "metrics": {
                "val_accuracy": summary.val_accuracy,
                "test_accuracy": summary.test_accuracy,
                "test_balanced_accuracy": summary.test_balanced_accuracy,
                "kept_epoch": summary.kept_epoch,
            },
            "summary": dataclasses.asdict(summary),
        },
    )


def _check_memory(conf: TrainConfig, seqs: _Sequences, input_size: tuple[int, int]) -> None:
    """Refuse in one line, before the backbone loads, a training the machine's free memory cannot hold."""
    frames = sum(len(seqs.frames[ref.name].image_path) for group in seqs.groups.values() for ref in group)
    mode = "frozen backbone" if conf.frozen_backbone else f"fine-tuning, micro-batches of {conf.micro_batch_size}"
    check_memory(peak_memory_bytes(conf, input_size, frames),
                 f"vtslam train ({mode}, {input_size[1]}x{input_size[0]} px)",
                 "lower train.micro_batch_size or train.input_short_side_px")


@locks_output("out_dir")
def run(
    conf: TrainConfig,
    train: Sequence[Path],
    out_dir: Path,
    *,
    val: Sequence[Path] = (),
    test: Sequence[Path] = (),
    overwrite: bool = False,
    progress: ProgressFn | None = None,
) -> TrainOutputs:
    """Train ``conf.head`` on ``conf.backbone`` to classify room category; write the model folder.

    Args:
        conf: the ``train:`` section.
        train: dataset folders (COLD layout with room labels) to train on; a folder named in
            ``conf.val_sequences`` / ``conf.test_sequences`` goes to that set instead.
        out_dir: the model folder.
        val: dataset folders for validation (learning curve, choice of the kept epoch).
        test: dataset folders for the test (accuracy and confusion matrix).
        overwrite: retrain even when the model folder is up to date.
        progress: called per batch of backbone features and per epoch.

    Raises:
        InputError: a sequence in two sets, a set without sequences, no labelled frames, fewer than
            two classes, an unreadable image.
    """
    progress = progress or no_progress
    out_dir = Path(out_dir)
    refs = _assign(conf, train, val, test)
    groups = check_split(refs)
    folders = {ref.name: Path(p) for ref, p in zip(refs, [*train, *val, *test], strict=True)}
    config = _config_record(conf, refs)
    inputs = {f"dataset:{ref.name}": ref.fingerprint for ref in refs} | {"backbone": backbone_identity(conf.backbone)}
    model_path = TRAINED_MODEL.path(out_dir)
    artefacts = (TRAINED_MODEL, TRAIN_EPOCHS, TRAIN_PREDICTIONS, TRAIN_CONFUSION)
    if not overwrite and all(is_fresh(spec.path(out_dir), config, inputs, spec.schema_version) for spec in artefacts):
        recorded = _summary_from_manifest(read_manifest(model_path).extra)
        if recorded is not None:
            return _outputs(out_dir, recorded, skipped=True)

    started = time.perf_counter()
    seqs = _read_sequences(refs, groups, folders)
    cache_dir = Path(conf.feature_cache_dir) if conf.feature_cache_dir else out_dir / "features"
    first = read_image(str(seqs.frames[seqs.groups[Role.TRAIN][0].name].image_path[0]))
    input_size = input_size_for(first.shape[:2], conf.input_short_side_px)
    _check_memory(conf, seqs, input_size)
    backbone = load_backbone(conf.backbone, input_size)
    for parameter in backbone.module.parameters():
        parameter.requires_grad_(not conf.frozen_backbone)
    data = {role: _role_data(role, seqs, conf, backbone, input_size, cache_dir, progress) for role in Role}
    if len(data[Role.TEST]) == 0:
        raise InputError("the test sequences hold no labelled frame of a class the training sequences hold")

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(conf.seed)
        head = build_head(conf.head, backbone.dim, len(seqs.classes), descriptor_dim=conf.descriptor_dim,
                          dropout=conf.dropout, recon_size=conf.recon_size)
        trained_backbone = None if conf.frozen_backbone else backbone.module
        result = fit(head, data[Role.TRAIN], data[Role.VAL], conf, backbone=trained_backbone, progress=progress)
    probabilities = predict(head, data[Role.TEST], backbone=trained_backbone, batch_size=conf.micro_batch_size)
    predicted = probabilities.argmax(axis=1)
    truth = data[Role.TEST].labels
    matrix = confusion_matrix(truth, predicted, len(seqs.classes))
    metrics = class_metrics(matrix, seqs.classes)
    kept = result.history[result.kept_epoch - 1]
    summary = TrainSummary(
        classes=seqs.classes,
        head=conf.head.value,
        backbone=conf.backbone,
        frozen_backbone=conf.frozen_backbone,
        input_size=list(input_size),
        dim=conf.descriptor_dim,
        sequences={role.value: [r.name for r in seqs.groups[role]] for role in Role},
        frames={role.value: len(data[role]) for role in Role},
        excluded_frames=seqs.excluded,
        epochs=conf.epochs,
        kept_epoch=result.kept_epoch,
        train_accuracy=kept.train_accuracy,
        val_accuracy=kept.val_accuracy,
        test_accuracy=metrics.accuracy,
        test_balanced_accuracy=metrics.balanced_accuracy,
        test_recall=metrics.recall,
        test_support=metrics.support,
        test_accuracy_by_sequence=_accuracy_by_sequence(seqs, predicted, truth),
        train_seconds=time.perf_counter() - started,
    )
    common = {"stage": "train", "config": config, "inputs": inputs}
    _write_tables(out_dir, common, conf, result, seqs, probabilities, predicted, truth, matrix)
    _write_model(model_path, common, conf, backbone, head, input_size, summary)
    return _outputs(out_dir, summary, skipped=False)
