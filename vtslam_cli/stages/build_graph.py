"""Stage ``build-graph``: frames + descriptors + segments of a run folder → the topological map.

Reads ``RUN/frames.parquet``, ``RUN/descriptors.npz`` and ``RUN/segments.parquet``; writes
``nodes.parquet``, ``edges.parquet``, ``node_descriptors.npz``, ``decisions.parquet`` and
``trajectory.parquet`` with ``extra.pose_frame`` = ``odometry`` or ``gt``. The map's evaluation
(``vtslam evaluate map``) is :mod:`vtslam_cli.stages.evaluate_map`, the per-node explanation (``vtslam
explain``) :mod:`vtslam_cli.stages.explain`.

With 360° panoramas (``graph.loop_heading``: ``auto`` finds them in the simulator's manifest or the
encoder's name) the builder asks the heading difference of each pair of frames a loop factor ties; the
stage answers from the two images by the visual compass (:mod:`vtslam_cli.core.mapping.panorama`), reading
only the frames asked (a few dozen per run) and each once. With ``graph.loop_heading: views`` (perspective
images) it answers where the newer frame's camera stood seen from the older one's, from the two views'
geometry scaled by the camera's height (:mod:`vtslam_cli.core.mapping.view_pose`): the camera is the one the
simulator recorded, else ``graph.camera_hfov_deg`` and ``graph.camera_height_m`` at the images' size.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from vtslam_cli.core.frames import Frames
from vtslam_cli.core.mapping.graph import PoseFrame
from vtslam_cli.core.mapping.graph_build import GraphConfig, GraphInputs, LoopHeading, PoseSource, build_graph
from vtslam_cli.core.mapping.odometry_noise import fit_motion_alpha
from vtslam_cli.core.mapping.panorama import PANORAMA_ENCODER, column_signature, compass, feature_yaw
from vtslam_cli.core.mapping.view_pose import ViewPose, relative_view_pose
from vtslam_cli.core.memory import build_graph_peak_bytes
from vtslam_cli.core.progress import ProgressFn
from vtslam_cli.core.result import Result, Section, stage_title
from vtslam_cli.core.simulation.odometry import OdometryNoise
from vtslam_cli.core.simulation.world import Camera
from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.artefacts import Manifest, check_lineage, locks_output, read_manifest
from vtslam_cli.io.descriptors import read_frame_descriptors
from vtslam_cli.io.frames_table import read_frames
from vtslam_cli.io.graph_store import (
    GraphPaths,
    graph_is_fresh,
    read_graph_manifest,
    write_graph,
)
from vtslam_cli.io.images import read_image_bgr
from vtslam_cli.io.resources import check_memory
from vtslam_cli.io.schemas import DECISIONS, DESCRIPTORS, EDGES, FRAMES, NODE_DESCRIPTORS, NODES, SEGMENTS, TRAJECTORY
from vtslam_cli.io.segments_table import read_segments
from vtslam_cli.io.simulated import GROUNDTRUTH
from vtslam_cli.models.orb import ViewFeatures, match_features, view_features

__all__ = [
    "STAGE",
    "BuildGraphOutputs",
    "image_compass",
    "recording_is_panoramic",
    "resolve_loop_heading",
    "resolve_pose_source",
    "run",
]

STAGE = "build-graph"


@dataclasses.dataclass(frozen=True)
class BuildGraphOutputs:
    """Where the graph went and what it holds."""

    paths: GraphPaths
    pose_frame: PoseFrame
    segments: int
    nodes: int
    edges: int
    loop_closures: int
    skipped: bool
    calibration_note: str = ""  # what became of the odometry self-calibration ("" where it is off)
    calibrated: bool = False  # the map was rebuilt from self-calibrated odometry

    def as_result(self, run_dir: Path) -> Result:
        """``vtslam build-graph``'s report on ``run_dir``: poses, segments, nodes, edges, loop closures, and
        what became of the odometry's self-calibration."""
        columns = ("poses", "segments", "nodes", "edges", "loop closures")
        row = (self.pose_frame.value, str(self.segments), str(self.nodes), str(self.edges), str(self.loop_closures))
        payload = {"run": str(run_dir), "pose_frame": self.pose_frame.value, "segments": self.segments,
                   "nodes": self.nodes, "edges": self.edges, "loop_closures": self.loop_closures,
                   "skipped": self.skipped, "odometry_calibration_note": self.calibration_note}
        notes = (f"odometry calibration {self.calibration_note}",) if self.calibration_note else ()
        return Result(payload, (Section(stage_title(f"build-graph {run_dir}", self.skipped), columns, (row,),
                                        right=columns, notes=notes),))


def resolve_pose_source(source: PoseSource, frames: Frames) -> PoseFrame:
    """The pose frame a build uses: ``auto`` picks odometry when the recording has it."""
    broken_odometry = np.isfinite(frames.pose_odom).any() and not frames.has_odometry
    if broken_odometry and source is not PoseSource.GT:
        raise InputError("the recording's odometry is not finite at every frame; fix odom_scans/odom.tdf")
    if source is PoseSource.AUTO:
        if frames.has_odometry:
            return PoseFrame.ODOMETRY
        if frames.has_gt:
            return PoseFrame.GT
        raise InputError("the frames table has neither odometry nor ground-truth poses; cannot place nodes")
    if source is PoseSource.ODOMETRY and not frames.has_odometry:
        raise InputError("the recording has no odometry (odom_scans/odom.tdf); use --poses gt")
    if source is PoseSource.GT and not frames.has_gt:
        raise InputError("the recording has no ground-truth poses; use --poses odometry")
    return PoseFrame.ODOMETRY if source is PoseSource.ODOMETRY else PoseFrame.GT


#: graph keys that only the panoramas' compass reads (left out of every other manifest)
_COMPASS_KEYS = ("min_compass_agreement", "compass_min_matches")
#: graph keys that only panoramic builds read (left out of forward-camera manifests)
_PANORAMA_KEYS = ("loop_heading", *_COMPASS_KEYS)
#: graph keys that only builds measuring loops from perspective views read (left out of other manifests)
_VIEW_KEYS = ("min_view_inliers", "min_view_inliers_drifted", "view_candidates", "view_pairs",
              "view_pair_max_sigma_m", "view_revisit_m", "view_retry_spacing_m", "view_odometry_chi2",
              "view_odometry_noise", "view_sigma_m", "camera_hfov_deg", "camera_height_m", "calibration_min_view_loops")


def recording_is_panoramic(frames_manifest: Manifest, desc_manifest: Manifest) -> bool:
    """True when the recording's images are 360° panoramas.

    The simulator records its projection (``groundtruth/frames.parquet``'s manifest); a recording it
    did not write is taken as panoramic when it was embedded with the panorama encoder.
    """
    simulated = simulated_config(frames_manifest)
    if simulated is not None:
        return simulated.get("projection") == "panoramic"
    return desc_manifest.extra.get("encoder_name") == PANORAMA_ENCODER


def simulated_config(frames_manifest: Manifest) -> dict[str, Any] | None:
    """The ``simulate`` configuration a recording was rendered with, None for a recording it did not write."""
    root = frames_manifest.extra.get("dataset_root")
    if not root or not (Path(root) / GROUNDTRUTH).is_file():
        return None
    try:
        simulated = read_manifest(Path(root) / GROUNDTRUTH)
    except ArtefactError:
        return None
    return dict(simulated.config) if simulated.stage == "simulate" else None


def resolve_loop_heading(heading: LoopHeading, frames: Frames, panoramic: bool, camera_known: bool = False
                         ) -> LoopHeading:
    """The heading rule a build uses: ``auto`` measures it from the images where they can, the compass of
    panoramic recordings or the two views of a perspective camera whose field of view and height are known
    (the simulator's, or ``camera_hfov_deg`` and ``camera_height_m``); else the odometry's.
    """
    if heading is LoopHeading.AUTO:
        if not frames.has_images:
            return LoopHeading.ODOMETRY
        if panoramic:
            return LoopHeading.PANORAMA
        return LoopHeading.VIEWS if camera_known else LoopHeading.ODOMETRY
    if heading in (LoopHeading.PANORAMA, LoopHeading.VIEWS) and not frames.has_images:
        raise InputError(f"graph.loop_heading {heading.value} needs the recording's images (the frames table has "
                         "none)")
    if heading is LoopHeading.VIEWS and panoramic:
        raise InputError("graph.loop_heading views needs perspective images; this recording's are 360° panoramas "
                         "(use panorama)")
    if heading is LoopHeading.VIEWS and not camera_known:
        raise InputError("graph.loop_heading views needs the camera: set graph.camera_hfov_deg and "
                         "graph.camera_height_m (the recording does not say)")
    return heading


def recording_camera(frames_manifest: Manifest, frames: Frames, conf: GraphConfig) -> Camera | None:
    """The perspective camera of a recording: the simulator's, else ``conf``'s at the first image's size;
    None where neither says (or the recording has no images)."""
    sim = simulated_config(frames_manifest)
    if sim is not None:
        return Camera(int(sim["width"]), int(sim["height"]), float(sim["hfov_deg"]), float(sim["camera_height_m"]))
    first = next((p for p in frames.image_path if p), None)
    if conf.camera_hfov_deg is None or conf.camera_height_m is None or first is None:
        return None
    height, width = read_image_bgr(first).shape[:2]
    return Camera(width, height, conf.camera_hfov_deg, conf.camera_height_m)


def recording_odometry_noise(frames_manifest: Manifest, conf: GraphConfig) -> OdometryNoise:
    """The noise level of a recording's odometry: ``conf``'s, else the simulator's, else a real robot's."""
    if conf.view_odometry_noise is not None:
        return conf.view_odometry_noise
    return simulated_odometry_noise(frames_manifest) or OdometryNoise.REALISTIC


def simulated_odometry_noise(frames_manifest: Manifest) -> OdometryNoise | None:
    """The noise level ``vtslam simulate`` gave a recording's odometry, as the frames stage recorded it (else as
    the simulator's configuration says now); None for a recording it did not make."""
    recorded = frames_manifest.extra.get("odometry")
    level = recorded.get("noise") if isinstance(recorded, dict) else None
    if level is None:
        sim = simulated_config(frames_manifest)
        level = None if sim is None else sim.get("odometry_noise")
    return OdometryNoise(level) if level in {n.value for n in OdometryNoise} else None


def manifest_config(conf: GraphConfig, pose_frame: PoseFrame, heading: LoopHeading) -> dict[str, Any]:
    """The configuration a map's manifest records: the keys its build read, with the sources resolved.

    Manifests of forward-camera maps stay as they were before panoramas and views were measured, and those
    of builds that fuse every closure as they were before ties.
    """
    config: dict[str, Any] = {**dataclasses.asdict(conf), "poses": pose_frame.value, "loop_heading": heading.value}
    if heading is LoopHeading.ODOMETRY:
        for key in _PANORAMA_KEYS:
            config.pop(key)
    elif heading is LoopHeading.VIEWS:
        for key in _COMPASS_KEYS:
            config.pop(key)
    if heading is not LoopHeading.VIEWS:
        for key in _VIEW_KEYS:
            config.pop(key)
    if conf.fuse_min_place_similarity is None:
        config.pop("fuse_min_place_similarity")
    return config


def image_view_pose(image_path: list[str | None], camera: Camera, min_matches: int = 8
                    ) -> Callable[[int, int], ViewPose | None]:
    """``view_pose(a, b)``: where frame ``a``'s camera stood seen from frame ``b``'s, from the two images
    (:func:`vtslam_cli.core.mapping.view_pose.relative_view_pose`); None below ``min_matches`` matches.

    Each image is read once, when first asked, and kept as its ORB features (at most 1,500 × 48 bytes).
    """

    @functools.cache
    def features(frame: int) -> ViewFeatures:
        gray = cv2.cvtColor(read_image_bgr(image_path[frame]), cv2.COLOR_BGR2GRAY)  # type: ignore[arg-type]
        return view_features(gray)

    def view_pose(a: int, b: int) -> ViewPose | None:
        return relative_view_pose(*match_features(features(b), features(a)), camera, min_matches)

    return view_pose


def image_compass(image_path: list[str | None], min_matches: int = 0) -> Callable[[int, int], tuple[float, float]]:
    """``yaw(a, b)``: heading (rad) of panorama ``a``'s view minus ``b``'s (frame indices) and the two
    images' agreement at that turn (:func:`vtslam_cli.core.mapping.panorama.compass`).

    With ``min_matches`` > 0 the heading is the turn that the panoramas' matched ORB features agree on
    (:func:`vtslam_cli.core.mapping.panorama.feature_yaw`) wherever at least that many agree, else the
    column profiles' turn; the agreement is always the profiles'. Each image is read once, when first
    asked, and kept as its column signature (3·3 × W float32) and its features.
    """

    @functools.cache
    def image(frame: int) -> tuple[np.ndarray, ViewFeatures | None, int]:
        bgr = read_image_bgr(image_path[frame])  # type: ignore[arg-type]
        features = view_features(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)) if min_matches > 0 else None
        return column_signature(bgr), features, bgr.shape[1]

    def yaw(a: int, b: int) -> tuple[float, float]:
        (sig_a, feat_a, width), (sig_b, feat_b, _) = image(a), image(b)
        turn, agreement = compass(sig_a, sig_b)
        if feat_a is not None and feat_b is not None:
            uv_old, uv_new = match_features(feat_b, feat_a)
            measured, agreeing = feature_yaw(uv_new, uv_old, width)
            if agreeing >= min_matches:
                turn = measured
        return turn, agreement

    return yaw


@locks_output("out_dir", "run_dir")
def run(
    conf: GraphConfig,
    run_dir: Path,
    out_dir: Path | None = None,
    *,
    overwrite: bool = False,
    progress: ProgressFn | None = None,
) -> BuildGraphOutputs:
    """Build the graph of ``run_dir`` into ``out_dir`` (default: the same folder); skip when up to date."""
    run_dir = Path(run_dir)
    out_dir = run_dir if out_dir is None else Path(out_dir)
    if not run_dir.is_dir():
        raise InputError(f"{run_dir}: run folder not found")
    frames, frames_manifest = read_frames(run_dir)
    segments, segments_manifest = read_segments(run_dir)
    # the descriptors themselves are loaded only when a build is needed
    desc_manifest = read_manifest(DESCRIPTORS.path(run_dir), DESCRIPTORS.name, DESCRIPTORS.schema_version)
    check_lineage({FRAMES.name: frames_manifest, DESCRIPTORS.name: desc_manifest, SEGMENTS.name: segments_manifest})
    pose_frame = resolve_pose_source(conf.poses, frames)
    if pose_frame is PoseFrame.ODOMETRY and frames.odom_variance is not None:  # the odometry's own covariance
        conf = dataclasses.replace(conf, odometry_alpha=fit_motion_alpha(frames.pose_odom, frames.odom_variance)
                                   or conf.odometry_alpha)
    panoramic = recording_is_panoramic(frames_manifest, desc_manifest)
    views = conf.loop_heading in (LoopHeading.AUTO, LoopHeading.VIEWS) and not panoramic and frames.has_images
    camera = recording_camera(frames_manifest, frames, conf) if views else None
    heading = resolve_loop_heading(conf.loop_heading, frames, panoramic, camera is not None)
    if camera is not None:  # the camera the offsets were measured with, wherever it came from, and the odometry
        conf = dataclasses.replace(conf, camera_hfov_deg=camera.hfov_deg, camera_height_m=camera.height_m,
                                   view_odometry_noise=recording_odometry_noise(frames_manifest, conf))
    else:  # a views key, left out of this build's manifest: it must not act unrecorded
        conf = dataclasses.replace(conf, view_odometry_noise=None)
    conf = dataclasses.replace(conf, evidence=conf.evidence.resolved(heading in (LoopHeading.PANORAMA,
                                                                                 LoopHeading.VIEWS)))
    config = manifest_config(conf, pose_frame, heading)
    inputs = {FRAMES.name: frames_manifest.sha256, DESCRIPTORS.name: desc_manifest.sha256,
              SEGMENTS.name: segments_manifest.sha256}
    if not overwrite and graph_is_fresh(out_dir, config, inputs):
        manifest = read_graph_manifest(out_dir)
        paths = GraphPaths(NODES.path(out_dir), EDGES.path(out_dir), NODE_DESCRIPTORS.path(out_dir),
                           DECISIONS.path(out_dir), TRAJECTORY.path(out_dir))
        return BuildGraphOutputs(paths, pose_frame, len(segments), int(manifest.extra.get("nodes", 0)),
                                 int(manifest.extra.get("edges", 0)), int(manifest.extra.get("loop_closures", 0)),
                                 skipped=True,
                                 calibration_note=str(manifest.extra.get("odometry_calibration_note") or ""),
                                 calibrated=manifest.extra.get("odometry_calibration") is not None)
    check_memory(build_graph_peak_bytes(len(frames), int(desc_manifest.extra.get("dim", 0)), len(segments)),
                 f"vtslam build-graph ({len(frames)} frames)", "build the map of a shorter recording")
    descriptors = read_frame_descriptors(run_dir, len(frames))
    poses = frames.pose_odom if pose_frame is PoseFrame.ODOMETRY else frames.pose_gt
    try:
        graph_inputs = GraphInputs(
            poses=poses, pose_frame=pose_frame, descriptors=descriptors, seg_start=segments.start,
            seg_end=segments.end, seg_representative=segments.representative, seg_keyframes=segments.keyframes,
            image_name=frames.image_name, gt=frames.pose_gt, room=frames.room, category=frames.category,
            sequence=frames.sequence, odometry_noise=simulated_odometry_noise(frames_manifest),
            compass=image_compass(frames.image_path, conf.compass_min_matches)
            if heading is LoopHeading.PANORAMA else None,
            view_pose=None if camera is None else image_view_pose(frames.image_path, camera, conf.min_view_inliers),
        )
    except ValueError as exc:
        raise ArtefactError(f"{SEGMENTS.path(run_dir)} does not fit the frames table: {exc}") from None
    result = build_graph(graph_inputs, conf, progress)
    paths = write_graph(
        out_dir, result.graph, stage=STAGE, config=config, inputs=inputs, decisions=result.decisions,
        trajectory=result.trajectory,
        extra={"floorplan": frames_manifest.extra.get("floorplan"), "loop_closures": result.loop_closures,
               "segments": len(segments), "run_dir": str(run_dir.resolve()),
               "odometry": frames_manifest.extra.get("odometry"),
               "odometry_calibration": None if result.calibration is None else dict(
                   zip(("base", "curvature_rad_m"), result.calibration, strict=True)),
               "odometry_calibration_note": result.calibration_note},
    )
    return BuildGraphOutputs(paths, pose_frame, len(segments), result.graph.num_nodes, result.graph.num_edges,
                             result.loop_closures, skipped=False, calibration_note=result.calibration_note,
                             calibrated=result.calibration is not None)
