"""Image descriptors, the pure half: the ``embed:`` configuration and pooling of convolutional feature maps.

A descriptor is one L2-normalised float32 vector per image. The torch encoders pool inside their
network (so that a trained backbone pools the same way); the OpenCV encoder pools here, with the
same bins as ``torch.nn.functional.adaptive_avg_pool2d``.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Sequence

import numpy as np

from vtslam_cli.errors import ConfigError, ShapeError

__all__ = [
    "EmbedConfig",
    "Pooling",
    "adaptive_bins",
    "l2_normalise",
    "pool_feature_map",
    "pooled_dim",
]


class Pooling(str, enum.Enum):
    """How a (C, H, W) feature map becomes a vector."""

    #: Mean over all cells: C values.
    AVG = "avg"
    #: Maximum over all cells: C values.
    MAX = "max"
    #: Generalised mean with p = 3 (between mean and max): C values.
    GEM = "gem"
    #: Spatial pyramid: mean over each cell of an L×L grid for every level L, each cell L2-normalised,
    #: concatenated level after level (row-major cells): C · Σ L² values. Keeps the image's layout.
    PYRAMID = "pyramid"


GEM_P = 3.0
_EPS = 1e-12


@dataclasses.dataclass(frozen=True)
class EmbedConfig:
    """Section ``embed:``.

    Attributes:
        encoder: registry name (``efficientnet-lite0-spp``, ``efficientnet-lite0``, ``opencv-ssd-mobilenet``,
            ``torchscript:PATH``, ``trained:DIR``).
        short_side_px: images are resized, aspect ratio kept, so that their short side has this many
            pixels (``trained:`` models use the input size they were trained at instead).
        batch_size: images decoded per job (the network runs ``FORWARD_ROWS`` = 8 at a time, so the
            descriptors do not depend on it).
        workers: threads decoding and resizing images while the network runs (0: decode in line).
        checkpoint_frames: frames per resumable chunk written to ``RUN/.embed-partial/``.
        checkpoint_seconds: a chunk is also written after this much work, so a kill loses at most that.
    """

    encoder: str = "efficientnet-lite0-spp"
    short_side_px: int = 256
    batch_size: int = 16
    workers: int = 2
    checkpoint_frames: int = 512
    checkpoint_seconds: float = 30.0

    def __post_init__(self) -> None:
        if not self.encoder:
            raise ConfigError("embed.encoder must name an encoder")
        for name, low in (("short_side_px", 8), ("batch_size", 1), ("workers", 0), ("checkpoint_frames", 1)):
            value = getattr(self, name)
            if value < low:
                raise ConfigError(f"embed.{name} must be at least {low}, got {value}")
        if not self.checkpoint_seconds > 0:
            raise ConfigError(f"embed.checkpoint_seconds must be positive, got {self.checkpoint_seconds}")


def l2_normalise(vectors: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length (a zero row stays zero); returns a new float32 array.

    Args:
        vectors: (N, D) array.
    """
    if vectors.ndim != 2:
        raise ShapeError(f"expected an (N, D) array, got shape {vectors.shape}")
    out = np.asarray(vectors, dtype=np.float32)
    norms = np.linalg.norm(out, axis=1, keepdims=True)
    return (out / np.maximum(norms, _EPS)).astype(np.float32)


def adaptive_bins(size: int, cells: int) -> list[tuple[int, int]]:
    """[start, end) of each of ``cells`` bins over ``size`` positions, as adaptive average pooling cuts them."""
    if size < 1 or cells < 1:
        raise ShapeError(f"need a positive size and cell count, got size={size}, cells={cells}")
    return [(math.floor(i * size / cells), math.ceil((i + 1) * size / cells)) for i in range(cells)]


def pooled_dim(channels: int, pooling: Pooling, levels: Sequence[int] = (1, 2, 3)) -> int:
    """Length of the vector :func:`pool_feature_map` makes from ``channels`` feature channels."""
    if pooling is Pooling.PYRAMID:
        return channels * sum(level * level for level in levels)
    return channels


def pool_feature_map(
    feature_map: np.ndarray, pooling: Pooling, levels: Sequence[int] = (1, 2, 3)
) -> np.ndarray:
    """Pool a batch of feature maps into L2-normalised vectors.

    Args:
        feature_map: (B, C, H, W) float array, e.g. ReLU activations.
        pooling: how to pool.
        levels: grid sizes of :attr:`Pooling.PYRAMID` (ignored otherwise).

    Returns:
        (B, pooled_dim) float32, unit rows.
    """
    if feature_map.ndim != 4 or min(feature_map.shape) < 1:
        raise ShapeError(f"expected a non-empty (B, C, H, W) feature map, got shape {feature_map.shape}")
    fmap = np.asarray(feature_map, dtype=np.float32)
    if pooling is Pooling.AVG:
        return l2_normalise(fmap.mean(axis=(2, 3)))
    if pooling is Pooling.MAX:
        return l2_normalise(fmap.max(axis=(2, 3)))
    if pooling is Pooling.GEM:
        powered = np.power(np.clip(fmap, 1e-6, None), GEM_P).mean(axis=(2, 3))
        return l2_normalise(np.power(powered, 1.0 / GEM_P))
    if not levels or min(levels) < 1:
        raise ShapeError(f"pyramid levels must be positive grid sizes, got {tuple(levels)}")
    batch, _, height, width = fmap.shape
    parts = []
    for level in levels:
        for y0, y1 in adaptive_bins(height, level):
            for x0, x1 in adaptive_bins(width, level):
                parts.append(l2_normalise(fmap[:, :, y0:y1, x0:x1].mean(axis=(2, 3))))
    return l2_normalise(np.concatenate(parts, axis=1).reshape(batch, -1))
