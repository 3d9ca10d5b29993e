"""``vtslam embed``: a run's frames through an image encoder → ``RUN/descriptors.npz``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.table import Table

from vtslam_cli.cli.app import (
    ConfigFiles,
    JsonFlag,
    Overrides,
    Overwrite,
    RunDir,
    app,
    console,
    flag_overrides,
    print_json,
    progress_bar,
    resolve_config,
)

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
    if as_json:
        print_json({
            "descriptors": str(result.descriptors_path),
            "frames": result.frames,
            "dim": result.dim,
            "encoder": result.encoder,
            "skipped": result.skipped,
            "resumed_frames": result.resumed_frames,
            "seconds": result.seconds,
            "frames_per_s": result.frames_per_s,
        })
        return
    table = Table(title=f"{run} → {result.descriptors_path}" + (" (up to date)" if result.skipped else ""))
    for column in ("frames", "dim", "encoder", "resumed", "time", "frames/s"):
        table.add_column(column, justify="left" if column == "encoder" else "right")
    table.add_row(
        str(result.frames), str(result.dim), result.encoder, str(result.resumed_frames),
        f"{result.seconds:.1f} s", "—" if result.skipped else f"{result.frames_per_s:.1f}",
    )
    console.print(table)
