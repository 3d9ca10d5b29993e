"""``vtslam batch --executor ray``: the batch on a Ray cluster (an optional extra: ``pip install 'vtslam[ray]'``).

* The cheap stages run as one Ray task per recording: ``frames`` first, then, once a recording's
  descriptors are written, ``segment → build-graph → label``, each as :func:`pipeline.run` there.
* The embed stage of every recording whose descriptors are stale runs as one Ray Data pipeline: a row is
  one resumable chunk of a recording's image paths (``embed.checkpoint_frames``), which an actor encodes
  as the local stage does (batches of ``embed.batch_size``, images decoded ahead by ``embed.workers``
  threads), so every descriptor comes out of the same forward pass; ``map_batches`` with a class keeps
  the encoder resident in a pool of actors (one GPU each when the cluster has GPUs), which read their
  images themselves, so no node ever holds more than a few batches of images and a few chunks of
  descriptors. The driver consumes the stream in order and hands each recording's blocks to
  :func:`embed_stage.run`, which writes ``descriptors.npz`` and its manifest as it does locally.

Every node must see the datasets and the output folder at the same paths (a shared file system).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np
import ray
import ray.data

from vtslam_cli.allocator import with_single_arena
from vtslam_cli.core.appearance.embed import EmbedConfig
from vtslam_cli.errors import InputError, VtslamError
from vtslam_cli.io.config import stage_config
from vtslam_cli.io.frames_table import read_frames
from vtslam_cli.stages import embed as embed_stage
from vtslam_cli.stages import pipeline
from vtslam_cli.stages.executors import (
    BatchProgress,
    Job,
    JobResult,
    failure_reason,
    no_batch_progress,
    prepare_worker,
    run_job,
)

__all__ = ["ActorPlan", "EmbedActor", "RayExecutor", "actor_plan"]

#: Object store of a cluster this executor starts itself: the stream holds only paths and descriptors.
LOCAL_OBJECT_STORE_BYTES = 256 * 1024**2


def _remote_job(job: Job) -> JobResult:
    """One recording's pipeline (up to ``job.until``) in a Ray worker."""
    prepare_worker()
    return run_job(job)


class EmbedActor:
    """Holds one encoder for its lifetime; each call encodes rows of image paths (one resumable chunk each).

    A row is encoded as the local stage encodes it (:func:`embed_stage.encode_images`: batches of the
    recording's ``embed.batch_size``, images decoded ahead by ``decode_workers`` threads while the network
    runs), so every descriptor comes out of the same forward pass as in ``vtslam embed``.
    """

    def __init__(self, encoder: str, short_side_px: int, threads: int, decode_workers: int,
                 device: str = "cpu") -> None:
        from vtslam_cli.io.encoder_files import load_encoder

        prepare_worker(threads)
        self.encoder = load_encoder(encoder, short_side_px=short_side_px, device=device)
        self.decode_workers = decode_workers

    def __call__(self, batch: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        descriptors, errors = [], []
        for paths, size in zip(batch["paths"], batch["batch_size"], strict=True):
            try:
                blocks = embed_stage.encode_images(self.encoder, [str(p) for p in paths], batch_size=int(size),
                                                   workers=self.decode_workers)
                descriptors.append(np.concatenate(list(blocks)).tobytes())
                errors.append("")
            except VtslamError as exc:  # that recording fails, not the stream
                descriptors.append(b"")
                errors.append(failure_reason(exc))
        return {"job": batch["job"], "first": batch["first"], "dim": np.full(len(errors), self.encoder.dim),
                "descriptors": np.array(descriptors, dtype=object), "error": np.array(errors, dtype=object)}


@dataclasses.dataclass(frozen=True)
class ActorPlan:
    """How many embed actors the stream runs, what each holds, and where its encoder runs."""

    actors: int
    cpus: int
    gpus: int
    device: str


def actor_plan(resources: Mapping[str, float]) -> ActorPlan:
    """One encoder per GPU (running on it) when the cluster has GPUs, else one single-threaded encoder per CPU.

    Without GPUs the local pool's layout is kept (one torch thread per core): embed is nearly all of a
    recording's time (bench_batch), and the stages after it queue behind the stream. With GPUs, decoding
    bounds an actor (150–250 frames/s per CPU thread against thousands on the GPU), so each GPU actor gets
    half of its share of the cluster's CPUs for decode threads; the other half is left to the per-recording
    tasks, which a fast encoder keeps busy.
    """
    gpus = int(resources.get("GPU", 0))
    cpus = max(1, int(resources.get("CPU", 1)))
    if gpus:
        return ActorPlan(actors=gpus, cpus=max(1, cpus // (2 * gpus)), gpus=1, device="cuda")
    return ActorPlan(actors=cpus, cpus=1, gpus=0, device="cpu")


@dataclasses.dataclass
class _Stream:
    """The embed pipeline's output, consumed in order by one recording after another."""

    rows: Iterator[dict[str, Any]]
    pending: dict[str, Any] | None = None

    def _next(self) -> dict[str, Any] | None:
        row = self.pending if self.pending is not None else next(self.rows, None)
        self.pending = None
        return row

    @property
    def dim(self) -> int:
        """The descriptor length (the first row says it; the driver need not load the network)."""
        if self.pending is None:
            self.pending = next(self.rows, None)
        if self.pending is None:
            raise InputError("the embed stream is empty")
        return int(self.pending["dim"])

    def blocks(self, job: int, first: int, count: int) -> Iterator[np.ndarray]:
        """The descriptors of frames ``first … first+count-1`` of ``job``; rows before them are passed over, and
        a row that begins before ``first`` (a chunk this recording resumed inside) gives its tail."""
        end = first + count
        while first < end:
            row = self._next()
            if row is None:
                raise InputError(f"the embed stream ended before frame {first}")
            row_job, row_first = int(row["job"]), int(row["first"])
            if row_job < job:
                continue  # a recording that failed
            if row_job != job or row_first > first:
                self.pending = row
                raise InputError(f"the embed stream has no batch at frame {first}")
            if row["error"]:
                raise InputError(str(row["error"]))
            block = np.frombuffer(row["descriptors"], dtype=np.float32).reshape(-1, int(row["dim"]))
            if row_first + len(block) <= first:
                continue  # a chunk this recording resumed from its partial folder
            block = block[first - row_first :]
            first += len(block)
            yield block


def _combine(framed: JobResult, embedded: JobResult | None, rest: JobResult) -> JobResult:
    """One recording's result from its frames task, the driver's embed step (if it ran) and its remaining task."""
    earlier = [framed] + ([embedded] if embedded is not None else [])
    done = {r.step for e in earlier for r in e.reports}
    reports = tuple(r for e in earlier for r in e.reports if e is framed or r.step is not pipeline.Step.FRAMES)
    reports += tuple(r for r in rest.reports if r.step not in done)
    seconds = {**rest.step_seconds}
    for e in earlier:
        seconds.update({k: v for k, v in e.step_seconds.items() if k in {r.step.value for r in e.reports}
                        and (e is framed or k != pipeline.Step.FRAMES.value)})
    return JobResult(rest.name, reports if rest.ok else (), rest.error, sum(seconds.values()), seconds)


@contextlib.contextmanager
def _environment_variable(name: str, value: str) -> Iterator[None]:
    """``os.environ[name]`` is ``value`` inside the block (what processes started there inherit), then as before."""
    before = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if before is None:
            del os.environ[name]
        else:
            os.environ[name] = before


@dataclasses.dataclass
class RayExecutor:
    """The jobs on a Ray cluster at ``address`` (None: a local one with ``workers`` CPUs, default all)."""

    address: str | None = None
    workers: int | None = None

    def connect(self) -> None:
        """Join the cluster (or start a local one); a cluster that cannot be reached is one line, exit 2."""
        if ray.is_initialized():
            return
        options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
        # Ray Data calls the encoder from a thread of its own: without one shared malloc arena that thread maps
        # and unmaps every activation and embeds 2.2x slower (vtslam_cli.allocator). glibc reads the setting
        # when a process starts: a local cluster's processes inherit it from here; a running cluster's
        # workers get it through the job's runtime environment.
        tunables = with_single_arena(os.environ)["GLIBC_TUNABLES"]
        inherited: contextlib.AbstractContextManager[None] = contextlib.nullcontext()
        if self.address is None:
            options.update(num_cpus=self.workers, object_store_memory=LOCAL_OBJECT_STORE_BYTES)
            inherited = _environment_variable("GLIBC_TUNABLES", tunables)
        else:
            options["runtime_env"] = {"env_vars": {"GLIBC_TUNABLES": tunables}}
        try:
            with inherited:
                ray.init(address=self.address, **options)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise InputError(f"cannot reach the Ray cluster at {self.address}: {str(exc).splitlines()[0]}") from None

    def run(self, jobs: Sequence[Job], progress: BatchProgress = no_batch_progress) -> list[JobResult]:
        self.connect()
        remote = ray.remote(num_cpus=1, max_retries=0)(_remote_job)
        framed = ray.get([remote.remote(dataclasses.replace(job, until=pipeline.Step.FRAMES)) for job in jobs])
        results: dict[int, JobResult] = {}
        embedded: dict[int, JobResult] = {}
        rest: dict[Any, int] = {}
        stale: list[int] = []
        for i, (job, result) in enumerate(zip(jobs, framed, strict=True)):
            if not result.ok or job.until is pipeline.Step.FRAMES:
                results[i] = result
                progress.finished(result)
            elif job.overwrite or not embed_stage.up_to_date(stage_config(job.config, EmbedConfig), job.out_dir):
                stale.append(i)
            else:
                rest[remote.remote(job)] = i
        for i, result in self._embed(jobs, stale, progress):
            if result.ok and jobs[i].until is not pipeline.Step.EMBED:
                embedded[i] = result
                rest[remote.remote(jobs[i])] = i  # its remaining stages start at once
            else:
                results[i] = _combine(framed[i], None, result)
                progress.finished(results[i])
        while rest:
            done, _ = ray.wait(list(rest), num_returns=1)
            i = rest.pop(done[0])
            try:
                result = _combine(framed[i], embedded.get(i), ray.get(done[0]))
            except Exception as exc:  # the task itself died (a worker lost, say)
                result = JobResult(jobs[i].name, (), f"Ray task failed: {failure_reason(exc)}", 0.0, {})
            results[i] = result
            progress.finished(result)
        return [results[i] for i in range(len(jobs))]

    def _embed(self, jobs: Sequence[Job], stale: list[int],
               progress: BatchProgress = no_batch_progress) -> Iterator[tuple[int, JobResult]]:
        """Embed the stale recordings on Ray Data, yielding each one's result as soon as it is written."""
        confs = {i: stage_config(jobs[i].config, EmbedConfig) for i in stale}
        groups: dict[tuple[str, int], list[int]] = {}
        for i in stale:  # one stream per encoder (a batch normally has one)
            groups.setdefault((confs[i].encoder, confs[i].short_side_px), []).append(i)
        for (encoder, short_side_px), members in groups.items():
            rows: list[dict[str, Any]] = []
            paths: dict[int, list[str]] = {}
            for i in members:
                frames, _ = read_frames(jobs[i].out_dir)
                if any(p is None for p in frames.image_path):
                    continue  # no rows: the embed stage on the driver says which frames lack images
                paths[i] = [str(p) for p in frames.image_path]
                rows.extend({"job": i, "first": start, "paths": paths[i][start:end], "batch_size": confs[i].batch_size}
                            for start, end in embed_stage.chunk_spans(len(paths[i]), confs[i].checkpoint_frames))
            decode_workers = max(confs[i].workers for i in members)
            stream = _Stream(self._stream(rows, encoder, short_side_px, decode_workers) if rows else iter(()))
            for i in members:
                job = jobs[i]
                index = {p: k for k, p in enumerate(paths.get(i, []))}

                def source(chunk: Sequence[str], i: int = i, index: dict[str, int] = index,
                           stream: _Stream = stream) -> Iterator[np.ndarray]:
                    return stream.blocks(i, index[chunk[0]], len(chunk))

                def report(step: str, done: int, total: int | None, name: str = job.name) -> None:
                    progress.step(name, step, done, total)

                try:
                    embed_source = (source, stream.dim) if i in paths else None
                except Exception as exc:  # the stream could not start (an actor failed to load the encoder, say)
                    yield i, JobResult(job.name, (), failure_reason(exc), 0.0, {})
                    continue
                yield i, run_job(dataclasses.replace(job, until=pipeline.Step.EMBED), report,
                                 embed_source=embed_source)

    def _stream(self, rows: list[dict[str, Any]], encoder: str, short_side_px: int,
                decode_workers: int) -> Iterator[dict[str, Any]]:
        context = ray.data.DataContext.get_current()
        context.execution_options.preserve_order = True
        context.enable_progress_bars = False
        plan = actor_plan(ray.cluster_resources())
        # The remaining stages run as plain tasks beside the stream: Ray Data keeps to its actors' share.
        context.execution_options.resource_limits = ray.data.ExecutionResources(
            cpu=plan.actors * plan.cpus, gpu=plan.actors * plan.gpus)
        logging.getLogger("ray.data").setLevel(logging.WARNING)  # its per-dataset notes are not the user's business
        per_actor: dict[str, Any] = {"num_cpus": plan.cpus, **({"num_gpus": plan.gpus} if plan.gpus else {})}
        dataset = ray.data.from_items(rows, override_num_blocks=max(1, min(len(rows), 4 * plan.actors))).map_batches(
            EmbedActor, fn_constructor_kwargs={"encoder": encoder, "short_side_px": short_side_px, "threads": 1,
                                               "decode_workers": max(decode_workers, plan.cpus),
                                               "device": plan.device},
            batch_size=1, batch_format="numpy", compute=ray.data.ActorPoolStrategy(size=plan.actors), **per_actor)
        return iter(dataset.iter_rows())
