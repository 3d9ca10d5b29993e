"""A lighting-robust colour encoder: a histogram of log-chromaticity over a small thumbnail.

Each pixel's colour is reduced to ``(ln R/G, ln B/G)`` (of the 8-bit levels plus one). A change of
brightness (a gain, light fading with distance) cancels in the ratios and a colour cast shifts every
pixel by the same amount, so the histogram of one room keeps its shape under cloudy, sunny and night
lighting. Pixels whose brightest channel is below :data:`MIN_LEVEL` (their ratios are sensor noise)
or above :data:`MAX_LEVEL` (clipped, their ratios are wrong) are left out. The histogram is
square-rooted (Hellinger), so the cosine of two descriptors is the Bhattacharyya coefficient of the
two colour distributions.

Measured on rendered part-A COLD (see the segment issue's report): with the default segment
settings it segments rooms better than the EfficientNet descriptors (mean boundary F1 0.52 over 11
sequences against 0.37 over the 10 embedded ones) and as well at night as by day; it does not
describe layout or texture, so it is no place-recognition descriptor (Corridor R@1 0.63).
"""

from __future__ import annotations

import cv2
import numpy as np

from vtslam_cli.core.appearance.embed import l2_normalise
from vtslam_cli.errors import ShapeError

__all__ = [
    "BINS",
    "LOG_RATIO_RANGE",
    "MAX_LEVEL",
    "MIN_LEVEL",
    "THUMBNAIL_SHORT_SIDE_PX",
    "VERSION",
    "ColourEncoder",
    "log_chroma_histograms",
    "thumbnail_rgb",
]

#: Bumped whenever the descriptor's definition changes (it is part of the encoder identity).
VERSION = 1
#: Short side (px) of the thumbnail the histogram is taken over (area-averaged: less sensor noise).
THUMBNAIL_SHORT_SIDE_PX = 60
#: Bins per log-ratio axis; the histogram has BINS² cells.
BINS = 16
#: Log-ratios are binned over [−range, range]; values outside fall into the edge bins.
LOG_RATIO_RANGE = 1.0
#: A pixel counts when its brightest channel lies in [MIN_LEVEL, MAX_LEVEL] (8-bit levels).
MIN_LEVEL = 8
MAX_LEVEL = 249


def thumbnail_rgb(image_bgr: np.ndarray, short_side_px: int = THUMBNAIL_SHORT_SIDE_PX) -> np.ndarray:
    """(H, W, 3) uint8 BGR → (3, h, w) float32 RGB levels in 0 … 255, short side ``short_side_px``.

    Area interpolation, rounded to 8-bit levels as a stored thumbnail would be.
    """
    if not isinstance(image_bgr, np.ndarray) or image_bgr.ndim != 3 or image_bgr.shape[2] != 3:
        shape = getattr(image_bgr, "shape", type(image_bgr).__name__)
        raise ShapeError(f"expected an (H, W, 3) BGR image, got {shape}")
    if image_bgr.dtype != np.uint8:
        raise ShapeError(f"expected a uint8 image, got {image_bgr.dtype}")
    height, width = image_bgr.shape[:2]
    scale = short_side_px / min(height, width)
    size_wh = (max(1, round(width * scale)), max(1, round(height * scale)))
    small = cv2.resize(image_bgr, size_wh, interpolation=cv2.INTER_AREA)  # (h, w, 3) uint8 BGR
    return np.ascontiguousarray(small[..., ::-1].transpose(2, 0, 1), dtype=np.float32)


def log_chroma_histograms(rgb: np.ndarray, bins: int = BINS, log_range: float = LOG_RATIO_RANGE,
                          min_level: float = MIN_LEVEL, max_level: float = MAX_LEVEL) -> np.ndarray:
    """Square-rooted, normalised 2-D histograms of (ln R/G, ln B/G), one row per image.

    Args:
        rgb: (B, 3, h, w) RGB levels in 0 … 255 (float or integer).
        bins: bins per axis.
        log_range: both log-ratios are binned over [−log_range, log_range].
        min_level, max_level: a pixel counts when its brightest channel lies within; an image with
            no such pixel uses all of its pixels.

    Returns:
        (B, bins²) float32, each row of unit L1 norm before the square root (so unit L2 norm after).
    """
    if rgb.ndim != 4 or rgb.shape[1] != 3 or rgb.shape[0] == 0 or rgb.shape[2] * rgb.shape[3] == 0:
        raise ShapeError(f"expected a non-empty (B, 3, h, w) RGB batch, got shape {rgb.shape}")
    if bins < 1 or log_range <= 0:
        raise ShapeError(f"bins must be ≥ 1 and log_range positive, got {bins} and {log_range}")
    levels = np.asarray(rgb, np.float32) + np.float32(1.0)  # (B, 3, h, w), > 0
    n_images, cells = len(levels), bins * bins
    red, green, blue = levels[:, 0], levels[:, 1], levels[:, 2]  # (B, h, w) each

    def bin_of(log_ratio: np.ndarray) -> np.ndarray:
        scaled = (log_ratio + log_range) * (bins / (2.0 * log_range))
        return np.clip(np.floor(scaled), 0, bins - 1).astype(np.int64)

    cell = (bin_of(np.log(red / green)) * bins + bin_of(np.log(blue / green))).reshape(n_images, -1)
    brightest = np.max(np.asarray(rgb, np.float32), axis=1).reshape(n_images, -1)  # (B, h·w)
    weight = ((brightest >= min_level) & (brightest <= max_level)).astype(np.float64)
    weight[weight.sum(axis=1) == 0] = 1.0  # nothing usable: count every pixel
    offset = np.arange(n_images, dtype=np.int64)[:, None] * cells
    counts = np.bincount((cell + offset).ravel(), weight.ravel(), n_images * cells).reshape(n_images, cells)
    return np.sqrt(counts / counts.sum(axis=1, keepdims=True)).astype(np.float32)


class ColourEncoder:
    """The :class:`~vtslam_cli.models.encoders.Encoder` ``colour-logchroma`` (no network, no weights)."""

    def __init__(self, identity: str) -> None:
        self.identity = identity
        self.dim = BINS * BINS

    def preprocess(self, image_bgr: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 BGR → (3, h, w) float32 RGB thumbnail levels; thread-safe."""
        return thumbnail_rgb(image_bgr)

    def forward(self, batch: np.ndarray) -> np.ndarray:
        """(B, 3, h, w) float32 thumbnails → (B, BINS²) float32 unit rows."""
        return l2_normalise(log_chroma_histograms(batch))
