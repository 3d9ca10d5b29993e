"""Configuration, inputs and result of the online map builder (:mod:`vtslam_cli.core.mapping.graph_build`)."""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Callable, Sequence

import numpy as np

from vtslam_cli.core.mapping.graph import Decision, Graph, PoseFrame, Trajectory
from vtslam_cli.core.mapping.pose_graph import RobustKernel, Solver
from vtslam_cli.core.mapping.view_pose import ViewPose
from vtslam_cli.core.simulation.odometry import OdometryNoise
from vtslam_cli.errors import ConfigError, ShapeError


class Evidence(str, enum.Enum):
    """What a new place is compared on for a loop closure."""

    AUTO = "auto"  # frames where the images measure each closure (views, or a panorama's compass), else segments
    FRAMES = "frames"  # evidence frames of every older segment nearby, same-facing, sequence similarity
    SEGMENTS = "segments"  # keyframes of the places whose visits lie within the gate

    def resolved(self, measured_from_images: bool) -> Evidence:
        """The evidence a build uses, ``auto`` decided by whether the images measure its closures."""
        if self is Evidence.AUTO:
            return Evidence.FRAMES if measured_from_images else Evidence.SEGMENTS
        return self


class LoopHeading(str, enum.Enum):
    """Where a loop factor's heading difference between the matched frames comes from."""

    AUTO = "auto"  # panorama when the recording's images are 360° panoramas, else odometry
    ODOMETRY = "odometry"  # the matched frames faced the same way (a forward camera sees a place again so)
    PANORAMA = "panorama"  # measured from the two panoramas (visual compass)
    VIEWS = "views"  # heading and offset measured from two perspective views (planar motion, floor scale)


class PoseSource(str, enum.Enum):
    """Which poses the map is built from."""

    AUTO = "auto"  # odometry when the recording has it, else ground truth
    ODOMETRY = "odometry"
    GT = "gt"


@dataclasses.dataclass(frozen=True)
class GraphConfig:
    """Hyperparameters of ``vtslam build-graph`` (section ``graph`` of configs/default.yaml)."""

    fusion_distance_m: float = 3.5
    rewire_distance_loop_m: float = 3.0
    rewire_distance_m: float = 2.5
    passing_close_m: float = 0.7
    rewire_max_detour: float = 1.2
    link_max_sigma_m: float | None = 0.9
    poses: PoseSource = PoseSource.AUTO
    odometry_alpha: tuple[float, float, float, float] = (0.025, 0.005, 0.01, 0.0025)
    gate_chi2: float = 9.21
    place_sigma_m: float = 1.0
    max_gate_radius_m: float = 10.0
    min_similarity: float = 0.92
    min_margin: float = 0.02
    rival_distance_m: float = 2.0
    min_revisit_path_m: float = 3.0
    return_path_ratio: float | None = 3.0
    same_place_m: float = 0.5
    same_path_share: float = 0.7
    revisit_max_sigma_m: float | None = 0.5
    revisit_radius_m: float = 0.5
    position_scale_m: float = 1.0
    loop_sigma_m: float = 0.7
    loop_sigma_rad: float = 0.35
    pair_loop_sigma_m: float | None = 0.2
    pair_loop_sigma_rad: float = 0.15
    robust_kernel: RobustKernel = RobustKernel.CAUCHY
    robust_k: float = 1.0
    min_loop_weight: float = 0.3
    gt_sigma_m: float = 0.05
    gt_sigma_rad: float = 0.02
    solver: Solver = Solver.WINDOW
    window_segments: int = 60
    evidence: Evidence = Evidence.AUTO
    evidence_gate_m: float = 1.5
    evidence_spacing_m: float = 0.3
    evidence_max_dtheta_rad: float = 0.8
    sequence_frames: int = 11
    sequence_stride_frames: int = 2
    frame_min_similarity: float = 0.7
    fuse_min_place_similarity: float | None = 0.93
    pair_tolerance: float = 0.0
    pair_search_m: float = 3.0
    loop_heading: LoopHeading = LoopHeading.AUTO
    min_compass_agreement: float = 0.36
    compass_min_matches: int = 10
    min_view_inliers: int = 30
    min_view_inliers_drifted: int = 56
    view_candidates: int = 5
    view_pairs: int = 4
    view_pair_max_sigma_m: float = 2.0
    view_revisit_m: float = 1.5
    view_retry_spacing_m: float = 0.5
    view_odometry_chi2: float = 13.8
    view_odometry_noise: OdometryNoise | None = None
    view_sigma_m: float = 0.2
    camera_hfov_deg: float | None = None
    camera_height_m: float | None = None
    calibrate_odometry: bool = True
    calibration_min_loops: int = 2
    calibration_min_view_loops: int = 1
    calibration_prior: tuple[float, float] = (0.05, 0.02)
    calibration_max: tuple[float, float] = (0.2, 0.05)
    calibration_sigma: tuple[float, float] = (0.3, 0.15)

    # complexity: one independent range check per field, read top to bottom like the YAML section
    def __post_init__(self) -> None:  # noqa: C901
        positive = ("fusion_distance_m", "gate_chi2", "place_sigma_m", "max_gate_radius_m", "position_scale_m",
                    "loop_sigma_m", "loop_sigma_rad", "robust_k", "gt_sigma_m", "gt_sigma_rad")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"graph.{name} must be > 0, got {getattr(self, name)}")
        for name in ("rewire_distance_loop_m", "rewire_distance_m", "passing_close_m", "rival_distance_m",
                     "min_revisit_path_m", "same_place_m", "revisit_radius_m"):
            if getattr(self, name) < 0:
                raise ConfigError(f"graph.{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.same_path_share <= 1.0:
            raise ConfigError(f"graph.same_path_share must lie in [0, 1], got {self.same_path_share}")
        if self.pair_loop_sigma_m is not None and not (self.pair_loop_sigma_m > 0 and self.pair_loop_sigma_rad > 0):
            raise ConfigError(f"graph.pair_loop_sigma_m and pair_loop_sigma_rad must be > 0 (or the first null), got "
                              f"{self.pair_loop_sigma_m} and {self.pair_loop_sigma_rad}")
        if self.revisit_max_sigma_m is not None and not self.revisit_max_sigma_m > 0:
            raise ConfigError(f"graph.revisit_max_sigma_m must be > 0 or null, got {self.revisit_max_sigma_m}")
        if self.evidence_gate_m <= 0 or self.evidence_spacing_m <= 0 or not 0 < self.evidence_max_dtheta_rad <= math.pi:
            raise ConfigError(f"graph.evidence_gate_m and evidence_spacing_m must be > 0, evidence_max_dtheta_rad in "
                             f"(0, π], got {self.evidence_gate_m}, {self.evidence_spacing_m}, "
                             f"{self.evidence_max_dtheta_rad}")
        if self.sequence_frames < 1 or self.sequence_frames % 2 == 0 or self.sequence_stride_frames < 1:
            raise ConfigError(f"graph.sequence_frames must be odd and >= 1, sequence_stride_frames >= 1, got "
                             f"{self.sequence_frames}, {self.sequence_stride_frames}")
        if self.pair_tolerance < 0 or self.pair_search_m < 0:
            raise ConfigError(f"graph.pair_tolerance and pair_search_m must be >= 0, got {self.pair_tolerance}, "
                             f"{self.pair_search_m}")
        if not -1.0 <= self.min_compass_agreement <= 1.0:
            raise ConfigError(f"graph.min_compass_agreement must be within [-1, 1], got {self.min_compass_agreement}")
        if self.compass_min_matches < 0:
            raise ConfigError(f"graph.compass_min_matches must be >= 0, got {self.compass_min_matches}")
        if self.view_candidates < 1 or self.view_pairs < 1 or not self.view_revisit_m > 0:
            raise ConfigError(f"graph.view_candidates and view_pairs must be >= 1 and view_revisit_m > 0, got "
                             f"{self.view_candidates}, {self.view_pairs}, {self.view_revisit_m}")
        if not self.view_pair_max_sigma_m > 0:
            raise ConfigError(f"graph.view_pair_max_sigma_m must be > 0, got {self.view_pair_max_sigma_m}")
        if self.view_odometry_chi2 < 0 or not self.view_sigma_m > 0 or self.view_retry_spacing_m < 0:
            raise ConfigError(f"graph.view_odometry_chi2 and view_retry_spacing_m must be >= 0 and view_sigma_m > 0, "
                             f"got {self.view_odometry_chi2}, {self.view_retry_spacing_m}, {self.view_sigma_m}")
        hfov_ok = self.camera_hfov_deg is None or 10.0 <= self.camera_hfov_deg <= 170.0
        height_ok = self.camera_height_m is None or self.camera_height_m > 0
        if self.min_view_inliers < 8 or not hfov_ok or not height_ok:
            raise ConfigError(f"graph.min_view_inliers must be >= 8, camera_hfov_deg within [10, 170] and "
                             f"camera_height_m > 0 (or null), got {self.min_view_inliers}, {self.camera_hfov_deg}, "
                             f"{self.camera_height_m}")
        if self.min_view_inliers_drifted < self.min_view_inliers:
            raise ConfigError(f"graph.min_view_inliers_drifted must be >= min_view_inliers ({self.min_view_inliers}), "
                             f"got {self.min_view_inliers_drifted}")
        if self.window_segments < 2:
            raise ConfigError(f"graph.window_segments must be >= 2, got {self.window_segments}")
        if self.return_path_ratio is not None and not self.return_path_ratio >= 1:
            raise ConfigError(f"graph.return_path_ratio must be >= 1 or null, got {self.return_path_ratio}")
        if self.link_max_sigma_m is not None and not self.link_max_sigma_m > 0:
            raise ConfigError(f"graph.link_max_sigma_m must be > 0 or null, got {self.link_max_sigma_m}")
        if self.rewire_max_detour < 1.0:
            raise ConfigError(f"graph.rewire_max_detour must be >= 1, got {self.rewire_max_detour}")
        if len(self.odometry_alpha) != 4 or any(a < 0 for a in self.odometry_alpha):
            raise ConfigError(f"graph.odometry_alpha must be four numbers >= 0, got {self.odometry_alpha}")
        self._check_calibration()
        self._check_fusion()

    def _check_fusion(self) -> None:
        fuse = self.fuse_min_place_similarity
        if fuse is not None and not -1.0 <= fuse <= 1.0:
            raise ConfigError(f"graph.fuse_min_place_similarity must be within [-1, 1] or null, got {fuse}")

    def _check_calibration(self) -> None:
        if self.calibration_min_loops < 1 or self.calibration_min_view_loops < 1:
            raise ConfigError(f"graph.calibration_min_loops and calibration_min_view_loops must be >= 1, got "
                             f"{self.calibration_min_loops}, {self.calibration_min_view_loops}")
        for name, count in (("calibration_prior", 2), ("calibration_max", 2), ("calibration_sigma", 2)):
            if len(getattr(self, name)) != count or not all(v > 0 for v in getattr(self, name)):
                raise ConfigError(f"graph.{name} must be {count} numbers > 0, got {getattr(self, name)}")


@dataclasses.dataclass(frozen=True)
class GraphInputs:
    """What the builder needs, as arrays over the N frames and S segments of one recording."""

    poses: np.ndarray  # (N, 3) raw poses (odometry or ground truth), x_m, y_m, theta_rad
    pose_frame: PoseFrame  # ODOMETRY or GT: which poses ``poses`` are
    descriptors: np.ndarray  # (N, D) float32 L2-normalised, one per frame
    seg_start: np.ndarray  # (S,) int64 first frame of each segment
    seg_end: np.ndarray  # (S,) int64 last frame (inclusive)
    seg_representative: np.ndarray  # (S,) int64
    seg_keyframes: tuple[np.ndarray, ...]  # (S,) int64 arrays of keyframes
    image_name: Sequence[str] = ()  # (N,) or empty
    gt: np.ndarray | None = None  # (N, 3) ground truth in the trajectory frame, NaN if unknown
    room: Sequence[str | None] = ()  # (N,) or empty
    category: Sequence[str | None] = ()  # (N,) or empty
    sequence: str = ""
    #: the odometry's noise level where it is known (the simulator's): how far apart two of its frames may
    #: really be; None: a real robot's (``realistic``)
    odometry_noise: OdometryNoise | None = None
    #: (3, 3) covariance of the wheel scale, base and curvature errors left in ``poses`` where a calibration
    #: corrected them (the second pass of :func:`build_graph`); None: the noise level's own spreads
    odometry_systematic_cov: np.ndarray | None = None
    #: compass(a, b) of frames a, b: (heading of a's view minus b's in rad, agreement in [−1, 1] of the two
    #: images at that turn), measured from the images; None: the frames a loop factor ties faced the
    #: same way. Asked once per loop-closure attempt.
    compass: Callable[[int, int], tuple[float, float]] | None = None
    #: view_pose(a, b) of frames a, b: where a's camera stood in b's frame, measured from the two
    #: perspective images (:func:`vtslam_cli.core.mapping.view_pose.relative_view_pose`), None without the
    #: evidence; None: no such measurement. Asked once or twice per loop-closure attempt.
    view_pose: Callable[[int, int], ViewPose | None] | None = None

    # complexity: one independent shape check per input array, each with its own message
    def __post_init__(self) -> None:  # noqa: C901
        n = len(self.poses)
        if np.shape(self.poses) != (n, 3) or not np.all(np.isfinite(self.poses)):
            raise ShapeError(f"poses must be finite (N, 3), got {np.shape(self.poses)}")
        if np.ndim(self.descriptors) != 2 or len(self.descriptors) != n:
            raise ShapeError(f"descriptors must be ({n}, D), got {np.shape(self.descriptors)}")
        s = len(self.seg_start)
        for name in ("seg_end", "seg_representative", "seg_keyframes"):
            if len(getattr(self, name)) != s:
                raise ShapeError(f"{name} has {len(getattr(self, name))} entries, expected {s} segments")
        if s == 0:
            raise ShapeError("there are no segments to build a graph from")
        start, end, rep = (np.asarray(a, dtype=np.int64) for a in (self.seg_start, self.seg_end,
                                                                     self.seg_representative))
        if np.any(start > end) or np.any(rep < start) or np.any(rep > end) or start.min() < 0 or end.max() >= n:
            raise ShapeError(f"segments must satisfy 0 <= start <= representative <= end < {n}")
        if s > 1 and np.any(np.diff(start) <= 0):
            raise ShapeError("segments must be in time order")
        for k, kf in enumerate(self.seg_keyframes):
            kf = np.asarray(kf)
            if len(kf) == 0 or kf.min() < start[k] or kf.max() > end[k]:
                raise ShapeError(f"segment {k}: keyframes must be non-empty and inside [{start[k]}, {end[k]}]")
        for name in ("image_name", "room", "category"):
            if len(getattr(self, name)) not in (0, n):
                raise ShapeError(f"{name} has {len(getattr(self, name))} entries, expected 0 or {n}")
        if self.gt is not None and np.shape(self.gt) != (n, 3):
            raise ShapeError(f"gt must be ({n}, 3), got {np.shape(self.gt)}")
        if self.odometry_systematic_cov is not None and np.shape(self.odometry_systematic_cov) != (3, 3):
            raise ShapeError(f"odometry_systematic_cov must be (3, 3), got {np.shape(self.odometry_systematic_cov)}")
        if self.compass is not None and self.view_pose is not None:
            raise ShapeError("a build measures its loops with the panoramas' compass or with views, not both")


@dataclasses.dataclass(frozen=True)
class BuildResult:
    """The map, the decision log and the per-frame trajectory, plus headline counts."""

    graph: Graph
    decisions: list[Decision]
    trajectory: Trajectory
    segment_node: np.ndarray  # (S,) node id of each segment
    segment_pose_raw: np.ndarray  # (S, 3) representative poses before optimisation
    segment_pose_opt: np.ndarray  # (S, 3) after optimisation
    loop_weights: np.ndarray  # (L,) robust weight of each loop factor at the solution
    loop_closures: int  # accepted: by the views (a factor each, ``loop_weights``) and by geometry (none)
    #: systematic odometry error (wheel base, curvature rad/m) the map was rebuilt without; None: not rebuilt
    calibration: tuple[float, float] | None = None
    #: what became of the self-calibration and why: applied, not fitted, refused or dropped ("" where it is off
    #: or the poses are ground truth)
    calibration_note: str = ""
