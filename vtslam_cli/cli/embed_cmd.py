"""``vtslam embed``: a run's frames through an image encoder → ``RUN/descriptors.npz``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from vtslam_cli.cli.app import (
    ConfigFiles,
    JsonFlag,
    Overrides,
    Overwrite,
    RunDir,
    app,
    console,
    flag_overrides,
    progress_bar,
    resolve_config,
)
from vtslam_cli.cli.output import emit

if TYPE_CHECKING:
    from vtslam_cli.core.appearance.embed import EmbedConfig

EncoderOption = Annotated[
    str | None,
    typer.Option("--encoder", "-e", help="Encoder: efficientnet-lite0-spp (default), efficientnet-lite0, "
                 "opencv-ssd-mobilenet, colour-logchroma, efficientnet-lite0-pano (360° panoramas), "
                 "torchscript:PATH or trained:DIR (sets embed.encoder)."),
]
BatchSizeOption = Annotated[int | None, typer.Option("--batch-size", "-b", help="Images per forward pass.")]
WorkersOption = Annotated[int | None, typer.Option("--workers", "-w", help="Image-decoding threads (0: in line).")]


def embed_config(config: list[str] | None, overrides: list[str] | None, encoder: str | None,
                 batch_size: int | None, workers: int | None) -> EmbedConfig:
    """The ``embed:`` section with the command-line flags on top."""
    from vtslam_cli.core.appearance.embed import EmbedConfig
    from vtslam_cli.io.config import stage_config

    flags = flag_overrides("embed", encoder=encoder, batch_size=batch_size, workers=workers)
    return stage_config(resolve_config(config, [*(overrides or []), *flags]), EmbedConfig)


@app.command("embed")
def embed_command(
    run: RunDir,
    encoder: EncoderOption = None,
    batch_size: BatchSizeOption = None,
    workers: WorkersOption = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Write descriptors.npz here (default: RUN).")] = None,
    config: ConfigFiles = None,
    overrides: Overrides = None,
    overwrite: Overwrite = False,
    as_json: JsonFlag = False,
) -> None:
    """Embed every frame of RUN/frames.parquet into RUN/descriptors.npz (L2-normalised; resumes if interrupted)."""
    from vtslam_cli.stages import embed as embed_stage

    conf = embed_config(config, overrides, encoder, batch_size, workers)
    with progress_bar("embed", enabled=not as_json) as bar:
        result = embed_stage.run(conf, run, out, overwrite=overwrite, progress=bar)
    emit(result.as_result(run), as_json=as_json, console=console)
