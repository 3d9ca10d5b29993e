"""``vtslam label``, ``vtslam query``, ``vtslam route`` and ``vtslam evaluate query``.

Heavy modules (cv2, the text encoder, the stages) are imported inside the commands so that
``vtslam --help`` and a cold ``vtslam query`` stay fast.
"""

from __future__ import annotations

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
from vtslam_cli.cli.output import emit
from vtslam_cli.errors import NoMatchError

if TYPE_CHECKING:
    from vtslam_cli.stages.query import QueryEngine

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
    emit(result.as_result(), as_json=as_json, console=console)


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
        emit(answer.as_result(), as_json=True, console=console)
    if not answer.accepted:
        raise NoMatchError(f"no place in this map matches {text!r} (best score {answer.best_score:.2f} < "
                           f"{answer.min_score:.2f}; {answer.understood_line()})")
    if not as_json:
        emit(answer.as_result(), as_json=False, console=console)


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
    emit(result.as_result(engine.map, plot), as_json=as_json, console=console)


@evaluate_app.command("labels")
def evaluate_labels_command(graph: GraphDir, as_json: JsonFlag = False) -> None:
    """Room-type accuracy of the nodes' labels against their ground-truth room categories, with the confusions."""
    from vtslam_cli.io.vtmap import map_folder
    from vtslam_cli.stages.label import evaluate

    emit(evaluate(map_folder(graph)).as_result(str(graph)), as_json=as_json, console=console)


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
    emit(engine.evaluation_result(engine.evaluate(labelled), queries, graph), as_json=as_json, console=console)
