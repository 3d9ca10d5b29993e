"""Stage chain ``frames → embed → segment → build-graph → label``: what ``vtslam run`` and the demo call.

Each stage skips on its own when its inputs and config are unchanged, so a rerun costs only the
checksums; a changed key reruns that stage and everything after it.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Callable, Mapping, Sequence
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

from vtslam_cli.core.appearance.embed import EmbedConfig
from vtslam_cli.core.mapping.graph_build import GraphConfig
from vtslam_cli.core.mapping.segment import SegmentConfig
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.core.result import Result, Section
from vtslam_cli.core.semantics.config import LabelConfig
from vtslam_cli.errors import InputError
from vtslam_cli.io.artefacts import locks_output
from vtslam_cli.io.bags import BagTopics
from vtslam_cli.io.config import stage_config
from vtslam_cli.io.datasets import looks_like_dataset
from vtslam_cli.io.schemas import FRAMES
from vtslam_cli.stages import build_graph as graph_stage
from vtslam_cli.stages import embed as embed_stage
from vtslam_cli.stages import frames as frames_stage
from vtslam_cli.stages import label as label_stage
from vtslam_cli.stages import segment as segment_stage

__all__ = ["ProgressFactory", "Step", "StepReport", "check_config", "prepare_run", "run", "run_result"]

#: Opens the progress display of one step by name; the pipeline enters it around that step.
ProgressFactory = Callable[[str], AbstractContextManager[ProgressFn]]


class Step(str, enum.Enum):
    """The steps of the pipeline, in order."""

    FRAMES = "frames"
    EMBED = "embed"
    SEGMENT = "segment"
    BUILD_GRAPH = "build-graph"
    LABEL = "label"


@dataclasses.dataclass(frozen=True)
class StepReport:
    """What one step wrote, whether it was up to date, and a one-line summary."""

    step: Step
    skipped: bool
    output: Path
    summary: str

    def as_dict(self) -> dict[str, object]:
        """The step as JSON (what ``vtslam run`` and ``vtslam batch`` print of it)."""
        return {"step": self.step.value, "skipped": self.skipped, "output": str(self.output), "summary": self.summary}


def run_result(dataset: Path, out_dir: Path, reports: Sequence[StepReport]) -> Result:
    """``vtslam run``'s report of :func:`run` on ``dataset`` into ``out_dir``: one row per step."""
    rows = tuple((r.step.value + (" (up to date)" if r.skipped else ""), str(r.output), r.summary) for r in reports)
    return Result({"run": str(out_dir), "steps": [r.as_dict() for r in reports]},
                  (Section(f"vtslam run {dataset} → {out_dir}", ("step", "output", "what"), rows),))


def _steps_until(until: Step) -> list[Step]:
    order = list(Step)
    return order[: order.index(until) + 1]


def check_config(config: Mapping[str, Mapping[str, Any]], until: Step = Step.LABEL) -> dict[Step, Any]:
    """Every step's config section, checked, so that a bad key fails before any work is done."""
    confs = {
        Step.EMBED: stage_config(config, EmbedConfig),
        Step.SEGMENT: stage_config(config, SegmentConfig),
        Step.BUILD_GRAPH: stage_config(config, GraphConfig),
        Step.LABEL: stage_config(config, LabelConfig),
    }
    if Step.LABEL in _steps_until(until):
        label_stage.check_config(confs[Step.LABEL])
    return confs


@locks_output("out_dir")
def run(
    config: Mapping[str, Mapping[str, Any]],
    dataset: Path,
    out_dir: Path,
    *,
    until: Step = Step.LABEL,
    overwrite: bool = False,
    progress: ProgressFactory | None = None,
    topics: BagTopics | None = None,
    embed_source: tuple[embed_stage.BlockSource, int] | None = None,
) -> list[StepReport]:
    """Run every step up to and including ``until`` on ``dataset`` into the run folder ``out_dir``.

    Args:
        config: the resolved configuration (all sections).
        dataset: dataset folder (COLD or generic layout) or a ROS bag.
        out_dir: run folder; each step reads the artefacts of the previous ones from it.
        until: last step to run.
        overwrite: recompute every step even when up to date.
        progress: opens a progress display per step (None: no progress).
        topics: a bag's image and odometry topics (None: found automatically).
        embed_source: descriptors computed elsewhere (see :func:`vtslam_cli.stages.embed.run`'s ``block_source``).
    """
    out_dir = Path(out_dir)
    wanted = _steps_until(until)
    confs = check_config(config, until)
    reports: list[StepReport] = []

    def bar(step: Step) -> AbstractContextManager[ProgressFn]:
        return nullcontext(no_progress) if progress is None else progress(step.value)

    read = frames_stage.run(dataset, out_dir, overwrite=overwrite, topics=topics)
    reports.append(StepReport(Step.FRAMES, read.skipped, read.frames_path,
                              f"{read.summary.frames} frames, {read.summary.room_visits} room visits"))
    if Step.EMBED in wanted:
        with bar(Step.EMBED) as report:
            embedded = embed_stage.run(confs[Step.EMBED], out_dir, overwrite=overwrite, progress=report,
                                       block_source=embed_source)
        reports.append(StepReport(Step.EMBED, embedded.skipped, embedded.descriptors_path,
                                  f"{embedded.frames} × {embedded.dim} ({embedded.encoder})"))
    if Step.SEGMENT in wanted:
        with bar(Step.SEGMENT) as report:
            segmented = segment_stage.run(confs[Step.SEGMENT], out_dir, overwrite=overwrite, progress=report)
        reports.append(StepReport(Step.SEGMENT, segmented.skipped, segmented.segments_path,
                                  f"{segmented.segments} segments"))
    if Step.BUILD_GRAPH in wanted:
        with bar(Step.BUILD_GRAPH) as report:
            graph = graph_stage.run(confs[Step.BUILD_GRAPH], out_dir, overwrite=overwrite, progress=report)
        calibrated = "; odometry calibrated" if graph.calibrated else ""
        reports.append(StepReport(Step.BUILD_GRAPH, graph.skipped, out_dir,
                                  f"{graph.nodes} nodes, {graph.edges} edges, {graph.loop_closures} loop closures "
                                  f"({graph.pose_frame.value} poses{calibrated})"))
    if Step.LABEL in wanted:
        with bar(Step.LABEL) as report:
            labelled = label_stage.run(confs[Step.LABEL], out_dir, overwrite=overwrite, progress=report)
        reports.append(StepReport(Step.LABEL, labelled.skipped, labelled.labels_path,
                                  f"{labelled.labelled_nodes}/{labelled.nodes} nodes with objects "
                                  f"({labelled.detector})"))
    return reports


def prepare_run(
    config: Mapping[str, Mapping[str, Any]],
    source: Path,
    out_dir: Path | None,
    step: Step,
    *,
    overwrite: bool = False,
    progress: ProgressFactory | None = None,
    topics: BagTopics | None = None,
) -> Path:
    """The run folder a stage command works in, the steps before ``step`` run first when ``source`` is a dataset.

    ``vtslam build-graph DATASET -o RUN`` runs frames → embed → segment into RUN (each skipping when up to
    date, as ``run --until segment`` would) and returns RUN; a run folder without ``-o`` is returned as it is.
    """
    source = Path(source)
    order = list(Step)
    if out_dir is None:
        if not FRAMES.path(source).exists() and looks_like_dataset(source):
            raise InputError(f"{source} is a dataset, not a run folder: add -o RUN to run the steps before "
                             f"{step.value} into RUN first")
        return source
    out_dir = Path(out_dir)
    if source.resolve() == out_dir.resolve():
        return out_dir
    if FRAMES.path(source).exists() and not looks_like_dataset(source):
        raise InputError(f"{source} is a run folder: -o RUN is for a dataset (run {step.value} on the run folder "
                         "itself)")
    run(config, source, out_dir, until=order[order.index(step) - 1], overwrite=overwrite, progress=progress,
        topics=topics)
    return out_dir
