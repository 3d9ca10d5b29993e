"""The relative pose of two perspective views of one place, in metres, from the images alone.

A forward camera that sees a place again rarely stands where it stood: on rendered COLD the best-matching
frame of a true revisit lay 1–2.5 m along a corridor from the revisited spot, and a loop factor that ties
the two frames as taken from one spot bends the map by that much. Two-view geometry measures the offset:

1. matched points of both images (ORB features and Lowe's ratio test, :mod:`vtslam_cli.models.orb`);
2. the planar motion that most matches agree with: a wheeled robot's level camera turns about the
   vertical and moves in the horizontal plane, so the essential matrix has two degrees of freedom, the
   turn θ and the direction of travel φ (Ortín and Montiel, "Indoor robot motion based on monocular
   images", Robotica 2001). Every (θ, φ) on a grid is scored by how many matches lie within
   ``_EPIPOLAR_PX`` (Sampson distance) of its epipolar lines, then the best is refined on a finer grid.
   The matches it keeps are the evidence that the two views see one scene: far more of them agree
   between views of one place than between look-alike places, and a deterministic search gives a pair
   the same answer every time. The general five-point solver, which also fits tilts and vertical
   motion that a robot cannot make, locked onto repeated floor patterns in rendered rooms;
3. the length of the offset, which two views cannot fix, from the floor: the camera rides at a known
   height, so a matched point below the horizon of one view, taken to lie on the floor, sits at a
   known place in metres, and where the other view sees it gives the length. Points that are not on
   the floor give lengths that disagree; the length most points agree with is kept.

Poses follow the map's convention: x forward, y to the left (m), heading counter-clockwise (rad).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import least_squares

from vtslam_cli.core.simulation.world import Camera, Projection
from vtslam_cli.errors import ShapeError

__all__ = ["ViewPose", "relative_view_pose"]

#: a match agrees with a planar motion within this Sampson distance (px)
_EPIPOLAR_PX = 1.0
#: a floor point lies at least this far (px) below the horizon row in the older image
_BELOW_HORIZON_PX = 8.0
#: floor points agree on a baseline length when their lengths lie within this fraction of each other
_FLOOR_AGREEMENT = 0.1
#: and when at least this share of the floor candidates (and _MIN_FLOOR_POINTS) agree
_FLOOR_SHARE = 0.15
#: a floor point counts towards the length only when a metre of length moves it at least this far (px)
_MIN_GAIN_PX_M = 2.0
#: least matched points below the horizon that fix the scale
_MIN_FLOOR_POINTS = 5


def _intrinsics(camera: Camera) -> np.ndarray:
    """(3, 3) intrinsic matrix of a perspective camera: square pixels, principal point at the image centre.

    In OpenCV's pixel coordinates, which the matched points come in, a pixel's centre lies at integers, so
    the centre of a W-pixel row is at (W − 1) / 2, not W / 2: half a pixel that, taken wrongly, puts every
    point below the horizon nearer it, and so farther away on the floor, and lengthens every baseline.
    """
    if camera.projection is not Projection.PERSPECTIVE:
        raise ShapeError(f"two-view geometry needs a perspective camera, got {camera.projection.value}")
    f = camera.focal_px
    return np.array([[f, 0.0, (camera.width - 1) / 2.0], [0.0, f, (camera.height - 1) / 2.0], [0.0, 0.0, 1.0]])


@dataclasses.dataclass(frozen=True)
class ViewPose:
    """Where the newer view's camera stood in the older one's frame, and the evidence for it."""

    pose: np.ndarray  # (3,) x forward, y left (m), heading (rad) of the newer camera seen from the older
    inliers: int  # matches that agree with the planar motion
    floor_points: int  # of them, the points below the horizon that fixed the scale


def _floor_rays(uv: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Unit-depth rays (M, 3) of pixels, and where each would meet the floor (M, 3; NaN above the horizon)."""
    k_inv = np.linalg.inv(_intrinsics(camera))
    rays = np.column_stack([uv, np.ones(len(uv))]) @ k_inv.T  # x right, y down, z forward; z = 1
    below = rays[:, 1] * camera.focal_px > _BELOW_HORIZON_PX
    depth = np.where(below, camera.height_m / np.where(below, rays[:, 1], 1.0), np.nan)
    return rays, rays * depth[:, None]


def _scales(points: np.ndarray, rays_other: np.ndarray, rot: np.ndarray, t: np.ndarray, focal_px: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """Per point, the baseline length s that best puts ``rot @ point + s t`` on its ray in the other view,
    and how many pixels there one metre of s moves it (a point near the epipole says little about s)."""
    moved = points @ rot.T
    a = np.cross(rays_other, t)  # ray × t · s + ray × (R X) = 0, solved for s in least squares
    b = np.cross(rays_other, moved)
    scale = -np.einsum("ij,ij->i", a, b) / np.maximum(np.einsum("ij,ij->i", a, a), 1e-12)
    seen = moved + scale[:, None] * t
    depth = np.where(seen[:, 2] > 1e-6, seen[:, 2], np.nan)
    shift = (t[None, :2] * depth[:, None] - seen[:, :2] * t[2]) / depth[:, None] ** 2
    return scale, focal_px * np.linalg.norm(shift, axis=1)


def _floor_scale(old: tuple[np.ndarray, np.ndarray], new: tuple[np.ndarray, np.ndarray], rot: np.ndarray,
                 t: np.ndarray, focal_px: float) -> tuple[float, int]:
    """The baseline length (m, signed along ``t``) the matched floor points give, and how many give it.

    A matched point below the horizon of one view, taken to lie on the floor, sits at a known place in
    metres; the length then follows from where the other view sees it. A point that is not on the floor
    (the foot of a wall, furniture) lies above it, nearer than the floor seen through the same pixel, so
    taking it for the floor only lengthens the baseline: the length is the shortest on which enough
    points agree (within ``_FLOOR_AGREEMENT`` of each other, at least ``_MIN_FLOOR_POINTS`` and
    ``_FLOOR_SHARE`` of them), the median of those points. Points near the epipole, which fit any
    length, are left out. ``old`` and ``new`` are each view's (rays, floor points) of :func:`_floor_rays`.
    """
    (rays_old, floor_old), (rays_new, floor_new) = old, new
    # new = R old + s t, so old = Rᵀ new − s Rᵀ t: the same equation seen from the other side
    s_old, g_old = _scales(floor_old, rays_new, rot, t, focal_px)
    s_new, g_new = _scales(floor_new, rays_old, rot.T, -rot.T @ t, focal_px)
    scales, gain = np.concatenate([s_old, s_new]), np.concatenate([g_old, g_new])
    scales = scales[np.isfinite(scales) & np.isfinite(gain) & (gain >= _MIN_GAIN_PX_M)]
    if len(scales) < _MIN_FLOOR_POINTS:
        return float("nan"), 0
    sign = 1.0 if (scales > 0).sum() >= (scales < 0).sum() else -1.0
    length = np.sort(scales[scales * sign > 0] * sign)
    need = max(_MIN_FLOOR_POINTS, math.ceil(_FLOOR_SHARE * len(length)))
    within = np.searchsorted(length, length * (1.0 + _FLOOR_AGREEMENT), side="right") - np.arange(len(length))
    first = np.flatnonzero(within >= need)
    if not len(first):
        return float("nan"), 0
    agreeing = length[first[0]: first[0] + within[first[0]]]
    return sign * float(np.median(agreeing)), len(agreeing)


def _sampson_px(rays_old: np.ndarray, rays_new: np.ndarray, turn: np.ndarray, travel: np.ndarray,
                focal_px: float) -> np.ndarray:
    """(H, M) Sampson distance (px) of every match to the epipolar geometry of every planar motion.

    Motion h turns the camera by ``turn[h]`` about its vertical axis and moves it along
    ``travel[h]`` (the direction (sin φ, 0, cos φ) in the newer camera's frame): with ψ = φ − θ the
    essential matrix is [[0, −cos φ, 0], [cos ψ, 0, −sin ψ], [0, sin φ, 0]].
    """
    x1, y1, x2, y2 = rays_old[:, 0], rays_old[:, 1], rays_new[:, 0], rays_new[:, 1]
    cf, sf = np.cos(travel), np.sin(travel)
    cp, sp = np.cos(travel - turn), np.sin(travel - turn)
    hyp = np.column_stack([-cf, cp, -sp, sf]).astype(np.float32)
    err = hyp @ np.vstack([x2 * y1, y2 * x1, y2, y1]).astype(np.float32)
    den_h = np.column_stack([cf**2, cp**2, -2 * cp * sp, sp**2 + sf**2, -2 * sf * cf]).astype(np.float32)
    den_m = np.vstack([y1**2 + x2**2, x1**2 + y2**2, x1, np.ones_like(x1), x2]).astype(np.float32)
    return focal_px * np.abs(err) / np.sqrt(np.maximum(den_h @ den_m, 1e-12))


def _planar_motion(rays_old: np.ndarray, rays_new: np.ndarray, focal_px: float) -> tuple[float, float, np.ndarray]:
    """The turn θ and travel direction φ (rad, φ up to a half-turn) most matches agree with, and those matches.

    Two grids, coarse then around the best, are scored by the sum over matches of their distance capped
    at a band (MSAC), which rewards agreeing matches and, among motions as many agree with, the one they
    agree with best; coarser grids use a wider band, a grid's best cell lying up to half a step from the
    truth. Down a corridor a small turn and a larger change of travel direction move the epipolar lines
    almost alike, so the grid's best is then refined by robust least squares on the matches within the
    band, twice, before the matches within ``_EPIPOLAR_PX`` are counted.
    """
    turn, travel = np.meshgrid(np.radians(np.arange(-60.0, 60.01, 1.5)), np.radians(np.arange(0.0, 180.0, 2.0)))
    best = np.zeros(2)
    for span_turn, span_travel, band_px in ((None, None, 4 * _EPIPOLAR_PX), (3.0, 4.0, 2 * _EPIPOLAR_PX)):
        if span_turn is not None:  # 21 × 21 around the best so far, a tenth of the span apart
            turn, travel = np.meshgrid(best[0] + np.radians(np.linspace(-span_turn, span_turn, 21)),
                                       best[1] + np.radians(np.linspace(-span_travel, span_travel, 21)))
        err = _sampson_px(rays_old, rays_new, turn.ravel(), travel.ravel(), focal_px)
        h = int(np.argmin(np.minimum(err, band_px).sum(1)))
        best = np.array([turn.ravel()[h], travel.ravel()[h]])

    def residuals(motion: np.ndarray, rows: np.ndarray) -> np.ndarray:
        return _sampson_px(rays_old[rows], rays_new[rows], motion[:1], motion[1:], focal_px)[0]

    for band_px in (2 * _EPIPOLAR_PX, _EPIPOLAR_PX):
        rows = np.flatnonzero(residuals(best, np.arange(len(rays_old))) <= band_px)
        if len(rows) < 3:
            break
        best = least_squares(residuals, best, args=(rows,), loss="soft_l1", f_scale=_EPIPOLAR_PX).x
    keep = residuals(best, np.arange(len(rays_old))) <= _EPIPOLAR_PX
    return float(best[0]), float(best[1]), keep


def relative_view_pose(uv_old: np.ndarray, uv_new: np.ndarray, camera: Camera, min_matches: int = 8
                       ) -> ViewPose | None:
    """The newer view's pose seen from the older one's (see the module), or None without the evidence.

    Args:
        uv_old, uv_new: (M, 2) pixel positions of the matched points in the older and the newer image
            (:func:`vtslam_cli.models.orb.match_features`).
        camera: the level camera both were taken with.
        min_matches: fewer matches than this (at least 8) are not looked at: no motion can then gather
            as many agreeing matches as the caller needs, and the search costs some 50 ms a pair.
    Returns:
        None when there are fewer than ``min_matches`` matches or fewer than 8 agree with the best planar
        motion, or fewer than 5 of those lie on the floor to fix the length.
    """
    uv_old = np.asarray(uv_old, dtype=np.float64).reshape(-1, 2)
    uv_new = np.asarray(uv_new, dtype=np.float64).reshape(-1, 2)
    if len(uv_old) != len(uv_new):
        raise ShapeError(f"relative_view_pose needs matched points, got {len(uv_old)} and {len(uv_new)}")
    if len(uv_old) < max(8, min_matches):
        return None
    rays_old, floor_old = _floor_rays(uv_old, camera)
    rays_new, floor_new = _floor_rays(uv_new, camera)
    turn, travel, keep = _planar_motion(rays_old, rays_new, camera.focal_px)
    if keep.sum() < 8:
        return None
    c, s = math.cos(turn), math.sin(turn)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # x_new = R x_old + t
    direction = np.array([math.sin(travel), 0.0, math.cos(travel)])
    length, floor_points = _floor_scale((rays_old[keep], floor_old[keep]), (rays_new[keep], floor_new[keep]), rot,
                                        direction, camera.focal_px)
    if floor_points < _MIN_FLOOR_POINTS:
        return None
    centre = -rot.T @ direction * length  # the newer camera's centre in the old camera's frame (m)
    return ViewPose(np.array([centre[2], -centre[0], turn]), int(keep.sum()), floor_points)
