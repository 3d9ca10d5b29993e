"""Room-category training, the pure half: configuration, the split by sequence, and classification metrics.

The thesis split its data by frame, so neighbouring (near-identical) frames landed in both the training
and the test set. Here a whole sequence belongs to exactly one set, and :func:`check_split` refuses any
split in which one recording (by name or by content) appears in two sets.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Mapping, Sequence

import numpy as np

from vtslam_cli.errors import ConfigError, InputError, ShapeError

__all__ = [
    "ClassMetrics",
    "HeadKind",
    "Role",
    "SequenceRef",
    "TrainConfig",
    "check_split",
    "class_index",
    "class_metrics",
    "confusion_matrix",
    "peak_memory_bytes",
]


class HeadKind(str, enum.Enum):
    """Which head sits on the backbone."""

    #: pool → dropout → Linear(→descriptor_dim) → ReLU → Linear(→classes); descriptor = the ReLU layer.
    CNN = "cnn"
    #: The CNN head's latent plus a transposed-convolution decoder that reconstructs the image.
    AUTOENCODER = "autoencoder"


class Role(str, enum.Enum):
    """The set a sequence belongs to."""

    TRAIN = "train"
    VAL = "val"
    TEST = "test"


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Section ``train:`` — thesis Table III defaults (Adam, StepLR 15/0.2, batch 128, 60 epochs), on a frozen
    backbone by default (minutes on a CPU; the thesis fine-tuned it, ``frozen_backbone: false``).

    Attributes:
        backbone: encoder name giving pooled features (``efficientnet-lite0``, ``torchscript:PATH``).
        head: which head to train.
        frozen_backbone: train the head only, on backbone features cached once per sequence.
        input_short_side_px: images are resized so that their short side has this many pixels
            (aspect ratio kept) before the backbone.
        epochs: training epochs.
        batch_size: frames per optimiser step.
        micro_batch_size: frames per forward/backward pass; a step's gradient is accumulated over its
            micro-batches, so memory is bounded by this, whatever ``batch_size`` is.
        lr_head: Adam learning rate of the head.
        lr_backbone: Adam learning rate of the backbone when it is not frozen.
        lr_step_epochs: StepLR period in epochs.
        lr_gamma: StepLR factor.
        dropout: dropout probability before the descriptor layer.
        descriptor_dim: length of the descriptor layer (and of the AutoEncoder latent).
        recon_weight: weight of the reconstruction loss (AutoEncoder head only).
        recon_size: (height, width) in pixels of the reconstructed image; both multiples of 8.
        restore_best: keep the weights of the epoch with the lowest validation loss.
        seed: seed of initialisation, dropout and shuffling.
        workers: threads decoding images.
        feature_cache_dir: folder of the frozen-backbone feature cache, shareable between model
            folders; empty: ``MODEL_DIR/features``.
        val_sequences: names of given dataset folders that form the validation set.
        test_sequences: names of given dataset folders that form the test set.
    """

    backbone: str = "efficientnet-lite0"
    head: HeadKind = HeadKind.CNN
    frozen_backbone: bool = True
    input_short_side_px: int = 224
    epochs: int = 60
    batch_size: int = 128
    micro_batch_size: int = 16
    lr_head: float = 1e-3
    lr_backbone: float = 1e-5
    lr_step_epochs: int = 15
    lr_gamma: float = 0.2
    dropout: float = 0.5
    descriptor_dim: int = 1024
    recon_weight: float = 1.0
    recon_size: tuple[int, int] = (24, 32)
    restore_best: bool = True
    seed: int = 0
    workers: int = 2
    feature_cache_dir: str = ""
    val_sequences: tuple[str, ...] = ()
    test_sequences: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        positive = ("input_short_side_px", "epochs", "batch_size", "micro_batch_size", "lr_step_epochs",
                    "descriptor_dim", "workers")
        for name in positive:
            if getattr(self, name) < 1:
                raise ConfigError(f"train.{name} must be at least 1, got {getattr(self, name)}")
        for name in ("lr_head", "lr_backbone", "lr_gamma"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"train.{name} must be positive, got {getattr(self, name)}")
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"train.dropout must be in [0, 1), got {self.dropout}")
        if self.recon_weight < 0:
            raise ConfigError(f"train.recon_weight must be non-negative, got {self.recon_weight}")
        height, width = self.recon_size
        if height < 8 or width < 8 or height % 8 or width % 8:
            raise ConfigError(
                f"train.recon_size must be two multiples of 8 (height, width), got {list(self.recon_size)}"
            )
        clash = sorted(set(self.val_sequences) & set(self.test_sequences))
        if clash:
            raise ConfigError(f"train.val_sequences and train.test_sequences share {', '.join(clash)}")


@dataclasses.dataclass(frozen=True)
class SequenceRef:
    """One recording given to training: its folder name, a checksum of its content, and its set."""

    name: str
    fingerprint: str
    role: Role


def check_split(sequences: Sequence[SequenceRef]) -> dict[Role, list[SequenceRef]]:
    """Group sequences by set, refusing any leak between sets.

    A leak is one recording in two sets: the same folder name, or the same content under two names.
    A sequence given twice to the same set is also refused (it would be counted twice).

    Returns:
        The sequences of each set, in the order given; every set holds at least one.
    """
    by_name: dict[str, SequenceRef] = {}
    by_content: dict[str, SequenceRef] = {}
    for ref in sequences:
        for index, key in ((by_name, ref.name), (by_content, ref.fingerprint)):
            other = index.get(key)
            if other is None:
                index[key] = ref
                continue
            what = f"sequence {ref.name!r}" if other.name == ref.name else (
                f"sequences {other.name!r} and {ref.name!r} (same content)")
            if other.role == ref.role:
                raise InputError(f"{what} given twice to the {ref.role.value} set")
            raise InputError(
                f"{what} would be in both the {other.role.value} and the {ref.role.value} set; "
                "a split is by sequence, each recording in one set only"
            )
    groups: dict[Role, list[SequenceRef]] = {role: [r for r in sequences if r.role == role] for role in Role}
    empty = [role.value for role in Role if not groups[role]]
    if empty:
        raise InputError(
            f"no {' or '.join(empty)} sequence: give training folders as arguments and at least one "
            "--val and one --test folder (or train.val_sequences / train.test_sequences)"
        )
    return groups


def confusion_matrix(true: np.ndarray, predicted: np.ndarray, n_classes: int) -> np.ndarray:
    """Counts ``m[i, j]`` of frames of true class ``i`` predicted as class ``j``.

    Args:
        true: (N,) int class indices in [0, n_classes).
        predicted: (N,) int class indices in [0, n_classes).
        n_classes: number of classes.

    Returns:
        (n_classes, n_classes) int64.
    """
    true = np.asarray(true)
    predicted = np.asarray(predicted)
    if true.ndim != 1 or true.shape != predicted.shape:
        raise ShapeError(f"true and predicted must be two (N,) arrays, got {true.shape} and {predicted.shape}")
    for name, values in (("true", true), ("predicted", predicted)):
        if values.size and (values.min() < 0 or values.max() >= n_classes):
            raise ShapeError(f"{name} holds class indices outside [0, {n_classes}): {values.min()}..{values.max()}")
    matrix = np.zeros((n_classes, n_classes), dtype=np.int64)
    np.add.at(matrix, (true.astype(np.int64), predicted.astype(np.int64)), 1)
    return matrix


@dataclasses.dataclass(frozen=True)
class ClassMetrics:
    """Accuracy over frames, and per-class recall and precision (NaN for a class without frames)."""

    accuracy: float
    balanced_accuracy: float
    recall: dict[str, float]
    precision: dict[str, float]
    support: dict[str, int]


def class_metrics(matrix: np.ndarray, classes: Sequence[str]) -> ClassMetrics:
    """Metrics of a confusion matrix whose rows are true classes ``classes``."""
    matrix = np.asarray(matrix)
    if matrix.shape != (len(classes), len(classes)):
        raise ShapeError(f"confusion matrix must be ({len(classes)}, {len(classes)}), got {matrix.shape}")
    total = int(matrix.sum())
    diagonal = np.diag(matrix).astype(float)
    rows = matrix.sum(axis=1).astype(float)
    cols = matrix.sum(axis=0).astype(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        recall = np.where(rows > 0, diagonal / rows, np.nan)
        precision = np.where(cols > 0, diagonal / cols, np.nan)
    present = rows > 0
    return ClassMetrics(
        accuracy=float(diagonal.sum() / total) if total else float("nan"),
        balanced_accuracy=float(recall[present].mean()) if present.any() else float("nan"),
        recall=dict(zip(classes, recall.tolist(), strict=True)),
        precision=dict(zip(classes, precision.tolist(), strict=True)),
        support=dict(zip(classes, rows.astype(int).tolist(), strict=True)),
    )


def class_index(labels: Sequence[str], classes: Mapping[str, int]) -> np.ndarray:
    """Class indices of ``labels``; -1 for a label that is not one of ``classes``."""
    return np.array([classes.get(label, -1) for label in labels], dtype=np.int64)


#: Calibration of :func:`peak_memory_bytes`, from ``make bench`` (tests/bench/bench_train_memory.py): 1.56 GB
#: peak frozen, 2.69 GB fine-tuning at micro-batch 16, efficientnet-lite0 at 224x299 px.
_BASE_BYTES = 1.0 * 1024**3  # torch, the backbone, the optimiser state
_TRAIN_BYTES_PER_PIXEL = 1_700  # one frame's activations kept for the backward pass, per input pixel
_INFER_BYTES_PER_PIXEL = 300  # the same in a forward pass without gradients
_FEATURE_BATCH = 32  # images per backbone pass when caching features (stages.train)


def peak_memory_bytes(conf: TrainConfig, input_hw: tuple[int, int], frames: int, feature_dim: int = 1280) -> int:
    """Estimated peak resident memory of training ``frames`` frames of ``input_hw`` pixels with ``conf``.

    Fine-tuning keeps one micro-batch's activations for the backward pass; a frozen backbone runs
    inference batches and keeps the cached features and thumbnails. ``batch_size`` does not enter:
    a step accumulates its micro-batches.
    """
    pixels = input_hw[0] * input_hw[1]
    if conf.frozen_backbone:
        cache = frames * (feature_dim * 4 + 3 * conf.recon_size[0] * conf.recon_size[1])
        return int(_BASE_BYTES + _FEATURE_BATCH * pixels * _INFER_BYTES_PER_PIXEL + cache)
    return int(_BASE_BYTES + conf.micro_batch_size * pixels * _TRAIN_BYTES_PER_PIXEL)
