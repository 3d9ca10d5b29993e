"""``vtslam batch``: many recordings' pipelines, here or on a Ray cluster, then the fused maps."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from vtslam_cli.cli.app import ConfigFiles, JsonFlag, Overrides, Overwrite, app, console, err_console
from vtslam_cli.cli.output import emit
from vtslam_cli.cli.run_cmd import STEPS

#: Exit code when the batch finished but some recordings (or fused maps) failed.
SOME_FAILED = 1


class _RichBatchProgress:
    """An overall bar (recordings finished) and, while a recording works, one bar for it."""

    def __init__(self, progress: Progress, total: int) -> None:
        self.progress = progress
        self.overall = progress.add_task("batch", total=total, note="")
        self.bars: dict[str, TaskID] = {}
        self.lock = threading.Lock()

    def step(self, name: str, step: str, done: int, total: int | None) -> None:
        with self.lock:
            if name not in self.bars:
                self.bars[name] = self.progress.add_task(name, total=None, note="")
            self.progress.update(self.bars[name], completed=done, total=total, note=step)

    def finished(self, result) -> None:
        with self.lock:
            bar = self.bars.pop(result.name, None)
            if bar is not None:
                self.progress.remove_task(bar)
            self.progress.advance(self.overall)
            if not result.ok:
                self.progress.console.print(f"[red]failed[/red] {result.name}: {result.error}", highlight=False,
                                            markup=True)


@contextlib.contextmanager
def _batch_progress(total: int, enabled: bool) -> Iterator[object]:
    from vtslam_cli.stages.executors import no_batch_progress

    if not enabled:
        yield no_batch_progress
        return
    columns = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("{task.fields[note]}"), TimeElapsedColumn())
    with Progress(*columns, console=err_console, transient=False) as progress:
        yield _RichBatchProgress(progress, total)


@app.command("batch")
def batch_command(
    spec: Annotated[Path, typer.Argument(help="Batch file (YAML): the recordings, their config, what to fuse "
                                              "(see README: vtslam batch).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder: one run folder per recording and per "
                                                          "fused map.")],
    executor: Annotated[str, typer.Option("--executor", "-e", help="local (this machine) or ray (a Ray cluster; "
                                                                    "pip install 'vtslam[ray]').")] = "local",
    workers: Annotated[int | None, typer.Option("--workers", "-w", help="local: recordings at once, each in a "
                                                "process of its own (default 1: one after another); ray without "
                                                "--address: CPUs of the local cluster (default all).")] = None,
    address: Annotated[str | None, typer.Option("--address", help="ray: the cluster to join (e.g. auto, "
                                                                  "ray://head:10001); default: start one here.")]
    = None,
    until: Annotated[str, typer.Option("--until", help=f"Last step: one of {', '.join(STEPS)}.")] = "label",
    config: ConfigFiles = None,
    overrides: Overrides = None,
    overwrite: Overwrite = False,
    as_json: JsonFlag = False,
) -> None:
    """Run frames → embed → segment → build-graph → label on every recording of SPEC into OUT/<name>/, then align
    the groups under 'fuse'. Exit code 1 when some recordings failed (each with its reason), 2 for a bad SPEC."""
    from vtslam_cli.errors import InputError
    from vtslam_cli.io.batch_spec import read_batch_spec
    from vtslam_cli.stages import batch as batch_stage
    from vtslam_cli.stages import pipeline
    from vtslam_cli.stages.executors import make_executor

    try:
        last = pipeline.Step(until)
    except ValueError:
        raise InputError(f"--until must be one of {', '.join(STEPS)}, got {until!r}") from None
    parsed = read_batch_spec(spec)
    plan = batch_stage.plan(parsed, out, config_files=config or (), overrides=overrides or (), until=last,
                            overwrite=overwrite)
    names = {job.name for job in plan.jobs} | {group.name for group in parsed.fuse}
    clash = [n for n in names if (out / n).exists() and not (out / n).is_dir()]
    if clash:
        raise InputError(f"{out / clash[0]}: exists and is not a folder")
    runner = make_executor(executor, workers=workers, address=address)
    with _batch_progress(len(plan.jobs), not as_json) as progress:
        result = batch_stage.run(plan, runner, progress=progress)
    emit(result.as_result(plan.jobs, spec, executor), as_json=as_json, console=console)
    if result.failed:
        raise typer.Exit(SOME_FAILED)
