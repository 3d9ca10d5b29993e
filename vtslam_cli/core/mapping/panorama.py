"""A visual compass for 360° panoramas: the relative heading of two views taken at one spot.

A rotation-invariant descriptor (``efficientnet-lite0-pano``) says that two panoramas show the same
place but not how the robot was turned; a loop-closure factor that ties the two frames needs that
angle as well as the position. Turning on the spot shifts a panorama's columns circularly (see
:class:`~vtslam_cli.core.simulation.world.Projection`), so the angle is the circular shift that best aligns the
two images' column profiles (mean colour of a few horizontal bands per column), found by circular
cross-correlation in O(W log W). This is the classic compass of omnidirectional vision (e.g. Labrosse,
"The visual compass", J. Field Robotics 2006).

Where the two views stood a little apart, nearby walls shift more than far ones and the profiles'
best shift follows the nearest large surface: on the 60 panoramic closures of the part-A renders' draw 17
(frames 0.1–0.5 m apart) the profile compass was off by a median 2.2° (p90 6.9°, two beyond 10°), and on
the 110 that a looser similarity (0.92) accepts by 2.6° (11 beyond 10°, up to 24°). :func:`feature_yaw`
measures the turn from matched features instead, each match voting for its own column shift, and keeps
the turn most of them agree on: median 0.4° and 0.6°, none beyond 10°.

Measured on rendered Freiburg part-A sequence 1 (512×160): the loop pairs a rotation-invariant
descriptor matched, median error 2.3° against the ground-truth heading difference. The height of the
correlation peak (:func:`compass`'s agreement) also says whether the two views were taken at one spot:
on rendered Freiburg part A the pairs within 0.5 m of each other peaked at 0.37–0.92, the matched
pairs 2–3.4 m apart (look-alike corridor stretches) at 0.26–0.35.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from vtslam_cli.errors import ShapeError

__all__ = ["PANORAMA_ENCODER", "column_signature", "compass", "feature_yaw"]

#: :func:`feature_yaw`: width (rad) of the bins in which the matches' turns vote
_YAW_BIN_RAD = math.radians(2.0)
#: and how far (rad) from the winning bin a match's turn may lie to count for it and refine it
_YAW_AGREE_RAD = math.radians(6.0)

#: Name of the rotation-invariant encoder for 360° panoramas (:mod:`vtslam_cli.models.panorama`); here, with
#: no model import, so that build-graph can tell a panoramic recording by the encoder it was embedded with.
PANORAMA_ENCODER = "efficientnet-lite0-pano"


def column_signature(image: np.ndarray, bands: int = 3) -> np.ndarray:
    """(H, W, C) panorama → (C · bands, W) float32 column profile, each row zero-mean and unit-norm.

    Row r·C + c is channel c averaged over horizontal band r of the image (bands split the rows
    evenly, top first). Zero mean and unit norm make the compass ignore brightness and contrast.
    """
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[0] < bands or image.shape[1] < 2 or bands < 1:
        raise ShapeError(f"expected an (H, W, C) image with H >= bands >= 1 and W >= 2, got {image.shape} "
                         f"and {bands} bands")
    height = image.shape[0]
    edges = np.linspace(0, height, bands + 1).round().astype(int)
    rows = [image[a:b].astype(np.float32).mean(axis=0).T for a, b in itertools.pairwise(edges)]
    profile = np.concatenate(rows)  # (C · bands, W)
    profile = profile - profile.mean(axis=1, keepdims=True)
    return (profile / (np.linalg.norm(profile, axis=1, keepdims=True) + 1e-6)).astype(np.float32)


def compass(signature_new: np.ndarray, signature_old: np.ndarray) -> tuple[float, float]:
    """(yaw, agreement): heading of the new view minus that of the old, and how well the two line up at it.

    Both are :func:`column_signature` outputs of panoramas of equal width W; the yaw (rad, in (−π, π],
    positive = turned left) is a whole number of columns (2π/W rad each).

    The agreement is the correlation of the two signatures at the best turn, averaged over their K
    rows (in [−1, 1]; 1: one view is the other turned). It is high only for views taken at one spot.
    """
    new, old = np.asarray(signature_new, np.float64), np.asarray(signature_old, np.float64)
    if new.ndim != 2 or new.shape != old.shape or new.shape[1] < 2:
        raise ShapeError(f"expected two (K, W) signatures of one shape, got {new.shape} and {old.shape}")
    width = new.shape[1]
    # corr[s] = Σ_k Σ_u old[k, u] · new[k, u + s]: the new view is the old one rolled by s columns
    spectrum = np.conj(np.fft.rfft(old, axis=1)) * np.fft.rfft(new, axis=1)
    corr = np.fft.irfft(spectrum, n=width, axis=1).sum(axis=0)
    shift = int(np.argmax(corr))
    agreement = float(corr[shift]) / len(new)
    if shift > width // 2:  # a half turn stays +π
        shift -= width
    return 2.0 * math.pi * shift / width, agreement


def feature_yaw(uv_new: np.ndarray, uv_old: np.ndarray, width: int) -> tuple[float, int]:
    """(yaw, agreeing): the turn (rad, in (−π, π]) of the new panorama against the old that most matched
    points agree on, and how many agree.

    ``uv_new`` and ``uv_old`` are (M, 2) pixel positions of matched points in two panoramas ``width``
    columns wide. Each match votes for the turn its column shift says; the turns vote in bins of
    ``_YAW_BIN_RAD`` (each bin counting its neighbours too), and the matches within ``_YAW_AGREE_RAD`` of
    the winning bin give the turn, as their circular mean. (NaN, 0) without matches.
    """
    uv_new, uv_old = np.asarray(uv_new, np.float64).reshape(-1, 2), np.asarray(uv_old, np.float64).reshape(-1, 2)
    if len(uv_new) != len(uv_old) or width < 2:
        raise ShapeError(f"feature_yaw needs matched points and width >= 2, got {len(uv_new)}, {len(uv_old)} "
                         f"and {width}")
    if not len(uv_new):
        return float("nan"), 0
    turn = 2.0 * math.pi * ((uv_new[:, 0] - uv_old[:, 0]) % width) / width  # [0, 2π)
    bins = max(1, round(2.0 * math.pi / _YAW_BIN_RAD))
    votes = np.bincount((turn / (2.0 * math.pi) * bins).astype(np.int64) % bins, minlength=bins)
    votes = votes + np.roll(votes, 1) + np.roll(votes, -1)
    centre = (int(np.argmax(votes)) + 0.5) * 2.0 * math.pi / bins
    off = np.angle(np.exp(1j * (turn - centre)))
    agree = np.abs(off) <= _YAW_AGREE_RAD
    yaw = float(np.angle(np.exp(1j * (centre + np.angle(np.mean(np.exp(1j * off[agree])))))))
    return (math.pi if yaw <= -math.pi else yaw), int(agree.sum())
