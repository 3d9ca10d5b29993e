"""Stage ``segment``: frames + descriptors of a run folder → places (segments) from the λ2 valleys.

Reads ``RUN/frames.parquet`` and ``RUN/descriptors.npz``; writes ``RUN/segment_frames.parquet`` (per
frame λ2, valley flag, segment) and ``RUN/segments.parquet`` (per segment start, end, representative,
keyframes), each with its manifest. Skips when both are up to date with this configuration and inputs.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

from vtslam_cli.core.evaluation.segment_eval import SegmentScores, evaluate_segments
from vtslam_cli.core.mapping.lambda2 import lambda2_max
from vtslam_cli.core.mapping.segment import SegmentConfig, ValleyRule, segment_descriptors
from vtslam_cli.core.memory import segment_peak_bytes
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.core.result import Result, Section
from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.artefacts import check_lineage, is_fresh, locks_output, read_manifest, write_table
from vtslam_cli.io.config import section
from vtslam_cli.io.descriptors import read_frame_descriptors
from vtslam_cli.io.frames_table import read_frames
from vtslam_cli.io.resources import check_memory
from vtslam_cli.io.schemas import DESCRIPTORS, FRAMES, SEGMENT_FRAMES, SEGMENTS
from vtslam_cli.io.segments_table import read_segments, segment_frames_table, segments_table

__all__ = ["SegmentOutputs", "evaluate", "recorded_config", "rule_text", "run"]


@dataclasses.dataclass(frozen=True)
class SegmentOutputs:
    """Where the segmentation went, what it holds, and whether it was reused."""

    segment_frames_path: Path
    segments_path: Path
    frames: int
    segments: int
    valleys: int
    lambda2_frames_per_s: float | None  # None when skipped
    dense_windows: int  # windows the certificate did not cover (solved densely)
    skipped: bool

    def as_result(self, run_dir: Path) -> Result:
        """``vtslam segment``'s report on ``run_dir``: frames, valleys, segments, λ2 speed, dense windows."""
        columns = ("frames", "valleys", "segments", "speed", "dense windows", "status")
        speed = "—" if self.lambda2_frames_per_s is None else f"{self.lambda2_frames_per_s:,.0f} frames/s"
        row = (str(self.frames), str(self.valleys), str(self.segments), speed, str(self.dense_windows),
               "up to date" if self.skipped else "computed")
        payload = {
            "frames": self.frames, "segments": self.segments, "valleys": self.valleys,
            "lambda2_frames_per_s": self.lambda2_frames_per_s, "dense_windows": self.dense_windows,
            "skipped": self.skipped, "segments_path": str(self.segments_path),
            "segment_frames_path": str(self.segment_frames_path),
        }
        return Result(payload, (Section(f"{run_dir} → {self.segments_path.name}, {self.segment_frames_path.name}",
                                        columns, (row,), right=columns),))


def _config_dict(conf: SegmentConfig) -> dict[str, Any]:
    return {k: (v.value if hasattr(v, "value") else v) for k, v in dataclasses.asdict(conf).items()}


@locks_output("out_dir", "run_dir")
def run(
    conf: SegmentConfig,
    run_dir: Path,
    out_dir: Path | None = None,
    *,
    overwrite: bool = False,
    progress: ProgressFn | None = None,
) -> SegmentOutputs:
    """Segment the recording of ``run_dir`` into places; write both artefacts to ``out_dir`` (default ``run_dir``)."""
    run_dir = Path(run_dir)
    out_dir = Path(out_dir) if out_dir is not None else run_dir
    progress = progress or no_progress
    frames_manifest = read_manifest(FRAMES.path(run_dir), FRAMES.name, FRAMES.schema_version)
    desc_manifest = read_manifest(DESCRIPTORS.path(run_dir), DESCRIPTORS.name, DESCRIPTORS.schema_version)
    check_lineage({FRAMES.name: frames_manifest, DESCRIPTORS.name: desc_manifest})
    inputs = {FRAMES.name: frames_manifest.sha256, DESCRIPTORS.name: desc_manifest.sha256}
    config = _config_dict(conf)
    frames_path, segments_path = SEGMENT_FRAMES.path(out_dir), SEGMENTS.path(out_dir)
    if not overwrite and is_fresh(frames_path, config, inputs, SEGMENT_FRAMES.schema_version) \
            and is_fresh(segments_path, config, inputs, SEGMENTS.schema_version):
        extra = read_manifest(segments_path).extra
        return SegmentOutputs(frames_path, segments_path, int(extra.get("frames", 0)), int(extra.get("segments", 0)),
                              int(extra.get("valleys", 0)), None, int(extra.get("dense_windows", 0)), skipped=True)

    check_memory(segment_peak_bytes(conf, int(desc_manifest.extra.get("frames", 0)), int(desc_manifest.extra.get(
        "dim", 0))), f"vtslam segment ({conf.workers} workers)", "lower segment.workers or segment.chunk_frames")
    desc = read_frame_descriptors(run_dir, frames_manifest.extra.get("frames"))
    n_frames = len(desc)
    if conf.window > n_frames:
        raise InputError(f"segment.window is {conf.window} frames, longer than the recording ({n_frames})")
    start = time.perf_counter()
    result = segment_descriptors(desc, conf, progress)
    elapsed = max(time.perf_counter() - start, 1e-9)
    segments = result.segments
    extra = {
        "frames": n_frames,
        "segments": len(segments),
        "valleys": len(result.valleys),
        "window": result.config.window,  # fitted to the frame spacing (at most segment.window)
        "scale_frames": result.config.scale_frames,
        "lambda2_max": lambda2_max(result.config.window),
        "certified_windows": result.stats.certified,
        "dense_windows": result.stats.dense,
        "encoder": str(desc_manifest.extra.get("encoder", "")),
        "odometry": frames_manifest.extra.get("odometry"),  # the recording's simulated odometry, carried along
    }
    common = {"schema_version": 1, "stage": "segment", "config": config, "inputs": inputs, "extra": extra}
    write_table(frames_path, segment_frames_table(result.lambda2, result.is_valley, segments.labels(n_frames)),
                artefact=SEGMENT_FRAMES.name, **{**common, "schema_version": SEGMENT_FRAMES.schema_version})
    write_table(segments_path, segments_table(segments),
                artefact=SEGMENTS.name, **{**common, "schema_version": SEGMENTS.schema_version})
    return SegmentOutputs(frames_path, segments_path, n_frames, len(segments), len(result.valleys),
                          n_frames / elapsed, result.stats.dense, skipped=False)


def evaluate(run_dir: Path, *, tolerance: int = 5) -> SegmentScores:
    """Score ``RUN/segments.parquet`` against the rooms (and doorway flags) of ``RUN/frames.parquet``."""
    run_dir = Path(run_dir)
    frames, frames_manifest = read_frames(run_dir)
    segments, manifest = read_segments(run_dir)
    check_lineage({FRAMES.name: frames_manifest, SEGMENTS.name: manifest})
    if not frames.has_labels and all(r is None for r in frames.room):
        raise InputError(f"{FRAMES.path(run_dir)}: the recording has no room labels to evaluate against")
    if len(segments) == 0 or int(segments.end[-1]) != len(frames) - 1:
        raise ArtefactError(f"{SEGMENTS.path(run_dir)}: segments do not cover the {len(frames)} frames; "
                            "rerun vtslam segment")
    return evaluate_segments(segments.start, segments.representative, frames.room, tolerance=tolerance,
                             in_doorway=frames.in_doorway)


def recorded_config(run_dir: Path) -> SegmentConfig:
    """The configuration ``RUN/segments.parquet`` was computed with (from its manifest), with the window and
    scale_frames fitted to the frame spacing. Manifests written before the adaptive rule existed hold no
    ``valley_rule``: they used the fixed δ."""
    manifest = read_manifest(SEGMENTS.path(Path(run_dir)))
    config = dict(manifest.config)
    config.setdefault("valley_rule", ValleyRule.FIXED.value)
    config.update({k: manifest.extra[k] for k in ("window", "scale_frames") if k in manifest.extra})
    return section({"segment": config}, "segment", SegmentConfig)


def rule_text(conf: SegmentConfig) -> str:
    """The valley rule in a few words, for figures and tables."""
    if conf.valley_rule is ValleyRule.FIXED:
        return f"fixed δ = {conf.delta:g}"
    return f"{conf.prominence:g} × running MAD, ≥ {conf.min_prominence:g}"
