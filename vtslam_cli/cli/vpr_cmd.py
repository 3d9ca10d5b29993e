"""``vtslam evaluate vpr``: Recall@K, PR-AUC and recall at 100 % precision of an encoder on real images."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vtslam_cli.cli.app import ConfigFiles, JsonFlag, Overrides, console, evaluate_app, progress_bar
from vtslam_cli.cli.embed_cmd import BatchSizeOption, EncoderOption, WorkersOption, embed_config
from vtslam_cli.cli.output import emit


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
    from vtslam_cli.stages.vpr import evaluate

    embed_conf = embed_config(config, overrides, encoder, batch_size, workers)
    flags = flag_overrides("vpr", sequence_length=sequence_length, whitening_dims=whitening_dims)
    vpr_conf = stage_config(resolve_config(config, [*(overrides or []), *flags]), VprConfig)
    with progress_bar("embed", enabled=not as_json) as bar:
        result = evaluate(embed_conf, vpr_conf, dataset, progress=bar)
    emit(result.as_result(), as_json=as_json, console=console)
