"""``vtslam evaluate vpr``: Recall@K, PR-AUC and recall at 100 % precision of an encoder on real images."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from vtslam_cli.cli.app import ConfigFiles, JsonFlag, Overrides, console, evaluate_app, print_json, progress_bar
from vtslam_cli.cli.embed_cmd import BatchSizeOption, EncoderOption, WorkersOption, embed_config


@evaluate_app.command("vpr")
def vpr_command(
    dataset: Annotated[Path, typer.Argument(help="VPR-Bench-style folder: ref/, query/, ground_truth.json "
                                            "(e.g. ../shared/data/vpr-corridor).")],
    encoder: EncoderOption = None,
    sequence_length: Annotated[int | None, typer.Option(
        "--sequence-length", help="Match sequences of this many frames (sets vpr.sequence_length; 1: single images).",
    )] = None,
    whitening_dims: Annotated[int | None, typer.Option(
        "--whitening-dims", help="PCA-whiten with this many components fitted on the references (0: off).",
    )] = None,
    batch_size: BatchSizeOption = None,
    workers: WorkersOption = None,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    as_json: JsonFlag = False,
) -> None:
    """Match every query image against every reference image and report place-recognition figures."""
    from vtslam_cli.cli.app import flag_overrides, resolve_config
    from vtslam_cli.core.evaluation.vpr import VprConfig
    from vtslam_cli.io.config import stage_config
    from vtslam_cli.stages.vpr import VPR_BENCH_CORRIDOR, evaluate

    embed_conf = embed_config(config, overrides, encoder, batch_size, workers)
    flags = flag_overrides("vpr", sequence_length=sequence_length, whitening_dims=whitening_dims)
    vpr_conf = stage_config(resolve_config(config, [*(overrides or []), *flags]), VprConfig)
    with progress_bar("embed", enabled=not as_json) as bar:
        result = evaluate(embed_conf, vpr_conf, dataset, progress=bar)
    metrics = result.metrics
    figures = {f"recall_at_{k}": v for k, v in metrics.recall_at_k.items()}
    figures["pr_auc"] = metrics.pr_auc
    figures["recall_at_100_precision"] = metrics.recall_at_100_precision
    if as_json:
        print_json({
            "dataset": str(result.dataset),
            "encoder": result.encoder,
            "dim": result.dim,
            "references": result.references,
            "queries": result.queries,
            "sequence_length": result.sequence_length,
            "whitening_dims": result.whitening_dims,
            **figures,
            "encode_ms_per_image": result.encode_ms_per_image,
            "seconds": result.seconds,
        })
        return
    title = (f"{result.dataset.name}: {result.queries} queries × {result.references} references, "
             f"{result.encoder} ({result.dim}-d)")
    if result.sequence_length > 1:
        title += f", sequences of {result.sequence_length}"
    if result.whitening_dims:
        title += f", PCA-whitened to {result.whitening_dims}"
    table = Table(title=title)
    table.add_column("method")
    columns = list(figures)
    for name in columns:
        table.add_column(name.replace("_", " ").replace("recall at ", "R@").replace("R@100 precision", "R@P=1"),
                         justify="right")
    table.add_row("[bold]this encoder[/]", *(f"{figures[c]:.3f}" for c in columns))
    if "corridor" in result.dataset.name.lower():
        for method, values in VPR_BENCH_CORRIDOR.items():
            table.add_row(f"VPR-Bench {method}", *(f"{values[c]:.2f}" if c in values else "" for c in columns))
    console.print(table)
    console.print(f"{result.encode_ms_per_image:.1f} ms per image encoded; {result.seconds:.1f} s in all")
