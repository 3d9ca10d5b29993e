"""Training a head on a backbone: image preprocessing, feature caching, the epoch loop, TorchScript export.

Preprocessing (the same at training and in ``model.pt``'s consumers, written into its manifest):
the BGR image is resized to ``input_size`` = (h, w) pixels (area interpolation when shrinking,
bilinear when enlarging), converted to RGB, scaled to [0, 1] and normalised per channel with
``mean`` and ``std`` (ImageNet's). ``input_size`` keeps the aspect ratio of the training images:
their short side becomes ``input_short_side_px``.
"""

from __future__ import annotations

import concurrent.futures
import copy
import dataclasses
import functools
import hashlib
import math
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Protocol, TypeVar

import cv2
import numpy as np
import torch
from torch import nn

from vtslam_cli.core.appearance.training import TrainConfig
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.errors import InputError, ModelUnavailableError, ShapeError
from vtslam_cli.models.heads import CnnHead, DescriptorNet, head_loss

__all__ = [
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "Backbone",
    "EpochRecord",
    "FeatureData",
    "FitResult",
    "ImageData",
    "TrainingData",
    "backbone_identity",
    "export_descriptor_net",
    "extract_features",
    "fit",
    "input_size_for",
    "load_backbone",
    "predict",
    "preprocess",
    "read_image",
    "thumbnail",
]

T = TypeVar("T")

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


# --- images -----------------------------------------------------------------------------------------


def read_image(path: str | Path) -> np.ndarray:
    """(H, W, 3) uint8 BGR; an unreadable file raises an :class:`InputError` naming it."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError(f"{path}: not a readable image")
    return image


def input_size_for(image_hw: tuple[int, int], short_side_px: int) -> tuple[int, int]:
    """(h, w) with the aspect ratio of ``image_hw`` and a short side of ``short_side_px`` pixels."""
    height, width = image_hw
    if height < 1 or width < 1:
        raise ShapeError(f"image size must be positive, got {image_hw}")
    scale = short_side_px / min(height, width)
    return max(1, round(height * scale)), max(1, round(width * scale))


def _resize(image: np.ndarray, size_hw: tuple[int, int]) -> np.ndarray:
    height, width = size_hw
    shrinking = height * width < image.shape[0] * image.shape[1]
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR)


def preprocess(
    image_bgr: np.ndarray,
    input_size: tuple[int, int],
    mean: Sequence[float] = IMAGENET_MEAN,
    std: Sequence[float] = IMAGENET_STD,
) -> np.ndarray:
    """(H, W, 3) uint8 BGR → (3, h, w) float32 RGB, normalised: the input of backbone and ``model.pt``."""
    if image_bgr.ndim != 3 or image_bgr.shape[2] != 3:
        raise ShapeError(f"expected an (H, W, 3) BGR image, got shape {image_bgr.shape}")
    rgb = cv2.cvtColor(_resize(image_bgr, input_size), cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0
    rgb = (rgb - np.asarray(mean, np.float32)) / np.asarray(std, np.float32)
    return np.ascontiguousarray(rgb.transpose(2, 0, 1))


def thumbnail(image_bgr: np.ndarray, size_hw: tuple[int, int]) -> np.ndarray:
    """(H, W, 3) uint8 BGR → (3, h, w) uint8 RGB: the AutoEncoder's reconstruction target."""
    small = cv2.resize(image_bgr, (size_hw[1], size_hw[0]), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(cv2.cvtColor(small, cv2.COLOR_BGR2RGB).transpose(2, 0, 1))


def _load_one(path: str, input_size: tuple[int, int], recon_size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    image = read_image(path)
    return preprocess(image, input_size), thumbnail(image, recon_size)


def _load_batch(
    pool: concurrent.futures.Executor, paths: Sequence[str], input_size: tuple[int, int], recon_size: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    loaded = list(pool.map(lambda p: _load_one(p, input_size, recon_size), paths))
    return np.stack([a for a, _ in loaded]), np.stack([t for _, t in loaded])


# --- backbones --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Backbone:
    """A pooled-feature network: (B, 3, h, w) normalised RGB → (B, dim) float32."""

    name: str
    identity: str
    module: nn.Module
    dim: int
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD


def _feature_dim(module: nn.Module, input_size: tuple[int, int]) -> int:
    module.eval()
    with torch.no_grad():
        out = module(torch.zeros(1, 3, *input_size))
    if out.dim() != 2:
        raise ModelUnavailableError(f"backbone must return (B, D) pooled features, returned shape {tuple(out.shape)}")
    return int(out.shape[1])


def _torchscript_path(name: str) -> Path:
    path = Path(name.split(":", 1)[1]).expanduser()
    if not path.is_file():
        raise InputError(f"backbone {name!r}: no TorchScript file at {path}")
    return path


def _registry() -> tuple[Callable[[str], object], Callable[[str], nn.Module]]:
    try:
        from vtslam_cli.models.encoders import load_encoder, torch_backbone
    except ImportError:
        raise ModelUnavailableError(
            "backbones other than torchscript:PATH need the encoder registry vtslam_cli.models.encoders, "
            "which is not installed"
        ) from None
    return load_encoder, torch_backbone


def backbone_identity(name: str) -> str:
    """Name and weights checksum of backbone ``name``: what a cache or a model folder was made from."""
    if name.startswith("torchscript:"):
        return f"torchscript:{hashlib.sha256(_torchscript_path(name).read_bytes()).hexdigest()[:16]}"
    load_encoder, _ = _registry()
    return str(load_encoder(name).identity)  # type: ignore[attr-defined]


def load_backbone(name: str, input_size: tuple[int, int]) -> Backbone:
    """The backbone called ``name``: ``torchscript:PATH`` or a registry name (``efficientnet-lite0``).

    Args:
        name: the backbone's name.
        input_size: (h, w) of the batches it will see, to measure its feature length.
    """
    if name.startswith("torchscript:"):
        path = _torchscript_path(name)
        try:
            module = torch.jit.load(str(path), map_location="cpu")
        except (RuntimeError, ValueError) as exc:
            raise InputError(f"backbone {name!r}: not a TorchScript module ({str(exc).splitlines()[0]})") from None
    else:
        _, torch_backbone = _registry()
        module = torch_backbone(name)
    return Backbone(name=name, identity=backbone_identity(name), module=module,
                    dim=_feature_dim(module, input_size))


# --- data -------------------------------------------------------------------------------------------


class TrainingData(Protocol):
    """Labelled frames a head trains on: inputs (backbone features or images) and thumbnails."""

    labels: np.ndarray  # (N,) int64 class indices

    def __len__(self) -> int: ...

    def batch(self, indices: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """(inputs (B, …) float32, thumbnails (B, 3, h, w) float32 in [0, 1]) of frames ``indices``."""
        ...


@dataclasses.dataclass(frozen=True)
class FeatureData:
    """Cached backbone features: training the head alone (frozen backbone)."""

    features: np.ndarray  # (N, D) float32
    thumbnails: np.ndarray  # (N, 3, h, w) uint8 RGB
    labels: np.ndarray  # (N,) int64

    def __post_init__(self) -> None:
        n = len(self.labels)
        if self.features.ndim != 2 or len(self.features) != n or len(self.thumbnails) != n:
            raise ShapeError(f"features {self.features.shape}, thumbnails {self.thumbnails.shape} and "
                             f"labels {self.labels.shape} must share their first dimension")

    def __len__(self) -> int:
        return len(self.labels)

    def batch(self, indices: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        thumbs = torch.from_numpy(self.thumbnails[indices].astype(np.float32) / 255.0)
        return torch.from_numpy(self.features[indices]), thumbs


@dataclasses.dataclass(frozen=True)
class ImageData:
    """Image files decoded per batch in worker threads: training backbone and head together."""

    paths: Sequence[str]
    labels: np.ndarray  # (N,) int64
    input_size: tuple[int, int]
    recon_size: tuple[int, int]
    workers: int = 2

    def __len__(self) -> int:
        return len(self.labels)

    def batch(self, indices: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        with concurrent.futures.ThreadPoolExecutor(self.workers) as pool:
            images, thumbs = _load_batch(pool, [self.paths[i] for i in indices], self.input_size, self.recon_size)
        return torch.from_numpy(images), torch.from_numpy(thumbs.astype(np.float32) / 255.0)


def _prefetched(jobs: Sequence[Callable[[], T]]) -> Iterator[T]:
    """Results of ``jobs`` in order; the next job runs in a thread while the caller uses this result."""
    with concurrent.futures.ThreadPoolExecutor(1) as prefetch:
        pending = [prefetch.submit(jobs[0])] if jobs else []
        for k in range(len(jobs)):
            result = pending.pop().result()
            if k + 1 < len(jobs):
                pending.append(prefetch.submit(jobs[k + 1]))
            yield result


def _batches(
    data: TrainingData, order: np.ndarray, batch_size: int
) -> Iterator[tuple[np.ndarray, torch.Tensor, torch.Tensor]]:
    """Batches ``(indices, inputs, thumbnails)`` of ``data`` in ``order``, the next loading meanwhile."""
    return _chunk_batches(data, [order[i : i + batch_size] for i in range(0, len(order), batch_size)])


def _chunk_batches(
    data: TrainingData, chunks: Sequence[np.ndarray]
) -> Iterator[tuple[np.ndarray, torch.Tensor, torch.Tensor]]:
    """``(indices, inputs, thumbnails)`` of each chunk of frame indices, the next loading meanwhile."""
    jobs = [functools.partial(data.batch, chunk) for chunk in chunks]
    for chunk, (inputs, thumbs) in zip(chunks, _prefetched(jobs), strict=True):
        yield chunk, inputs, thumbs


def extract_features(
    backbone: Backbone,
    paths: Sequence[str],
    input_size: tuple[int, int],
    recon_size: tuple[int, int],
    *,
    batch_size: int = 32,
    workers: int = 2,
    progress: ProgressFn = no_progress,
) -> tuple[np.ndarray, np.ndarray]:
    """Backbone features and thumbnails of every image, decoded in threads while the backbone runs.

    Returns:
        (features (N, dim) float32, thumbnails (N, 3, h, w) uint8 RGB).
    """
    module = backbone.module.eval()
    features = np.empty((len(paths), backbone.dim), np.float32)
    thumbs = np.empty((len(paths), 3, *recon_size), np.uint8)
    starts = list(range(0, len(paths), batch_size))
    with concurrent.futures.ThreadPoolExecutor(max(1, workers)) as pool:
        jobs = [functools.partial(_load_batch, pool, paths[s : s + batch_size], input_size, recon_size)
                for s in starts]
        for start, (images, small) in zip(starts, _prefetched(jobs), strict=True):
            with torch.no_grad():
                out = module(torch.from_numpy(images))
            features[start : start + len(images)] = out.numpy()
            thumbs[start : start + len(images)] = small
            progress(start + len(images), len(paths), "backbone features")
    return features, thumbs


# --- training ---------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class EpochRecord:
    """One epoch's losses (mean per frame) and accuracies, training and validation."""

    epoch: int
    lr_head: float
    train_loss: float
    train_cross_entropy: float
    train_reconstruction: float
    train_accuracy: float
    val_loss: float
    val_cross_entropy: float
    val_reconstruction: float
    val_accuracy: float
    seconds: float


@dataclasses.dataclass(frozen=True)
class FitResult:
    """The history of a training run and the epoch whose weights the head (and backbone) now hold."""

    history: list[EpochRecord]
    kept_epoch: int


@dataclasses.dataclass
class _Totals:
    loss: float = 0.0
    cross_entropy: float = 0.0
    reconstruction: float = 0.0
    correct: int = 0
    frames: int = 0

    def add(self, loss: float, cross_entropy: float, reconstruction: float, correct: int, frames: int) -> None:
        self.loss += loss * frames
        self.cross_entropy += cross_entropy * frames
        self.reconstruction += reconstruction * frames
        self.correct += correct
        self.frames += frames

    def means(self) -> tuple[float, float, float, float]:
        n = max(self.frames, 1)
        return self.loss / n, self.cross_entropy / n, self.reconstruction / n, self.correct / n


def micro_batches(order: np.ndarray, batch_size: int, micro_batch_size: int) -> list[tuple[np.ndarray, float, bool]]:
    """Split ``order`` into optimiser steps of ``batch_size`` frames and those into micro-batches.

    Returns ``(frames, share of its step, last of its step)`` per micro-batch: memory is bounded by
    the micro-batch, whatever the batch, as a step's gradient is accumulated over its micro-batches.
    """
    micro = max(1, min(micro_batch_size, batch_size))
    out: list[tuple[np.ndarray, float, bool]] = []
    for start in range(0, len(order), batch_size):
        step = order[start : start + batch_size]
        pieces = [step[i : i + micro] for i in range(0, len(step), micro)]
        out.extend((piece, len(piece) / len(step), k == len(pieces) - 1) for k, piece in enumerate(pieces))
    return out


def _run_epoch(
    head: CnnHead,
    backbone: nn.Module | None,
    data: TrainingData,
    order: np.ndarray,
    conf: TrainConfig,
    optimiser: torch.optim.Optimizer | None,
    on_frames: Callable[[int], None] = lambda frames: None,
) -> tuple[float, float, float, float]:
    """One pass over ``data`` in ``order``; trains when an optimiser is given, else evaluates.

    Each optimiser step sees ``conf.batch_size`` frames, fed ``conf.micro_batch_size`` at a time with
    their gradients accumulated (each micro-batch's mean loss weighted by its share of the step).
    ``on_frames`` is told how many frames each micro-batch held.
    """
    training = optimiser is not None
    head.train(training)
    if backbone is not None:
        backbone.train(training)
    totals = _Totals()
    pieces = micro_batches(order, conf.batch_size, conf.micro_batch_size)
    first = True
    with torch.set_grad_enabled(training):
        for (chunk, inputs, thumbs), (_, share, last) in zip(_chunk_batches(data, [c for c, _, _ in pieces]),
                                                             pieces, strict=True):
            features = backbone(inputs) if backbone is not None else inputs
            labels = torch.from_numpy(data.labels[chunk])
            loss = head_loss(head, features, labels, thumbs, conf.recon_weight)
            if optimiser is not None:
                if first:
                    optimiser.zero_grad(set_to_none=True)
                (loss.total * share if share != 1.0 else loss.total).backward()
                first = last
                if last:
                    optimiser.step()
            totals.add(float(loss.total.detach()), loss.cross_entropy, loss.reconstruction, loss.correct, len(chunk))
            on_frames(len(chunk))
    return totals.means()


def fit(
    head: CnnHead,
    train: TrainingData,
    val: TrainingData,
    conf: TrainConfig,
    *,
    backbone: nn.Module | None = None,
    progress: ProgressFn = no_progress,
) -> FitResult:
    """Train ``head`` (and ``backbone`` when given: fine-tuning) with Adam and StepLR, in place.

    Args:
        head: the head to train.
        train: training frames; backbone features when ``backbone`` is None, else images.
        val: validation frames of the same kind, evaluated after every epoch.
        conf: learning rates, schedule, epochs, batch size, seed, reconstruction weight.
        backbone: the backbone to fine-tune at ``conf.lr_backbone``; None trains the head alone.
        progress: ``progress(frames done, frames of all epochs, note)`` after every micro-batch; the note
            names the epoch and the last epoch's losses and accuracies (the bar shows the time left).

    Returns:
        The per-epoch history. With ``conf.restore_best`` the modules end with the weights of the
        epoch of lowest validation loss (the objective: cross-entropy, plus the weighted
        reconstruction error for an AutoEncoder head), else with the last epoch's.
    """
    if len(train) == 0 or len(val) == 0:
        raise InputError(f"training needs labelled frames in both sets, got {len(train)} training and "
                         f"{len(val)} validation frames")
    groups: list[dict[str, object]] = [{"params": list(head.parameters()), "lr": conf.lr_head}]
    if backbone is not None:
        groups.append({"params": list(backbone.parameters()), "lr": conf.lr_backbone})
    optimiser = torch.optim.Adam(groups)  # type: ignore[arg-type]
    scheduler = torch.optim.lr_scheduler.StepLR(optimiser, step_size=conf.lr_step_epochs, gamma=conf.lr_gamma)
    generator = torch.Generator().manual_seed(conf.seed)
    modules: list[nn.Module] = [head] if backbone is None else [head, backbone]
    best: tuple[float, int, list[dict[str, torch.Tensor]]] | None = None
    history: list[EpochRecord] = []
    val_order = np.arange(len(val))
    total_frames = conf.epochs * (len(train) + len(val))
    seen = {"frames": 0, "note": f"epoch 1/{conf.epochs}"}

    def on_frames(frames: int) -> None:
        seen["frames"] += frames
        progress(int(seen["frames"]), total_frames, str(seen["note"]))

    for epoch in range(1, conf.epochs + 1):
        start = time.perf_counter()
        lr = float(optimiser.param_groups[0]["lr"])
        order = torch.randperm(len(train), generator=generator).numpy()
        train_means = _run_epoch(head, backbone, train, order, conf, optimiser, on_frames)
        scheduler.step()
        val_means = _run_epoch(head, backbone, val, val_order, conf, None, on_frames)
        record = EpochRecord(epoch, lr, *train_means, *val_means, time.perf_counter() - start)
        history.append(record)
        if best is None or record.val_loss < best[0]:
            best = (record.val_loss, epoch, [copy.deepcopy(m.state_dict()) for m in modules])
        seen["note"] = (f"epoch {min(epoch + 1, conf.epochs)}/{conf.epochs} · last: loss {record.train_loss:.3f} "
                        f"acc {record.train_accuracy:.2f} | val loss {record.val_loss:.3f} "
                        f"acc {record.val_accuracy:.2f}")
        progress(int(seen["frames"]), total_frames, str(seen["note"]))
    kept = conf.epochs
    if conf.restore_best and best is not None:
        for module, state in zip(modules, best[2], strict=True):
            module.load_state_dict(state)
        kept = best[1]
    for module in modules:
        module.eval()
    return FitResult(history, kept)


def predict(
    head: CnnHead, data: TrainingData, *, backbone: nn.Module | None = None, batch_size: int = 128
) -> np.ndarray:
    """Class probabilities (N, n_classes) float32 of every frame of ``data``, in eval mode."""
    head.eval()
    if backbone is not None:
        backbone.eval()
    out: list[np.ndarray] = []
    with torch.no_grad():
        for _, inputs, _ in _batches(data, np.arange(len(data)), batch_size):
            features = backbone(inputs) if backbone is not None else inputs
            logits, _ = head(features)
            out.append(torch.softmax(logits, dim=1).numpy())
    return np.concatenate(out) if out else np.empty((0, 0), np.float32)


def export_descriptor_net(
    backbone: nn.Module, head: CnnHead, input_size: tuple[int, int], save: Callable[[torch.jit.ScriptModule], None]
) -> torch.jit.ScriptModule:
    """Trace backbone + head descriptor into TorchScript, check it against the eager model, hand it to ``save``.

    The traced module maps (B, 3, h, w) normalised RGB to (B, descriptor_dim) unit-norm descriptors,
    for any batch size B.
    """
    net = DescriptorNet(backbone, head).eval()
    example = torch.zeros(2, 3, *input_size)
    example[1].normal_(generator=torch.Generator().manual_seed(0))
    with torch.no_grad(), warnings.catch_warnings():
        # Sizes the backbone derives from the input (e.g. "same" padding) are traced as constants:
        # right for model.pt, whose consumers always resize to input_size. The check below proves it.
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        traced = torch.jit.trace(net, example, check_trace=False)
        for batch in (example, example[1:]):
            expected, actual = net(batch), traced(batch)
            if not torch.allclose(expected, actual, atol=1e-4) or not math.isfinite(float(actual.sum())):
                raise ModelUnavailableError("the traced descriptor network does not reproduce the eager one")
    save(traced)
    return traced
