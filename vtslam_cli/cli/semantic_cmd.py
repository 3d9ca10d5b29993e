"""``vtslam label``, ``vtslam query``, ``vtslam route`` and ``vtslam evaluate query``.

Heavy modules (cv2, the text encoder, the stages) are imported inside the commands so that
``vtslam --help`` and a cold ``vtslam query`` stay fast.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table

from vtslam_cli.cli.app import (
    ConfigFiles,
    JsonFlag,
    Overrides,
    Overwrite,
    app,
    console,
    evaluate_app,
    flag_overrides,
    print_json,
    progress_bar,
    resolve_config,
)
from vtslam_cli.errors import NoMatchError

if TYPE_CHECKING:
    from vtslam_cli.stages.query import Answer, QueryEngine

GraphDir = Annotated[Path, typer.Argument(help="Run folder holding the graph (nodes.parquet, edges.parquet …).")]
QueryText = Annotated[str, typer.Argument(help='What to look for, in any language: "go to the kitchen".')]


def _engine(graph: Path, config: list[str] | None, overrides: list[str] | None) -> QueryEngine:
    from vtslam_cli.core.semantics.semantic import QueryConfig
    from vtslam_cli.io.config import stage_config
    from vtslam_cli.stages.query import QueryEngine, load_semantic_map

    conf = stage_config(resolve_config(config, overrides), QueryConfig)
    return QueryEngine(load_semantic_map(graph), conf)


def _num(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else round(float(value), 4)


def _answer_json(answer: Answer) -> dict[str, Any]:
    return {
        "query": answer.query,
        "accepted": answer.accepted,
        "best_score": _num(answer.best_score),
        "min_score": answer.min_score,
        "background": _num(answer.background),
        "understood": [{"concept": c, "probability": _num(p)} for c, p in answer.understood],
        "matches": [
            {"node": m.node, "score": _num(m.score), "x": _num(m.x), "y": _num(m.y), "room_type": m.room_type,
             "objects": list(m.objects), "sentence": m.sentence, "image": m.image, "category": m.category}
            for m in answer.matches
        ],
    }


def _matches_table(answer: Answer, title: str) -> Table:
    table = Table(title=title)
    for column, justify in (("node", "right"), ("score", "right"), ("x, y (m)", "right"), ("room type", "left"),
                            ("objects", "left"), ("keyframe image", "left")):
        table.add_column(column, justify=justify)  # type: ignore[arg-type]
    for m in answer.matches:
        table.add_row(str(m.node), f"{m.score:.3f}", f"{m.x:.2f}, {m.y:.2f}", m.room_type or "—",
                      ", ".join(m.objects) or "—", m.image or "—")
    return table


def _understood(answer: Answer) -> str:
    parts = [f"{name} ({kind}) {p:.2f}" for (kind, _, name), p in
             ((c.partition(":"), p) for c, p in answer.understood)]
    return f"understood as: {', '.join(parts)} (background {answer.background:.2f})" if parts else ""


@app.command("label")
def label_command(
    graph: GraphDir,
    detector: Annotated[str | None, typer.Option(
        "--detector", "-d", help="ssd-mobilenet-v2-coco (default), yolo-onnx:PATH, or groundtruth (simulated data)."
    )] = None,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    overwrite: Overwrite = False,
    as_json: JsonFlag = False,
) -> None:
    """Detect objects in every node's frames (label.frames: its segments' or its keyframes), fit each node to room
    types, describe it in a sentence and embed it."""
    from vtslam_cli.core.semantics.semantic import LabelConfig
    from vtslam_cli.io.config import stage_config
    from vtslam_cli.stages import label as label_stage

    extra = flag_overrides("label", detector=detector or None)
    conf = stage_config(resolve_config(config, [*(overrides or []), *extra]), LabelConfig)
    label_stage.check_config(conf)
    with progress_bar("label", enabled=not as_json) as progress:
        result = label_stage.run(conf, graph, overwrite=overwrite, progress=progress)
    if as_json:
        print_json({
            "nodes": result.nodes, "labelled_nodes": result.labelled_nodes, "classes": list(result.classes),
            "room_types": result.room_types, "detector": result.detector, "text_encoder": result.text_encoder,
            "frames": result.frames, "labels": str(result.labels_path), "embeddings": str(result.embeddings_path),
            "skipped": result.skipped,
        })
        return
    table = Table(title=f"{result.labels_path}" + (" (up to date)" if result.skipped else ""))
    for column in ("nodes", "with objects", "classes seen", "room types", "detector / text encoder", "frames"):
        table.add_column(column)
    table.add_row(
        str(result.nodes), str(result.labelled_nodes), ", ".join(result.classes) or "—",
        ", ".join(f"{k} {v}" for k, v in result.room_types.items()), f"{result.detector} / {result.text_encoder}",
        result.frames,
    )
    console.print(table)


@app.command("query")
def query_command(
    graph: GraphDir,
    text: QueryText,
    top_k: Annotated[int | None, typer.Option("--top-k", "-k", min=1, help="Nodes to list (default query.top_k).")]
    = None,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    as_json: JsonFlag = False,
) -> None:
    """Find the places of a labelled map that answer a natural-language request; exit 1 when none does."""
    engine = _engine(graph, config, overrides)
    answer = engine.answer(text, top_k)
    if as_json:
        print_json(_answer_json(answer))
    if not answer.accepted:
        raise NoMatchError(f"no place in this map matches {text!r} (best score {answer.best_score:.2f} < "
                           f"{answer.min_score:.2f}; {_understood(answer)})")
    if as_json:
        return
    console.print(_matches_table(answer, f"{text!r} → node {answer.matches[0].node}"))
    console.print(_understood(answer), highlight=False)


@app.command("route")
def route_command(
    graph: GraphDir,
    text: QueryText,
    start: Annotated[str, typer.Option("--from", help="Start: a node id, or X,Y in metres (graph pose frame).")],
    plot: Annotated[Path | None, typer.Option("--plot", help="Write a PNG of the map with the route.")] = None,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    as_json: JsonFlag = False,
) -> None:
    """The shortest path over the map's edges from a node or position to the best match of a request."""
    engine = _engine(graph, config, overrides)
    result = engine.route(text, start)
    if plot is not None:
        from vtslam_cli.viz.semantic import save_route_figure

        save_route_figure(plot, engine.map, result)
    route = result.route
    if as_json:
        print_json({
            **_answer_json(result.answer), "start": result.start, "goal": result.goal,
            "start_xy": None if result.start_xy is None else [_num(v) for v in result.start_xy],
            "start_offset_m": None if result.start_offset_m is None else _num(result.start_offset_m),
            "route": list(route.nodes), "length_m": _num(route.length_m),
            "positions": [[_num(x), _num(y)] for x, y in result.positions.tolist()],
            "plot": str(plot) if plot else None,
        })
        return
    origin = "" if result.start_xy is None else (f"({result.start_xy[0]:.2f}, {result.start_xy[1]:.2f}), "
                                                 f"{result.start_offset_m:.1f} m from ")
    table = Table(title=f"{text!r}: {origin}node {result.start} → node {result.goal}, {route.length_m:.1f} m")
    for column in ("step", "node", "x, y (m)", "leg (m)", "room type"):
        table.add_column(column, justify="right" if column != "room type" else "left")
    rows = engine.map.graph.rows_of(list(route.nodes))
    for i, (node, row) in enumerate(zip(route.nodes, rows.tolist(), strict=True)):
        leg = "" if i == 0 else f"{route.leg_length_m[i - 1]:.2f}"
        x, y = result.positions[i]
        table.add_row(str(i), str(node), f"{x:.2f}, {y:.2f}", leg, engine.map.labels[row].room_type or "—")
    console.print(table)
    if plot is not None:
        console.print(f"route figure: {plot}", highlight=False)


@evaluate_app.command("query")
def evaluate_query_command(
    graph: GraphDir,
    queries: Annotated[Path, typer.Argument(help="YAML: queries: [{text, lang, expect: CATEGORY | [..] | none}].")],
    config: ConfigFiles = None,
    overrides: Overrides = None,
    as_json: JsonFlag = False,
) -> None:
    """Recall@1/3, MRR, rejection AUROC and accepted precision/coverage per language, against ground truth."""
    from vtslam_cli.io.labels_store import read_queries

    labelled = read_queries(queries)
    engine = _engine(graph, config, overrides)
    results = engine.evaluate(labelled)
    if as_json:
        print_json({
            "method": engine.conf.method.value,
            "text_encoder": engine.encoder.name,
            "languages": {
                lang: {
                    "queries": r.queries, "positives": r.positives, "negatives": r.negatives,
                    "recall_at_1": _num(r.recall_at_1), "recall_at_3": _num(r.recall_at_3), "mrr": _num(r.mrr),
                    "rejection_auroc": _num(r.rejection_auroc), "min_score": r.min_score,
                    "true_accept_rate": _num(r.true_accept_rate), "false_accept_rate": _num(r.false_accept_rate),
                    "coverage": _num(r.coverage), "accepted_precision": _num(r.accepted_precision),
                    "fitted_min_score": _num(r.fitted_min_score),
                    "curve": [{"threshold": _num(p.threshold), "coverage": _num(p.coverage),
                               "accepted_precision": _num(p.accepted_precision)} for p in r.curve],
                }
                for lang, r in results.items()
            },
        })
        return

    def fmt(value: float) -> str:
        return "—" if not math.isfinite(value) else f"{value:.3f}"

    table = Table(title=f"{queries} on {graph} ({engine.conf.method.value}, {engine.encoder.name}, "
                        f"min_score {engine.conf.min_score:.3f})")
    for column in ("language", "queries (+/−)", "R@1", "R@3", "MRR", "AUROC", "accept +", "accept −",
                   "coverage", "acc. precision", "fitted min_score"):
        table.add_column(column, justify="left" if column == "language" else "right")
    for lang, r in results.items():
        table.add_row(lang, f"{r.queries} ({r.positives}/{r.negatives})", fmt(r.recall_at_1), fmt(r.recall_at_3),
                      fmt(r.mrr), fmt(r.rejection_auroc), fmt(r.true_accept_rate), fmt(r.false_accept_rate),
                      fmt(r.coverage), fmt(r.accepted_precision), fmt(r.fitted_min_score))
    console.print(table)
