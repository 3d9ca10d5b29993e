"""The typer application, its sub-groups and the options every stage command shares."""

from __future__ import annotations

import contextlib
import json
import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.logging import RichHandler
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from vtslam_cli.core.progress import ProgressFn
from vtslam_cli.io.config import load_config

__all__ = [
    "ConfigFiles",
    "ImageTopic",
    "OdomTopic",
    "Overrides",
    "Overwrite",
    "RunOrDataset",
    "RunOut",
    "app",
    "console",
    "err_console",
    "evaluate_app",
    "flag_overrides",
    "lazy_progress_bar",
    "plot_app",
    "progress_bar",
    "resolve_config",
]

app = typer.Typer(
    name="vtslam",
    help="Visual topological SLAM: camera images and odometry → a topological map you can ask for directions.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
)
evaluate_app = typer.Typer(help="Measure a stage's output against ground truth (rich table, or --json).",
                           no_args_is_help=True)
plot_app = typer.Typer(help="Write PNG figures of a run.", no_args_is_help=True)
app.add_typer(evaluate_app, name="evaluate")
app.add_typer(plot_app, name="plot")

console = Console()
err_console = Console(stderr=True)

ConfigFiles = Annotated[
    list[str] | None,
    typer.Option("--config", "-c", help="YAML file (or bundled lab or preset name, e.g. freiburg_a, panoramic) "
                 "layered over configs/default.yaml; repeatable, later wins."),
]
Overrides = Annotated[
    list[str] | None,
    typer.Option("--set", "-s", help="Override one key: section.key=value (YAML value); repeatable."),
]
Overwrite = Annotated[bool, typer.Option("--overwrite", help="Recompute even when the output is up to date.")]
JsonFlag = Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout instead of a table.")]
RunDir = Annotated[Path, typer.Argument(help="Run folder holding the artefacts of earlier stages.")]
RunOrDataset = Annotated[Path, typer.Argument(
    help="Run folder holding the artefacts of earlier stages, or a dataset (COLD, TUM, CSV or a bag) with -o RUN: "
         "the steps before this one run first.")]
RunOut = Annotated[Path | None, typer.Option(
    "--out", "-o", help="Run folder to create from the dataset given (the earlier steps run first, as "
                        "`vtslam run --until` would).")]
ImageTopic = Annotated[str | None, typer.Option(
    "--image-topic", help="A bag's camera topic (sensor_msgs/Image or CompressedImage); default: the only one.")]
OdomTopic = Annotated[str | None, typer.Option(
    "--odom-topic", help="A bag's nav_msgs/Odometry topic, or /tf (odom → base_link); default: the only one.")]


def resolve_config(config: list[str] | None, overrides: list[str] | None) -> dict[str, dict[str, Any]]:
    """The layered configuration for this command."""
    return load_config(config or (), overrides or ())


def flag_overrides(section_name: str, **flags: Any) -> list[str]:
    """``--set`` strings for the command-line flags that were given (None: not given), so that every flag
    reaches the configuration one way, as ``--set`` does: checked against the key's type, then recorded in
    the manifest. Values are written as JSON (a YAML subset), so a string stays a string."""
    return [f"{section_name}.{key}={json.dumps(value)}" for key, value in flags.items() if value is not None]


@app.callback()
def _global(
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks for errors.")] = False,
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Log more.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Log only errors.")] = False,
) -> None:
    """Visual topological SLAM, offline: simulate → train → embed → segment → build-graph → align → label → query."""
    level = logging.DEBUG if debug or verbose else logging.ERROR if quiet else logging.WARNING
    logging.basicConfig(level=level, format="%(message)s", handlers=[RichHandler(console=err_console)],
                        force=True)


@contextlib.contextmanager
def progress_bar(description: str, *, enabled: bool = True) -> Iterator[ProgressFn]:
    """A rich progress bar on stderr, handed to the core as a ``progress(done, total)`` callback."""
    if not enabled:
        yield lambda done, total, note="": None
        return
    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[note]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=err_console, transient=False) as progress:
        task = progress.add_task(description, total=None, note="")

        def update(done: int, total: int | None, note: str = "") -> None:
            progress.update(task, completed=done, total=total, note=note)

        yield update


@contextlib.contextmanager
def lazy_progress_bar(description: str, *, enabled: bool = True) -> Iterator[ProgressFn]:
    """A progress bar opened on the first report, so that a stage that skips, or that starts worker
    processes first, shows nothing until it has something to show, and refused input prints only its
    one-line error. Every command's progress goes through this one helper."""
    with contextlib.ExitStack() as stack:
        bar: list[ProgressFn] = []

        def report(done: int, total: int | None, note: str = "") -> None:
            if not bar:
                bar.append(stack.enter_context(progress_bar(description, enabled=enabled)))
            bar[0](done, total, note)

        yield report
