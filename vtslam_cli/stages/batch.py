"""Stage ``batch``: many recordings' pipelines into ``OUT/<recording>/``, then the fused maps of ``align``.

The recordings run on an executor (:mod:`vtslam_cli.stages.executors`: this machine, or a Ray cluster);
each is :func:`vtslam_cli.stages.pipeline.run`, so every artefact and skip-if-fresh rule is the one of
``vtslam run``. A recording that fails is reported with its reason and the others go on; a fused map
whose recordings did not all succeed is not attempted.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path

from vtslam_cli.core.mapping.align import AlignConfig
from vtslam_cli.core.result import Result, Section
from vtslam_cli.errors import InputError, VtslamError
from vtslam_cli.io.batch_spec import BatchSpec
from vtslam_cli.io.config import load_config, stage_config
from vtslam_cli.stages import align as align_stage
from vtslam_cli.stages import pipeline
from vtslam_cli.stages.executors import BatchProgress, Executor, Job, JobResult, failure_reason, no_batch_progress

__all__ = ["BatchOutputs", "BatchPlan", "FuseResult", "plan", "run"]


@dataclasses.dataclass(frozen=True)
class FuseResult:
    """One fused map: where it went and what it holds, or why it was not made."""

    name: str
    out_dir: Path
    recordings: tuple[str, ...]
    nodes: int
    fused_nodes: int
    skipped: bool
    error: str | None
    seconds: float


@dataclasses.dataclass(frozen=True)
class BatchOutputs:
    """Every recording's result (in the batch file's order) and every fused map's."""

    out_dir: Path
    recordings: tuple[JobResult, ...]
    fused: tuple[FuseResult, ...]
    seconds: float

    @property
    def failed(self) -> int:
        return sum(not r.ok for r in self.recordings) + sum(f.error is not None for f in self.fused)

    def as_result(self, jobs: Sequence[Job], spec_path: Path, executor: str) -> Result:
        """``vtslam batch``'s report of running ``jobs`` (the plan's, in the order of :attr:`recordings`) from the
        batch file ``spec_path`` on ``executor``: a row per recording and per fused map, and what succeeded."""
        payload = {
            "out": str(self.out_dir), "executor": executor, "seconds": self.seconds, "failed": self.failed,
            "recordings": [{
                "name": r.name, "dataset": str(job.dataset), "out": str(job.out_dir), "status": _status(r),
                "error": r.error, "seconds": r.seconds, "step_seconds": dict(r.step_seconds),
                "steps": [s.as_dict() for s in r.reports]} for r, job in zip(self.recordings, jobs, strict=True)],
            "fused": [{"name": f.name, "out": str(f.out_dir), "recordings": list(f.recordings), "nodes": f.nodes,
                       "fused_nodes": f.fused_nodes, "skipped": f.skipped, "error": f.error, "seconds": f.seconds}
                      for f in self.fused],
        }
        rows = [(r.name, _status(r), f"{sum(not s.skipped for s in r.reports)}/{len(r.reports)}" if r.ok else "",
                 _map_summary(r), f"{r.seconds:.1f}", r.error or "") for r in self.recordings]
        rows += [(f"{f.name} (fused: {', '.join(f.recordings)})",
                  "failed" if f.error else "up to date" if f.skipped else "done", "",
                  f"{f.nodes} nodes, {f.fused_nodes} seen by two or more" if not f.error else "",
                  f"{f.seconds:.1f}", f.error or "") for f in self.fused]
        mapped = len(self.recordings) - sum(not r.ok for r in self.recordings)
        return Result(payload, (Section(f"vtslam batch {spec_path} → {self.out_dir} ({executor})",
                                        ("recording", "status", "steps run", "map", "seconds", "reason"),
                                        tuple(rows), right=("seconds",)),),
                      lines=(f"{mapped}/{len(self.recordings)} recordings mapped in {self.seconds:.1f} s",))


def _status(result: JobResult) -> str:
    """A recording's status in the batch report: failed, up to date or done."""
    return "failed" if not result.ok else "up to date" if result.up_to_date else "done"


def _map_summary(result: JobResult) -> str:
    """The graph's counts from a recording's build-graph summary line ("" without one)."""
    graph = next((s.summary for s in result.reports if s.step is pipeline.Step.BUILD_GRAPH), "")
    return graph.split(" (")[0]


@dataclasses.dataclass(frozen=True)
class BatchPlan:
    """What :func:`run` does: the checked jobs and the fused maps' config."""

    spec: BatchSpec
    out_dir: Path
    jobs: tuple[Job, ...]
    align_conf: AlignConfig
    overwrite: bool


def plan(spec: BatchSpec, out_dir: Path, *, config_files: Sequence[str] = (), overrides: Sequence[str] = (),
         until: pipeline.Step = pipeline.Step.LABEL, overwrite: bool = False) -> BatchPlan:
    """One job per recording, its config resolved and checked, so that a bad key fails before any work."""
    if spec.fuse and list(pipeline.Step).index(until) < list(pipeline.Step).index(pipeline.Step.BUILD_GRAPH):
        raise InputError(f"{spec.path}: 'fuse' needs the graphs: --until must be build-graph or label")
    jobs = []
    for recording in spec.recordings:
        try:
            config = load_config((*recording.config_files, *config_files), (*recording.overrides, *overrides))
            pipeline.check_config(config, until)
        except InputError as exc:
            raise InputError(f"{spec.path}: recording {recording.name}: {exc}") from None
        jobs.append(Job(recording.name, recording.dataset, Path(out_dir) / recording.name, config, until, overwrite))
    try:
        align_conf = stage_config(load_config((*spec.config_files, *config_files), (*spec.overrides, *overrides)),
                                  AlignConfig)
    except InputError as exc:
        raise InputError(f"{spec.path}: {exc}") from None
    return BatchPlan(spec, Path(out_dir), tuple(jobs), align_conf, overwrite)


def run(batch: BatchPlan, executor: Executor, *, progress: BatchProgress = no_batch_progress) -> BatchOutputs:
    """Run the plan's jobs on ``executor``, then align each fused group into ``OUT/<name>/``."""
    started = time.perf_counter()
    out_dir = batch.out_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    results = executor.run(batch.jobs, progress)
    by_name = {r.name: r for r in results}
    fused = []
    for group in batch.spec.fuse:
        fuse_started = time.perf_counter()
        failed = [n for n in group.recordings if not by_name[n].ok]
        target = out_dir / group.name
        if failed:
            fused.append(FuseResult(group.name, target, group.recordings, 0, 0, False,
                                    f"not aligned: {', '.join(failed)} failed", 0.0))
            continue
        try:
            aligned = align_stage.run(batch.align_conf, [out_dir / n for n in group.recordings], target,
                                      assume_same_frame=group.assume_same_frame, overwrite=batch.overwrite)
            fused.append(FuseResult(group.name, target, group.recordings, aligned.nodes, aligned.fused_nodes,
                                    aligned.skipped, None, time.perf_counter() - fuse_started))
        except VtslamError as exc:
            fused.append(FuseResult(group.name, target, group.recordings, 0, 0, False, failure_reason(exc),
                                    time.perf_counter() - fuse_started))
    return BatchOutputs(out_dir, tuple(results), tuple(fused), time.perf_counter() - started)
