"""What ``vtslam report RUN`` shows of a run folder: its artefacts and every ``evaluate`` table.

This module gathers (reads artefacts, runs the evaluations the run supports); ``viz.report`` draws
the figures and writes the page. A run folder holds whatever stages ran: the report shows what is
there and says which parts are missing.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vtslam_cli.core.floorplan import Floorplan
from vtslam_cli.core.frames import Frames
from vtslam_cli.core.mapping.graph import Graph, Trajectory
from vtslam_cli.core.semantics.config import QueryConfig
from vtslam_cli.errors import InputError
from vtslam_cli.io.config import load_config, section
from vtslam_cli.io.floorplan import recorded_floorplan
from vtslam_cli.io.frames_table import read_frames
from vtslam_cli.io.graph_store import read_graph, read_trajectory
from vtslam_cli.io.labels_store import NodeLabel, read_queries
from vtslam_cli.io.schemas import FRAMES, LABELS, NODES, SEGMENTS, TRAJECTORY
from vtslam_cli.stages import evaluate_map
from vtslam_cli.stages import segment as segment_stage
from vtslam_cli.stages.plot import Lambda2View, SegmentsView, lambda2_view, segments_view

__all__ = ["ReportTable", "RunContent", "collect", "evaluation_tables",
           "keyframe_paths"]


@dataclasses.dataclass(frozen=True)
class ReportTable:
    """One table of the page: a title, column names and rows of text."""

    title: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclasses.dataclass(frozen=True)
class RunContent:
    """Everything the report of one run folder shows (None: the stage did not run)."""

    run_dir: Path
    frames: Frames
    floorplan: Floorplan | None
    lambda2: Lambda2View | None
    segments: SegmentsView | None  # None also when the frames have no poses to draw the segments at
    graph: Graph | None
    trajectory: Trajectory | None
    labels: tuple[NodeLabel, ...] | None
    tables: tuple[ReportTable, ...]
    missing: tuple[str, ...]  # parts the run does not have, in words

    @property
    def title(self) -> str:
        return self.run_dir.name


def _fmt(value: object) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "—" if not math.isfinite(value) else f"{value:.3f}"
    return str(value)


def evaluation_tables(evaluation: Mapping[str, Any]) -> tuple[ReportTable, ...]:
    """The tables of ``evaluate segments``, ``evaluate map`` and ``evaluate query`` from their JSON payloads."""
    tables: list[ReportTable] = []
    for stage, title in (("segments", "evaluate segments"), ("map", "evaluate map")):
        payload = evaluation.get(stage)
        if payload:
            rows = tuple((key.replace("_", " "), _fmt(value)) for key, value in payload.items()
                         if not isinstance(value, (list, dict)))
            tables.append(ReportTable(title, ("measure", "value"), rows))
    queries = evaluation.get("query")
    if queries:
        measures = [k for k in next(iter(queries.values())) if k not in ("language", "curve")]
        rows = tuple((lang, *(_fmt(r.get(m)) for m in measures)) for lang, r in queries.items())
        tables.append(ReportTable("evaluate query", ("language", *(m.replace("_", " ") for m in measures)), rows))
    return tuple(tables)


def _evaluate(run_dir: Path, queries: Path | None, has_segments: bool, has_graph: bool, has_labels: bool
              ) -> dict[str, Any]:
    """The evaluations this run supports, computed now (a run without ground truth has none)."""
    out: dict[str, Any] = {}
    try:
        if has_segments:
            out["segments"] = segment_stage.evaluate(run_dir).as_dict()
        if has_graph:
            out["map"] = evaluate_map.evaluate(run_dir).as_dict()
    except InputError:
        pass  # no ground truth to evaluate against: the page shows the figures only
    if queries is not None and has_labels:
        from vtslam_cli.stages.query import QueryEngine, load_semantic_map

        engine = QueryEngine(load_semantic_map(run_dir), section(load_config(), "query", QueryConfig))
        out["query"] = {lang: {k: v for k, v in dataclasses.asdict(r).items() if k != "curve"}
                        for lang, r in engine.evaluate(read_queries(queries)).items()}
    return out


def collect(run_dir: Path, *, queries: Path | None = None) -> RunContent:
    """Read what ``run_dir`` holds. ``queries``: a query file to evaluate (else ``evaluation.json``'s, if any)."""
    run_dir = Path(run_dir)
    if not FRAMES.path(run_dir).is_file():
        raise InputError(f"{run_dir}: not a run folder (no {FRAMES.path(run_dir).name}); run vtslam run first")
    frames, _ = read_frames(run_dir)
    missing: list[str] = []
    floorplan = recorded_floorplan(run_dir)  # the graph's, else the dataset's
    lambda2 = segments = None
    has_segments = SEGMENTS.path(run_dir).is_file()
    if has_segments:
        lambda2 = lambda2_view(run_dir)
        segments = segments_view(run_dir) if frames.has_gt or frames.has_odometry else None
    else:
        missing.append("segments (vtslam segment)")
    graph = trajectory = None
    has_graph = NODES.path(run_dir).is_file()
    if has_graph:
        graph = read_graph(run_dir)
        trajectory = read_trajectory(run_dir) if TRAJECTORY.path(run_dir).is_file() else None
    else:
        missing.append("map (vtslam build-graph)")
    labels = None
    has_labels = has_graph and LABELS.path(run_dir).is_file()
    if has_labels:
        from vtslam_cli.stages.query import load_semantic_map

        labels = load_semantic_map(run_dir).labels
    else:
        missing.append("labels (vtslam label)")
    from vtslam_cli.stages.suite import EVALUATION_FILE, read_evaluation  # a suite's run: its saved evaluations

    if (run_dir / EVALUATION_FILE).is_file() and queries is None:
        evaluation = read_evaluation(run_dir)
    else:
        evaluation = _evaluate(run_dir, queries, has_segments, has_graph, has_labels)
    return RunContent(run_dir, frames, floorplan, lambda2, segments, graph, trajectory,
                      labels, evaluation_tables(evaluation), tuple(missing))


def keyframe_paths(content: RunContent, per_node: int = 4) -> list[tuple[int, list[Path]]]:
    """Up to ``per_node`` keyframe image paths of each node (spread over its keyframes), in node order."""
    if content.graph is None:
        return []
    out: list[tuple[int, list[Path]]] = []
    paths = content.frames.image_path
    for node, frames in zip(content.graph.node_id.tolist(), content.graph.keyframes, strict=True):
        chosen: Sequence[int] = frames
        if len(frames) > per_node:
            picks = np.linspace(0, len(frames) - 1, per_node).round().astype(int)
            chosen = [frames[i] for i in picks]
        out.append((int(node), [Path(p) for p in (paths[i] for i in chosen if 0 <= i < len(paths)) if p]))
    return out
