"""Odometry self-calibration from a map's closures: correct closures must not leave a systematic drift."""

import dataclasses

import numpy as np
import pytest

from tests.support.graph_world import make_world
from vtslam_cli.core.evaluation.graph_eval import evaluate_map
from vtslam_cli.core.geometry import relative
from vtslam_cli.core.mapping.graph import PoseFrame
from vtslam_cli.core.mapping.graph_build import BuildResult, GraphConfig, GraphInputs, build_graph, builder
from vtslam_cli.core.mapping.graph_build.calibration import (
    Calibration,
    apply_calibration,
    fit_calibration,
    residual_covariance,
)
from vtslam_cli.core.mapping.odometry_noise import WheelDrift
from vtslam_cli.core.progress import ProgressFn
from vtslam_cli.core.simulation.odometry import WheelNoise
from vtslam_cli.errors import ConfigError, ShapeError


def test_apply_calibration_keeps_the_path_without_error() -> None:
    w = make_world(seed=3, laps=1)
    gt = w.frames.pose_gt
    np.testing.assert_allclose(apply_calibration(gt, Calibration(0.0, 0.0)), gt, atol=1e-9)


def test_fit_recovers_a_wheel_base_and_curvature_error_from_revisits() -> None:
    w = make_world(seed=4, laps=2)
    gt = w.frames.pose_gt
    biased = apply_calibration(gt, Calibration(0.06, 0.01))
    # revisits: frames far apart in time whose ground-truth poses coincide
    rng = np.random.default_rng(0)
    pairs = []
    for a in rng.choice(len(gt) // 2, 400, replace=False):
        d = np.hypot(*(gt[len(gt) // 2:, :2] - gt[a, :2]).T)
        b = int(np.argmin(d)) + len(gt) // 2
        if d[b - len(gt) // 2] < 0.05 and abs(np.angle(np.exp(1j * (gt[b, 2] - gt[a, 2])))) < 0.1:
            pairs.append((b, int(a)))
    assert len(pairs) >= 5
    fit = fit_calibration(biased, np.array(pairs), np.zeros((len(pairs), 3)), (0.05, 0.02), 0.3, 0.15)
    fixed = apply_calibration(biased, fit)
    err = np.hypot(*(fixed[:, :2] - gt[:, :2]).T).max()
    assert err < 0.1 * np.hypot(*(biased[:, :2] - gt[:, :2]).T).max()


def test_the_closures_leave_the_corrected_odometry_known_better_than_before() -> None:
    """What a fit leaves unknown shrinks with the closures behind it, and the error it left lies within it."""
    w = make_world(seed=4, laps=2)
    gt = w.frames.pose_gt
    biased = apply_calibration(gt, Calibration(0.03, 0.005))
    pairs_arr = _revisits(gt, 400, seed=0)
    seen = relative(gt[pairs_arr[:, 1]], gt[pairs_arr[:, 0]])
    prior = (0.027, 0.009)
    few = fit_calibration(biased, pairs_arr[:1], seen[:1], (0.05, 0.02), 0.3, 0.15)
    many = fit_calibration(biased, pairs_arr, seen, (0.05, 0.02), 0.3, 0.15)
    sd_few, sd_many = (np.sqrt(np.diag(residual_covariance(f, prior))) for f in (few, many))
    assert np.all(sd_many < sd_few) and np.all(sd_few <= np.array(prior))
    exact = np.array([1.0 / 1.03 - 1.0, -0.005 / 1.03])  # turns (1.03 dθ + 0.005 d)(1 + base) + curvature d = dθ
    assert np.all(np.abs(np.array(many.as_tuple()) - exact) <= 3 * sd_many)
    with pytest.raises(ShapeError, match="not fitted"):
        residual_covariance(Calibration(0.0, 0.0), prior)


def test_the_rebuilt_map_drifts_by_what_the_calibration_left_unknown() -> None:
    """The wheel scale keeps its spread (no closure tells it); base and curvature keep what the closures did
    not fix; the protocol's motion model has no wheel model to narrow."""
    w = make_world(seed=4, laps=2)
    gt = w.frames.pose_gt
    drift = WheelDrift(gt, WheelNoise())
    fit = fit_calibration(gt, np.array([[len(gt) - 1, 0]]), np.zeros((1, 3)), (0.05, 0.02), 0.3, 0.15)
    left = builder._left_after(fit, drift)
    assert left[0, 0] == drift.systematic_cov[0, 0] and np.all(left[0, 1:] == 0.0)
    assert np.all(np.diag(left)[1:] < np.diag(drift.systematic_cov)[1:])
    assert np.trace(WheelDrift(gt, WheelNoise(), left).relative_covariance(0, len(gt) - 1)[:2, :2]) < np.trace(
        drift.relative_covariance(0, len(gt) - 1)[:2, :2])
    assert builder._left_after(fit, None) is None


def test_fit_uses_the_offsets_that_views_measured_between_frames_apart() -> None:
    w = make_world(seed=4, laps=2)
    gt = w.frames.pose_gt
    biased = apply_calibration(gt, Calibration(0.06, 0.01))
    half = len(gt) // 2
    pairs = []
    for a in np.random.default_rng(1).choice(half, 400, replace=False):
        d = np.hypot(*(gt[half:, :2] - gt[a, :2]).T)
        b = int(np.argmin(np.where((d > 1.0) & (d < 2.0), d, np.inf))) + half
        if 1.0 < d[b - half] < 2.0:
            pairs.append((b, int(a)))
    assert len(pairs) >= 5
    pairs_arr = np.array(pairs)
    seen = relative(gt[pairs_arr[:, 1]], gt[pairs_arr[:, 0]])  # what the views measured: the true offsets
    fit = fit_calibration(biased, pairs_arr, seen, (0.05, 0.02), 0.3, 0.15)
    fixed = apply_calibration(biased, fit)
    err = np.hypot(*(fixed[:, :2] - gt[:, :2]).T).max()
    assert err < 0.1 * np.hypot(*(biased[:, :2] - gt[:, :2]).T).max()
    at_one_spot = apply_calibration(biased, fit_calibration(biased, pairs_arr, np.zeros((len(pairs), 3)),
                                                            (0.05, 0.02), 0.3, 0.15))
    assert np.hypot(*(at_one_spot[:, :2] - gt[:, :2]).T).max() > 2 * err


def _revisits(gt: np.ndarray, count: int, seed: int) -> np.ndarray:
    """Up to ``count`` (new, old) frame pairs of the second half revisiting the first at one spot."""
    half = len(gt) // 2
    pairs = []
    for a in np.random.default_rng(seed).choice(half, 400, replace=False):
        d = np.hypot(*(gt[half:, :2] - gt[a, :2]).T)
        b = int(np.argmin(d)) + half
        if d[b - half] < 0.05 and abs(np.angle(np.exp(1j * (gt[b, 2] - gt[a, 2])))) < 0.1:
            pairs.append((b, int(a)))
    return np.array(pairs[:count])


def test_a_closure_the_white_noise_leaves_uncertain_counts_less() -> None:
    """One closure's misfit comes from white odometry noise (a heading error its covariance allows): weighed by
    that covariance, the fit follows the other closures and finds the wheels' true error; unweighed, it bends
    the wheels to explain the noise."""
    w = make_world(seed=4, laps=2)
    gt = w.frames.pose_gt
    biased = apply_calibration(gt, Calibration(0.06, 0.01))
    pairs = _revisits(gt, 6, seed=0)
    assert len(pairs) == 6
    seen = np.zeros((len(pairs), 3))
    seen[0, 2] = 0.6  # that loop's odometry turned 0.6 rad more than the wheels' error explains
    white = np.zeros((len(pairs), 3, 3))
    white[0] = np.diag([1.0, 1.0, 0.6**2])
    truth = np.array(fit_calibration(biased, pairs, np.zeros_like(seen), (0.05, 0.02), 0.3, 0.15).as_tuple())
    plain = fit_calibration(biased, pairs, seen, (0.05, 0.02), 0.3, 0.15)
    weighed = fit_calibration(biased, pairs, seen, (0.05, 0.02), 0.3, 0.15, white)
    assert np.abs(np.array(weighed.as_tuple()) - truth).max() < 0.5 * np.abs(np.array(plain.as_tuple()) - truth).max()


def test_a_systematic_error_is_fitted_whatever_the_white_noise_weighing() -> None:
    w = make_world(seed=4, laps=2)
    gt = w.frames.pose_gt
    biased = apply_calibration(gt, Calibration(0.06, 0.01))
    pairs = _revisits(gt, 400, seed=0)
    drift = WheelDrift(biased, WheelNoise(0, 0, 0, 0.012, 0.014, 0.008))  # the realistic white spreads
    white = np.array([drift.white_covariance(int(old), int(new)) for new, old in pairs])
    fit = fit_calibration(biased, pairs, np.zeros((len(pairs), 3)), (0.05, 0.02), 0.3, 0.15, white)
    fixed = apply_calibration(biased, fit)
    assert np.hypot(*(fixed[:, :2] - gt[:, :2]).T).max() < 0.2 * np.hypot(*(biased[:, :2] - gt[:, :2]).T).max()
    with pytest.raises(ShapeError):
        fit_calibration(biased, pairs, np.zeros((len(pairs), 3)), (0.05, 0.02), 0.3, 0.15, white[:1])


@pytest.mark.parametrize("seed", [0, 1])
def test_correct_closures_undo_a_systematic_drift(seed: int) -> None:
    """Wheel-base and curvature errors: without calibration the closures leave most of the drift."""
    w = make_world(seed=seed, laps=2)
    biased = apply_calibration(w.frames.pose_gt, Calibration(0.06, 0.01))
    inputs = dataclasses.replace(w.inputs(PoseFrame.ODOMETRY), poses=biased)
    result = build_graph(inputs, GraphConfig())
    ev = evaluate_map(result.graph, result.decisions, result.trajectory, w.seg_start, w.seg_end, w.seg_rep,
                      w.frames.room)
    assert result.calibration is not None
    assert ev.lc_precision == 1.0
    assert ev.ate_opt_m <= 0.5 * ev.ate_raw_m
    np.testing.assert_array_equal(result.trajectory.odom, biased)  # raw stays raw
    plain = build_graph(inputs, GraphConfig(calibrate_odometry=False))
    assert plain.calibration is None


def test_calibration_is_skipped_with_ground_truth_poses() -> None:
    w = make_world(seed=0, laps=2)
    assert build_graph(w.inputs(PoseFrame.GT), GraphConfig()).calibration is None


def test_bad_calibration_settings_are_refused() -> None:
    with pytest.raises(ConfigError):
        GraphConfig(calibration_min_loops=0)
    with pytest.raises(ConfigError):
        GraphConfig(calibration_sigma=(0.3, 0.0))


def test_a_calibration_whose_closures_the_rebuilt_map_loses_is_dropped(monkeypatch: pytest.MonkeyPatch) -> None:
    """The calibrated odometry is kept only where its map still closes the loops the calibration came from."""
    w = make_world(seed=0, laps=2)
    biased = apply_calibration(w.frames.pose_gt, Calibration(0.06, 0.01))
    inputs = dataclasses.replace(w.inputs(PoseFrame.ODOMETRY), poses=biased)
    kept = build_graph(inputs, GraphConfig())
    assert kept.calibration is not None and kept.loop_closures >= 2
    assert kept.calibration_note.startswith("applied: turns × 0.94")
    real = builder._build_once

    def losing(inp: GraphInputs, config: GraphConfig, report: ProgressFn, note: str = ""
               ) -> tuple[BuildResult, builder._Builder]:
        result, state = real(inp, config, report, note)
        return (dataclasses.replace(result, loop_closures=0), state) if note else (result, state)

    monkeypatch.setattr(builder, "_build_once", losing)
    dropped = build_graph(inputs, GraphConfig())
    assert dropped.calibration is None
    assert dropped.calibration_note.startswith("dropped: ") and "closed 0 loop(s), 2 needed" in dropped.calibration_note
    np.testing.assert_array_equal(dropped.trajectory.odom, biased)


def test_the_calibration_says_why_it_was_not_fitted_or_refused() -> None:
    w = make_world(seed=0, laps=2)
    biased = apply_calibration(w.frames.pose_gt, Calibration(0.06, 0.01))
    inputs = dataclasses.replace(w.inputs(PoseFrame.ODOMETRY), poses=biased)
    few = build_graph(inputs, GraphConfig(calibration_min_loops=999))
    assert few.calibration is None and few.calibration_note.startswith("not fitted: ")
    assert "999 needed" in few.calibration_note
    tight = build_graph(inputs, GraphConfig(calibration_max=(1e-4, 1e-5)))
    assert tight.calibration is None and tight.calibration_note.startswith("refused: ")
    assert build_graph(inputs, GraphConfig(calibrate_odometry=False)).calibration_note == ""
    assert build_graph(w.inputs(PoseFrame.GT), GraphConfig()).calibration_note == ""
