"""The MobileNetV2 backbone of COCO SSD-MobileNetV2 (TensorFlow frozen graph) run by ``cv2.dnn``; no torch.

The graph takes raw RGB in 0 … 255 and scales it to [−1, 1] itself (its ``Preprocessor`` nodes); the
image keeps its aspect ratio (the convolutional backbone accepts any size) and the activations of one
backbone layer are pooled.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from vtslam_cli.core.appearance.embed import Pooling, pool_feature_map
from vtslam_cli.errors import ModelUnavailableError
from vtslam_cli.models.ssd_files import ssd_mobilenet_files

__all__ = ["FEATURE_LAYER", "SsdBackbone"]

#: Last layer of the MobileNetV2 feature extractor: 1280 channels, stride 32.
FEATURE_LAYER = "FeatureExtractor/MobilenetV2/Conv_1/Relu6"


class SsdBackbone:
    """RGB (B, 3, h, w) float32 in 0 … 255 → pooled (B, dim) float32 unit rows."""

    def __init__(self, layer: str, pooling: Pooling, levels: Sequence[int] = (1, 2, 3)) -> None:
        files = ssd_mobilenet_files()
        try:
            self.net = cv2.dnn.readNetFromTensorflow(str(files.graph), str(files.text_graph))
        except cv2.error as exc:
            raise ModelUnavailableError(f"{files.graph}: cv2.dnn cannot read it ({str(exc).strip()[:120]})") from None
        if layer not in self.net.getLayerNames():
            raise ModelUnavailableError(f"{files.graph} has no layer {layer!r}")
        self.files = files
        self.layer = layer
        self.pooling = pooling
        self.levels = tuple(levels)

    def feature_map(self, batch: np.ndarray) -> np.ndarray:
        """(B, 3, h, w) → (B, C, h', w') activations of :attr:`layer`."""
        self.net.setInput(np.ascontiguousarray(batch, dtype=np.float32))
        return np.array(self.net.forward(self.layer), dtype=np.float32)

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        return pool_feature_map(self.feature_map(batch), self.pooling, self.levels)
