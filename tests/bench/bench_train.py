"""``vtslam train --frozen-backbone`` speed: the head's epochs on cached 1280-d backbone features.

The issue promises that training on cached features takes minutes on a CPU. Measured: seconds per
epoch (training pass + validation pass) of the CNN and the AutoEncoder head with the thesis's
settings (batch 128, Adam, 1024-d layer) on 3,000 training and 1,000 validation frames of random
features, projected to the thesis's 60 epochs. Target: 60 epochs within 5 minutes.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np
import torch

from vtslam_cli.core.appearance.training import HeadKind, TrainConfig
from vtslam_cli.models.heads import build_head
from vtslam_cli.models.training import FeatureData, fit

TRAIN_FRAMES = 3_000
VAL_FRAMES = 1_000
CLASSES = 9
FEATURE_DIM = 1280
MEASURED_EPOCHS = 3
TARGET_60_EPOCHS_S = 300.0


def _data(n: int, rng: np.random.Generator) -> FeatureData:
    features = rng.standard_normal((n, FEATURE_DIM)).astype(np.float32)
    thumbs = rng.integers(0, 256, (n, 3, 24, 32), dtype=np.uint8)
    return FeatureData(features, thumbs, rng.integers(0, CLASSES, n).astype(np.int64))


def run(report: Callable[..., None]) -> None:
    rng = np.random.default_rng(0)
    train, val = _data(TRAIN_FRAMES, rng), _data(VAL_FRAMES, rng)
    torch.optim.Adam([torch.zeros(1, requires_grad=True)])  # pay torch's one-off optimiser import up front
    for kind in HeadKind:
        conf = dataclasses.replace(TrainConfig(), head=kind, epochs=MEASURED_EPOCHS)
        torch.manual_seed(0)
        head = build_head(kind, FEATURE_DIM, CLASSES)
        start = time.perf_counter()
        fit(head, train, val, conf)
        per_epoch = (time.perf_counter() - start) / MEASURED_EPOCHS
        projected = 60 * per_epoch
        report(f"train {kind.value} head, frozen backbone ({TRAIN_FRAMES}+{VAL_FRAMES} frames)",
               f"{per_epoch:.2f} s/epoch → {projected / 60:.1f} min for 60 epochs",
               f"≤ {TARGET_60_EPOCHS_S / 60:.0f} min", projected <= TARGET_60_EPOCHS_S)
