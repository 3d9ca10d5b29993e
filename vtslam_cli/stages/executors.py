"""Where ``vtslam batch`` runs each recording's pipeline: here, one after another or in a few processes
(:class:`LocalExecutor`), or on a Ray cluster (:class:`vtslam_cli.stages.ray_executor.RayExecutor`).

Every executor runs the same :func:`vtslam_cli.stages.pipeline.run` on each :class:`Job` and returns one
:class:`JobResult` per job, in the order given; a job that fails is a result with its one-line reason,
never an exception, so one recording cannot stop the others.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import multiprocessing
import os
import queue
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

from vtslam_cli.core.progress import ProgressFn
from vtslam_cli.errors import InputError, VtslamError
from vtslam_cli.stages import pipeline

__all__ = [
    "BatchProgress",
    "Executor",
    "Job",
    "JobResult",
    "LocalExecutor",
    "cpu_count",
    "make_executor",
    "no_batch_progress",
    "prepare_worker",
    "run_job",
]


@dataclasses.dataclass(frozen=True)
class Job:
    """One recording's pipeline: dataset → run folder, with its resolved config."""

    name: str
    dataset: Path
    out_dir: Path
    config: Mapping[str, Mapping[str, Any]]
    until: pipeline.Step = pipeline.Step.LABEL
    overwrite: bool = False


@dataclasses.dataclass(frozen=True)
class JobResult:
    """What one job did: its step reports, or the one-line reason it failed; where its time went."""

    name: str
    reports: tuple[pipeline.StepReport, ...]
    error: str | None
    seconds: float
    step_seconds: Mapping[str, float]  # wall time per step (frames and skipped checks included)

    @property
    def ok(self) -> bool:
        return self.error is None

    @property
    def up_to_date(self) -> bool:
        return self.ok and all(r.skipped for r in self.reports)


class BatchProgress(Protocol):
    """What an executor reports while it works (called from one thread at a time)."""

    def step(self, name: str, step: str, done: int, total: int | None) -> None:
        """Recording ``name`` is at ``done`` of ``total`` in ``step``."""

    def finished(self, result: JobResult) -> None:
        """Recording ``result.name`` is done (or failed)."""


class _Silent:
    def step(self, name: str, step: str, done: int, total: int | None) -> None:
        """Nothing."""

    def finished(self, result: JobResult) -> None:
        """Nothing."""


#: A :class:`BatchProgress` that reports nothing.
no_batch_progress: BatchProgress = _Silent()


class Executor(Protocol):
    """Runs jobs; returns one result per job, in the order of ``jobs``."""

    def run(self, jobs: Sequence[Job], progress: BatchProgress = no_batch_progress) -> list[JobResult]: ...


def cpu_count() -> int:
    """CPUs this process may use (the affinity mask where there is one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def failure_reason(exc: BaseException) -> str:
    """One line: a vtslam error's message, or the type and first line of anything else."""
    text = str(exc).splitlines()[0] if str(exc) else ""
    if isinstance(exc, VtslamError):
        return text or type(exc).__name__
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


StepReporter = Callable[[str, int, int | None], None]


def run_job(job: Job, report: StepReporter | None = None,
            *, embed_source: tuple[Any, int] | None = None) -> JobResult:
    """Run one job's pipeline here; any error becomes the result's reason. ``report(step, done, total)``."""
    started = time.perf_counter()
    seconds: dict[str, float] = {}

    @contextlib.contextmanager
    def timed_step(step: str) -> Iterator[ProgressFn]:
        step_started = time.perf_counter()

        def progress(done: int, total: int | None, note: str = "") -> None:
            if report is not None:
                report(step, done, total)

        try:
            yield progress
        finally:
            seconds[step] = seconds.get(step, 0.0) + time.perf_counter() - step_started

    try:
        reports = pipeline.run(job.config, job.dataset, job.out_dir, until=job.until, overwrite=job.overwrite,
                               progress=timed_step, embed_source=embed_source)
        error = None
    except Exception as exc:  # one recording's failure, whatever it is, must not stop the batch
        reports, error = [], failure_reason(exc)
    total = time.perf_counter() - started
    if error is None:
        seconds = {pipeline.Step.FRAMES.value: max(total - sum(seconds.values()), 0.0), **seconds}
    return JobResult(job.name, tuple(reports), error, total, seconds)


# --- local processes -------------------------------------------------------------------------------------------

def prepare_worker(threads: int | None = None) -> None:
    """Set up a process that runs stages for an executor as the ``vtslam`` command sets up its own: the
    allocator policy (without it the encoder runs 2–2.5× slower, see :mod:`vtslam_cli.allocator`) and,
    when given, the process's share of the CPUs as torch threads."""
    from vtslam_cli.allocator import retain_freed_memory

    retain_freed_memory()
    if threads is not None:
        import torch

        torch.set_num_threads(max(1, threads))


def _run_in_worker(job: Job, events: Any) -> JobResult:
    def report(step: str, done: int, total: int | None) -> None:
        events.put((job.name, step, done, total))

    return run_job(job, report)


@dataclasses.dataclass(frozen=True)
class LocalExecutor:
    """The jobs on this machine: in this process one after another (``workers=1``), or in ``workers`` processes
    started with forkserver (fork is unsafe once torch has started its threads), each with
    ``cpus // workers`` torch threads so that the processes do not oversubscribe the cores."""

    workers: int = 1

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise InputError(f"--workers must be ≥ 1, got {self.workers}")

    def run(self, jobs: Sequence[Job], progress: BatchProgress = no_batch_progress) -> list[JobResult]:
        if self.workers == 1 or len(jobs) <= 1:
            results = []
            for job in jobs:
                result = run_job(job, lambda step, done, total, name=job.name: progress.step(name, step, done, total))
                progress.finished(result)
                results.append(result)
            return results
        return self._in_processes(jobs, progress)

    def _in_processes(self, jobs: Sequence[Job], progress: BatchProgress) -> list[JobResult]:
        method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
        context = multiprocessing.get_context(method)
        if method == "forkserver":  # the server imports the pipeline (torch included) once, and each worker forks
            # from it with the modules loaded; the server runs no torch op, so no thread is forked (no effect
            # if this process has started its forkserver already)
            context.set_forkserver_preload([pipeline.__name__])
        workers = min(self.workers, len(jobs))
        threads = max(1, cpu_count() // workers)
        with context.Manager() as manager:
            events = manager.Queue()
            lock = threading.Lock()
            stop = threading.Event()

            def relay() -> None:
                while not stop.is_set():
                    try:
                        name, step, done, total = events.get(timeout=0.1)
                    except queue.Empty:
                        continue
                    except (EOFError, OSError):  # the manager went away
                        return
                    with lock:
                        progress.step(name, step, done, total)

            relay_thread = threading.Thread(target=relay, name="vtslam-batch-progress", daemon=True)
            relay_thread.start()
            results: dict[int, JobResult] = {}
            try:
                with concurrent.futures.ProcessPoolExecutor(workers, mp_context=context, initializer=prepare_worker,
                                                            initargs=(threads,)) as pool:
                    futures = {pool.submit(_run_in_worker, job, events): i for i, job in enumerate(jobs)}
                    for future in concurrent.futures.as_completed(futures):
                        i = futures[future]
                        try:
                            result = future.result()
                        except Exception as exc:  # the worker process itself died
                            result = JobResult(jobs[i].name, (), f"worker process failed: {failure_reason(exc)}",
                                               0.0, {})
                        results[i] = result
                        with lock:
                            progress.finished(result)
            finally:
                stop.set()
                relay_thread.join()
        return [results[i] for i in range(len(jobs))]


def make_executor(kind: str, *, workers: int | None = None, address: str | None = None) -> Executor:
    """``local`` or ``ray``; Ray is imported only here, so that it stays an optional extra."""
    if kind == "local":
        if address is not None:
            raise InputError("--address is for --executor ray")
        return LocalExecutor(workers or 1)
    if kind == "ray":
        try:
            import ray
            import ray.data  # noqa: F401
        except ImportError:
            raise InputError("--executor ray needs Ray: pip install 'vtslam[ray]' (or 'ray[data]')") from None
        from vtslam_cli.stages.ray_executor import RayExecutor

        executor = RayExecutor(address=address, workers=workers)
        executor.connect()
        return executor
    raise InputError(f"--executor must be local or ray, got {kind!r}")
