"""The relative pose of two perspective views of one place, in metres, from the images alone.

A forward camera that sees a place again rarely stands where it stood: on rendered COLD the best-matching
frame of a true revisit lay 1–2.5 m along a corridor from the revisited spot, and a loop factor that ties
the two frames as taken from one spot bends the map by that much. Two-view geometry measures the offset:

1. ORB features of both images, matched with Lowe's ratio test;
2. the essential matrix of the matches (the five-point solver in RANSAC) and the turn and direction of
   travel it holds (``cv2.recoverPose``): the matches it keeps are the evidence that the two views see
   one scene, and far more of them survive between views of one place than between look-alike places;
3. the length of the offset, which two views cannot fix, from the floor: a wheeled robot's camera rides
   level at a known height above a flat floor, so the matched points that lie on the floor, triangulated
   with a unit baseline, lie ``1 / scale`` below the camera where they truly lie ``camera_height_m``.
   Points below the horizon that are not on the floor (furniture, the foot of a wall) lie higher, so the
   scale is taken from a high quantile of their depths below the camera.

Poses follow the map's convention: x forward, y to the left (m), heading counter-clockwise (rad).
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from vtslam_cli.errors import ConfigError, ShapeError

__all__ = ["PinholeCamera", "ViewFeatures", "ViewPose", "relative_view_pose", "view_features"]

#: ORB features kept per image (320 × 240 renders hold 200–600 corners)
_MAX_FEATURES = 1500
#: Lowe's ratio test on the Hamming distances of the two nearest ORB matches
_RATIO = 0.8
#: RANSAC's epipolar threshold (px) for the essential matrix
_EPIPOLAR_PX = 1.0
#: a floor point lies at least this far (px) below the horizon row in the older image
_BELOW_HORIZON_PX = 8.0
#: the quantile of the floor candidates' depths below the camera taken as the floor's
_FLOOR_QUANTILE = 0.8
#: least matched points below the horizon that fix the scale
_MIN_FLOOR_POINTS = 5


@dataclasses.dataclass(frozen=True)
class PinholeCamera:
    """A level perspective camera: image size (px), horizontal field of view (deg), height above the floor (m)."""

    width: int
    height: int
    hfov_deg: float
    height_m: float

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 8:
            raise ConfigError(f"camera image size must be at least 8×8 px, got {self.width}×{self.height}")
        if not 10.0 <= self.hfov_deg <= 170.0:
            raise ConfigError(f"camera horizontal field of view must be within [10, 170] degrees, got {self.hfov_deg}")
        if not self.height_m > 0:
            raise ConfigError(f"camera height above the floor must be > 0 m, got {self.height_m}")

    @property
    def focal_px(self) -> float:
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) intrinsic matrix, square pixels, principal point at the image centre."""
        f = self.focal_px
        return np.array([[f, 0.0, self.width / 2.0], [0.0, f, self.height / 2.0], [0.0, 0.0, 1.0]])


@dataclasses.dataclass(frozen=True)
class ViewFeatures:
    """ORB features of one image: (n, 2) float64 pixel positions and (n, 32) uint8 binary descriptors."""

    uv: np.ndarray
    descriptors: np.ndarray


@dataclasses.dataclass(frozen=True)
class ViewPose:
    """Where the newer view's camera stood in the older one's frame, and the evidence for it."""

    pose: np.ndarray  # (3,) x forward, y left (m), heading (rad) of the newer camera seen from the older
    inliers: int  # matches that agree with the essential matrix
    floor_points: int  # of them, the points below the horizon that fixed the scale


def view_features(gray: np.ndarray) -> ViewFeatures:
    """ORB features of an (H, W) uint8 grayscale image."""
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise ShapeError(f"view_features needs an (H, W) uint8 image, got {gray.shape} {gray.dtype}")
    orb = cv2.ORB_create(_MAX_FEATURES, fastThreshold=7, edgeThreshold=15)
    keypoints, descriptors = orb.detectAndCompute(gray, None)
    if descriptors is None:
        return ViewFeatures(np.zeros((0, 2)), np.zeros((0, 32), np.uint8))
    return ViewFeatures(np.array([k.pt for k in keypoints], dtype=np.float64), descriptors)


def _matches(old: ViewFeatures, new: ViewFeatures) -> tuple[np.ndarray, np.ndarray]:
    """Pixel positions (M, 2) in the old and the new image of the matches that pass the ratio test."""
    if len(old.uv) < 2 or len(new.uv) < 2:
        return np.zeros((0, 2)), np.zeros((0, 2))
    pairs = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(new.descriptors, old.descriptors, k=2)
    good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < _RATIO * p[1].distance]
    return (old.uv[[m.trainIdx for m in good]].reshape(-1, 2), new.uv[[m.queryIdx for m in good]].reshape(-1, 2))


def relative_view_pose(old: ViewFeatures, new: ViewFeatures, camera: PinholeCamera) -> ViewPose | None:
    """The newer view's pose seen from the older one's (see the module), or None without the evidence.

    None when fewer than 8 matches pass the ratio test, the essential matrix cannot be found, or fewer than
    5 of its inliers lie below the horizon to fix the scale. RANSAC is seeded, so a pair always gives the
    same answer.
    """
    uv_old, uv_new = _matches(old, new)
    if len(uv_old) < 8:
        return None
    k = camera.matrix
    cv2.setRNGSeed(0)
    essential, mask = cv2.findEssentialMat(uv_old, uv_new, k, method=cv2.RANSAC, prob=0.999,
                                           threshold=_EPIPOLAR_PX)
    if essential is None or essential.shape != (3, 3):
        return None
    inliers, rot, t, mask = cv2.recoverPose(essential, uv_old, uv_new, k, mask=mask)  # x_new = R x_old + t
    keep = mask.ravel() > 0
    if int(inliers) < 8:
        return None
    projection_old = k @ np.hstack([np.eye(3), np.zeros((3, 1))])
    projection_new = k @ np.hstack([rot, t])
    points = cv2.triangulatePoints(projection_old, projection_new, uv_old[keep].T, uv_new[keep].T)
    xyz = (points[:3] / points[3]).T  # old camera frame: x right, y down, z forward; unit baseline
    floor = (xyz[:, 2] > 0) & (xyz[:, 1] > 0) & (uv_old[keep, 1] > camera.height / 2.0 + _BELOW_HORIZON_PX)
    if floor.sum() < _MIN_FLOOR_POINTS:
        return None
    scale = camera.height_m / float(np.quantile(xyz[floor, 1], _FLOOR_QUANTILE))
    centre = -rot.T @ t.ravel() * scale  # the newer camera's centre in the old camera's frame (m)
    heading = math.atan2(float(rot[0, 2]), float(rot[2, 2]))  # turn to the left is positive
    pose = np.array([centre[2], -centre[0], heading])
    return ViewPose(pose, int(inliers), int(floor.sum()))
