"""ORB features of an image and their matches between two images, for the two-view geometry of loops.

:func:`view_features` keeps up to 1,500 ORB corners (FAST threshold 7: a 320 × 240 render holds
200–600); :func:`match_features` pairs each corner of the newer image with its nearest of the older
by Hamming distance, kept when Lowe's ratio test says the nearest is clearly nearer than the second.
The geometry itself is :mod:`vtslam_cli.core.mapping.view_pose`.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from vtslam_cli.errors import ShapeError

__all__ = ["ViewFeatures", "match_features", "view_features"]

#: ORB features kept per image
_MAX_FEATURES = 1500
#: Lowe's ratio test on the Hamming distances of the two nearest ORB matches
_RATIO = 0.8


@dataclasses.dataclass(frozen=True)
class ViewFeatures:
    """ORB features of one image: (n, 2) float64 pixel positions and (n, 32) uint8 binary descriptors."""

    uv: np.ndarray
    descriptors: np.ndarray


def view_features(gray: np.ndarray) -> ViewFeatures:
    """ORB features of an (H, W) uint8 grayscale image."""
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise ShapeError(f"view_features needs an (H, W) uint8 image, got {gray.shape} {gray.dtype}")
    orb = cv2.ORB_create(_MAX_FEATURES, fastThreshold=7, edgeThreshold=15)
    keypoints, descriptors = orb.detectAndCompute(gray, None)
    if descriptors is None:
        return ViewFeatures(np.zeros((0, 2)), np.zeros((0, 32), np.uint8))
    return ViewFeatures(np.array([k.pt for k in keypoints], dtype=np.float64), descriptors)


def match_features(old: ViewFeatures, new: ViewFeatures) -> tuple[np.ndarray, np.ndarray]:
    """Pixel positions (M, 2) in the older and the newer image of the matches that pass the ratio test."""
    if len(old.uv) < 2 or len(new.uv) < 2:
        return np.zeros((0, 2)), np.zeros((0, 2))
    pairs = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(new.descriptors, old.descriptors, k=2)
    good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < _RATIO * p[1].distance]
    return (old.uv[[m.trainIdx for m in good]].reshape(-1, 2), new.uv[[m.queryIdx for m in good]].reshape(-1, 2))
