"""``vtslam label``, ``vtslam query``, ``vtslam route`` and ``vtslam evaluate query``.

Heavy modules (cv2, the text encoder, the stages) are imported inside the commands so that
``vtslam --help`` and a cold ``vtslam query`` stay fast.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from vtslam_cli.cli.app import (
    ConfigFiles,
    ImageTopic,
    JsonFlag,
    OdomTopic,
    Overrides,
    Overwrite,
    RunOrDataset,
    RunOut,
    app,
    console,
    evaluate_app,
    flag_overrides,
    lazy_progress_bar,
    progress_bar,
    resolve_config,
)
from vtslam_cli.cli.output import Result, Section, emit, fmt
from vtslam_cli.errors import NoMatchError

if TYPE_CHECKING:
    from vtslam_cli.stages.query import Answer, QueryEngine

GraphDir = Annotated[Path, typer.Argument(help="Run folder holding the graph (nodes.parquet, edges.parquet …), "
                                                "or a .vtmap map file.")]
QueryText = Annotated[str, typer.Argument(help='What to look for, in any language: "go to the kitchen".')]
MapOrText = Annotated[str, typer.Argument(
    metavar="[MAP] TEXT", help="The map (run folder or .vtmap; default $VTSLAM_MAP), then what to look for, in any "
                               'language: "go to the kitchen".')]
TextAfterMap = Annotated[str | None, typer.Argument(metavar="", help="", show_default=False)]
#: The map query and route use when none is given.
MAP_VARIABLE = "VTSLAM_MAP"


def _map_and_text(first: str, second: str | None) -> tuple[Path, str]:
    """(map, text) of ``query [MAP] TEXT``: without a map, ``$VTSLAM_MAP`` (said on stderr)."""
    import os

    from vtslam_cli.cli.app import err_console
    from vtslam_cli.errors import InputError

    if second is not None:
        return Path(first), second
    value = os.environ.get(MAP_VARIABLE, "")
    if not value:
        raise InputError(f"no map given and ${MAP_VARIABLE} is unset: name a run folder or .vtmap before the text, "
                         f"or export {MAP_VARIABLE}=PATH")
    err_console.print(f"map: ${MAP_VARIABLE} = {value}", highlight=False, markup=False, soft_wrap=True)
    return Path(value), first


def _engine(graph: Path, config: list[str] | None, overrides: list[str] | None) -> QueryEngine:
    from vtslam_cli.core.semantics.config import QueryConfig
    from vtslam_cli.errors import ArtefactError
    from vtslam_cli.io.config import stage_config
    from vtslam_cli.io.schemas import LABELS
    from vtslam_cli.io.vtmap import is_vtmap, map_folder
    from vtslam_cli.stages.query import QueryEngine, load_semantic_map

    conf = stage_config(resolve_config(config, overrides), QueryConfig)
    folder = map_folder(graph)
    if is_vtmap(graph) and not LABELS.path(folder).exists():  # name the file, not its unpacked cache folder
        raise ArtefactError(f"{graph}: the map has no {LABELS.filename}; run `vtslam label {graph}` first")
    return QueryEngine(load_semantic_map(folder), conf)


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


def _matches_section(answer: Answer, title: str) -> Section:
    rows = tuple((str(m.node), f"{m.score:.3f}", f"{m.x:.2f}, {m.y:.2f}", m.room_type or "—",
                  ", ".join(m.objects) or "—", m.image or "—") for m in answer.matches)
    return Section(title, ("node", "score", "x, y (m)", "room type", "objects", "keyframe image"), rows,
                   right=("node", "score", "x, y (m)"))


def _understood(answer: Answer) -> str:
    parts = [f"{name} ({kind}) {p:.2f}" for (kind, _, name), p in
             ((c.partition(":"), p) for c, p in answer.understood)]
    return f"understood as: {', '.join(parts)} (background {answer.background:.2f})" if parts else ""


def _label_map_file(conf: Any, path: Path, *, overwrite: bool, progress: Any) -> Any:
    """Label a .vtmap: its unpacked map is copied beside the file (always to the same folder, which the labels'
    manifest names, so a second run finds them up to date), labelled there and packed back over the file
    (atomically); the content-keyed cache of the old file stays as it was."""
    import dataclasses
    import shutil

    from vtslam_cli.io.vtmap import map_folder, pack_map
    from vtslam_cli.stages import label as label_stage

    source = map_folder(path)
    folder = path.with_name(f".{path.name}.labelling")
    shutil.rmtree(folder, ignore_errors=True)
    try:
        shutil.copytree(source, folder)
        result = label_stage.run(conf, folder, overwrite=overwrite, progress=progress)
        if not result.skipped:
            pack_map(folder, path)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return dataclasses.replace(result, labels_path=path, embeddings_path=path)


@app.command("label")
def label_command(
    graph: RunOrDataset,
    out: RunOut = None,
    image_topic: ImageTopic = None,
    odom_topic: OdomTopic = None,
    detector: Annotated[str | None, typer.Option(
        "--detector", "-d", help="ssd-mobilenet-v2-coco (default), yolo-onnx:PATH, or groundtruth (simulated data)."
    )] = None,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    overwrite: Overwrite = False,
    as_json: JsonFlag = False,
) -> None:
    """Detect objects in every node's frames (label.frames: its segments' or its keyframes), fit each node to room
    types, describe it in a sentence and embed it. A .vtmap (a fused map from `align`, say) is labelled in place."""
    from vtslam_cli.core.semantics.config import LabelConfig
    from vtslam_cli.io.bags import BagTopics
    from vtslam_cli.io.config import stage_config
    from vtslam_cli.io.vtmap import is_vtmap
    from vtslam_cli.stages import label as label_stage
    from vtslam_cli.stages import pipeline

    extra = flag_overrides("label", detector=detector or None)
    resolved = resolve_config(config, [*(overrides or []), *extra])
    conf = stage_config(resolved, LabelConfig)
    label_stage.check_config(conf)
    graph = pipeline.prepare_run(resolved, graph, out, pipeline.Step.LABEL, overwrite=overwrite,
                                 progress=None if as_json else lazy_progress_bar,
                                 topics=BagTopics(image_topic, odom_topic))
    with progress_bar("label", enabled=not as_json) as progress:
        result = (_label_map_file(conf, graph, overwrite=overwrite, progress=progress) if is_vtmap(graph) else
                  label_stage.run(conf, graph, overwrite=overwrite, progress=progress))
    row = (
        str(result.nodes), str(result.labelled_nodes), ", ".join(result.classes) or "—",
        ", ".join(f"{k} {v}" for k, v in result.room_types.items()), f"{result.detector} / {result.text_encoder}",
        result.frames if result.fallback is None else f"{result.frames} ({result.fallback})",
    )
    emit(Result(
        {
            "nodes": result.nodes, "labelled_nodes": result.labelled_nodes, "classes": list(result.classes),
            "room_types": result.room_types, "detector": result.detector, "text_encoder": result.text_encoder,
            "frames": result.frames, "labels": str(result.labels_path), "embeddings": str(result.embeddings_path),
            "skipped": result.skipped, "frames_fallback": result.fallback,
        },
        (Section(f"{result.labels_path}" + (" (up to date)" if result.skipped else ""),
                 ("nodes", "with objects", "classes seen", "room types", "detector / text encoder", "frames"),
                 (row,)),),
        lines=() if result.fallback is None else (
            f"label.frames is segments, but {result.fallback}: labelled from the keyframes",),
    ), as_json=as_json, console=console)


@app.command("query")
def query_command(
    first: MapOrText,
    second: TextAfterMap = None,
    top_k: Annotated[int | None, typer.Option("--top-k", "-k", min=1, help="Nodes to list (default query.top_k).")]
    = None,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    as_json: JsonFlag = False,
) -> None:
    """Find the places of a labelled map that answer a natural-language request; exit 1 when none does.
    Without a map, the one ``$VTSLAM_MAP`` names."""
    graph, text = _map_and_text(first, second)
    engine = _engine(graph, config, [*(overrides or []), *flag_overrides("query", top_k=top_k)])
    answer = engine.answer(text)
    if as_json:  # printed before the refusal below, so that scripts read the scores of a rejected request too
        emit(Result(_answer_json(answer)), as_json=True, console=console)
    if not answer.accepted:
        raise NoMatchError(f"no place in this map matches {text!r} (best score {answer.best_score:.2f} < "
                           f"{answer.min_score:.2f}; {_understood(answer)})")
    if not as_json:
        emit(Result(_answer_json(answer), (_matches_section(answer, f"{text!r} → node {answer.matches[0].node}"),),
                    lines=(_understood(answer),)), as_json=False, console=console)


@app.command("route")
def route_command(
    first: MapOrText,
    start: Annotated[str, typer.Option("--from", help="Start: a node id, or X,Y in metres (graph pose frame).")],
    second: TextAfterMap = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="Write a PNG of the map with the route.")] = None,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    as_json: JsonFlag = False,
) -> None:
    """The shortest path over the map's edges from a node or position to the best match of a request. Without
    a map, the one ``$VTSLAM_MAP`` names."""
    graph, text = _map_and_text(first, second)
    engine = _engine(graph, config, overrides)
    result = engine.route(text, start)
    if plot is not None:
        from vtslam_cli.viz.semantic import save_route_figure

        save_route_figure(plot, engine.map, result)
    route = result.route
    origin = "" if result.start_xy is None else (f"({result.start_xy[0]:.2f}, {result.start_xy[1]:.2f}), "
                                                 f"{result.start_offset_m:.1f} m from ")
    steps = []
    for i, (node, row) in enumerate(zip(route.nodes, engine.map.graph.rows_of(list(route.nodes)).tolist(),
                                        strict=True)):
        leg = "" if i == 0 else f"{route.leg_length_m[i - 1]:.2f}"
        x, y = result.positions[i]
        steps.append((str(i), str(node), f"{x:.2f}, {y:.2f}", leg, engine.map.labels[row].room_type or "—"))
    columns = ("step", "node", "x, y (m)", "leg (m)", "room type")
    emit(Result(
        {
            **_answer_json(result.answer), "start": result.start, "goal": result.goal,
            "start_xy": None if result.start_xy is None else [_num(v) for v in result.start_xy],
            "start_offset_m": None if result.start_offset_m is None else _num(result.start_offset_m),
            "route": list(route.nodes), "length_m": _num(route.length_m),
            "positions": [[_num(x), _num(y)] for x, y in result.positions.tolist()],
            "path": [[_num(x), _num(y)] for x, y in result.path.tolist()],
            "plot": str(plot) if plot else None,
        },
        (Section(f"{text!r}: {origin}node {result.start} → node {result.goal}, {route.length_m:.1f} m", columns,
                 tuple(steps), right=columns[:4]),),
        lines=() if plot is None else (f"route figure: {plot}",),
    ), as_json=as_json, console=console)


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
    payload = {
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
        }
    columns = ("language", "queries (+/−)", "R@1", "R@3", "MRR", "AUROC", "accept +", "accept −", "coverage",
               "acc. precision", "fitted min_score")
    rows = tuple((lang, f"{r.queries} ({r.positives}/{r.negatives})", fmt(r.recall_at_1), fmt(r.recall_at_3),
                  fmt(r.mrr), fmt(r.rejection_auroc), fmt(r.true_accept_rate), fmt(r.false_accept_rate),
                  fmt(r.coverage), fmt(r.accepted_precision), fmt(r.fitted_min_score)) for lang, r in results.items())
    title = (f"{queries} on {graph} ({engine.conf.method.value}, {engine.encoder.name}, "
             f"min_score {engine.conf.min_score:.3f})")
    emit(Result(payload, (Section(title, columns, rows, right=columns[1:]),)), as_json=as_json, console=console)
