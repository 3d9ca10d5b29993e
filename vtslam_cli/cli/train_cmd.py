"""``vtslam train``: train a room-category head on a backbone; its 1024-d layer becomes a place descriptor."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vtslam_cli.cli.app import (
    ConfigFiles,
    JsonFlag,
    Overrides,
    Overwrite,
    app,
    console,
    flag_overrides,
    lazy_progress_bar,
    resolve_config,
)
from vtslam_cli.cli.output import emit


@app.command("train")
def train_command(
    datasets: Annotated[list[Path], typer.Argument(help="Training sequences: dataset folders (COLD layout) with "
                                                         "room labels (places.lst or simulator ground truth).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Model folder to write (model.pt and its manifest, "
                                                          "epochs.parquet, confusion matrix, figures).")],
    val: Annotated[list[Path] | None, typer.Option("--val", help="Validation sequence folder; repeatable.")] = None,
    test: Annotated[list[Path] | None, typer.Option("--test", help="Test sequence folder; repeatable.")] = None,
    head: Annotated[str | None, typer.Option("--head", help="cnn or autoencoder (sets train.head).")] = None,
    backbone: Annotated[str | None, typer.Option("--backbone", help="efficientnet-lite0 or torchscript:PATH "
                                                                    "(sets train.backbone).")] = None,
    frozen_backbone: Annotated[bool | None, typer.Option(
        "--frozen-backbone/--fine-tune", help="Train the head only, on backbone features cached once (the "
        "default: minutes), or fine-tune the backbone too (hours on a CPU); sets train.frozen_backbone.")] = None,
    epochs: Annotated[int | None, typer.Option("--epochs", help="Sets train.epochs.")] = None,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    overwrite: Overwrite = False,
    as_json: JsonFlag = False,
) -> None:
    """Train a room-category classifier split by sequence; write TorchScript descriptors, metrics and figures.

    Each folder is one sequence in one set: the arguments train, --val validates (learning curve, kept epoch), --test measures accuracy and the confusion matrix. Embed with the result as encoder trained:MODEL_DIR.
    """  # noqa: E501  (typer keeps the line breaks of a help paragraph)
    from vtslam_cli.core.appearance.training import TrainConfig
    from vtslam_cli.io.config import stage_config
    from vtslam_cli.stages import train as train_stage
    from vtslam_cli.viz.train import CONFUSION_PNG, LEARNING_CURVE_PNG, write_figures

    shortcuts = flag_overrides("train", head=head, backbone=backbone, epochs=epochs, frozen_backbone=frozen_backbone)
    conf = stage_config(resolve_config(config, [*(overrides or []), *shortcuts]), TrainConfig)
    with lazy_progress_bar("train", enabled=not as_json) as progress:
        result = train_stage.run(conf, datasets, out, val=val or [], test=test or [], overwrite=overwrite,
                                 progress=progress)
    figures = [out / LEARNING_CURVE_PNG, out / CONFUSION_PNG]
    if not result.skipped or not all(p.is_file() for p in figures):
        figures = list(write_figures(out))
    emit(result.as_result(figures), as_json=as_json, console=console)
