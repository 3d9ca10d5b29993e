"""Stage ``embed``: every frame of a run through an image encoder → ``RUN/descriptors.npz``.

Images are decoded and resized in worker threads while the network runs on the previous batch.
Every ``checkpoint_frames`` frames or ``checkpoint_seconds`` of work, whichever comes first, the
finished rows go to ``RUN/.embed-partial/`` with their checksums, so an interrupted run resumes where
it stopped and no kill loses more than that; at the end the chunks are streamed into the NPZ (memory
stays flat in the number of frames) and the partial folder is removed (also by a later run that
finds the descriptors already written).
"""

from __future__ import annotations

import collections
import concurrent.futures
import dataclasses
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

from vtslam_cli.core.appearance.embed import EmbedConfig
from vtslam_cli.core.memory import embed_peak_bytes
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.core.result import Result, Section, stage_title
from vtslam_cli.errors import InputError, ShapeError
from vtslam_cli.io.artefacts import check_lineage, is_fresh, locks_output, read_manifest
from vtslam_cli.io.descriptors import ChunkStore, write_descriptors
from vtslam_cli.io.encoder_files import encoder_identity, load_encoder
from vtslam_cli.io.frames_table import read_frames
from vtslam_cli.io.images import read_image_bgr
from vtslam_cli.io.resources import check_memory
from vtslam_cli.io.schemas import DESCRIPTORS, FRAMES
from vtslam_cli.models.encoders import Encoder, size_for_short_side

__all__ = [
    "PARTIAL_DIR",
    "BlockSource",
    "EmbedOutputs",
    "chunk_spans",
    "encode_images",
    "forward_grouped",
    "run",
    "up_to_date",
]

#: Folder of the resumable chunks, inside the output folder.
PARTIAL_DIR = ".embed-partial"

#: Encodes one chunk's image paths elsewhere (e.g. on a Ray cluster), yielding (B, dim) float32 blocks in order,
#: batched as :func:`encode_images` batches them; the stage writes them exactly as it writes its own.
BlockSource = Callable[[Sequence[str]], Iterator[np.ndarray]]


@dataclasses.dataclass(frozen=True)
class EmbedOutputs:
    """Where the descriptors went and what was done."""

    descriptors_path: Path
    frames: int
    dim: int
    encoder: str  # encoder identity
    skipped: bool  # up to date: nothing computed
    resumed_frames: int  # frames taken from an interrupted run's chunks
    seconds: float  # wall time of this call
    frames_per_s: float  # frames encoded by this call per second (0 when none)

    def as_result(self, run_dir: Path) -> Result:
        """``vtslam embed``'s report of embedding ``run_dir``: one row (frames, dim, encoder, resumed, speed)."""
        columns = ("frames", "dim", "encoder", "resumed", "time", "frames/s")
        row = (str(self.frames), str(self.dim), self.encoder, str(self.resumed_frames), f"{self.seconds:.1f} s",
               "—" if self.skipped else f"{self.frames_per_s:.1f}")
        payload = {"descriptors": str(self.descriptors_path), "frames": self.frames, "dim": self.dim,
                   "encoder": self.encoder, "skipped": self.skipped, "resumed_frames": self.resumed_frames,
                   "seconds": self.seconds, "frames_per_s": self.frames_per_s}
        return Result(payload, (Section(stage_title(f"{run_dir} → {self.descriptors_path}", self.skipped), columns,
                                        (row,), right=tuple(c for c in columns if c != "encoder")),))


def _load(encoder: Encoder, path: str) -> np.ndarray:
    return encoder.preprocess(read_image_bgr(path))


#: Images per forward pass, whatever ``embed.batch_size`` is: a network's output for an image moves in
#: its last bits with the size of the batch it ran in (1e-7, oneDNN picks kernels by batch size), so
#: every pass holds exactly this many (a short one padded) and descriptors are byte-identical across
#: batch sizes, worker counts and a resume that starts mid-way.
FORWARD_ROWS = 8


def forward_grouped(encoder: Encoder, inputs: Sequence[np.ndarray]) -> np.ndarray:
    """Encode a batch whose images may differ in size: passes of ``FORWARD_ROWS`` images of one shape, order kept."""
    groups: dict[tuple[int, ...], list[int]] = collections.defaultdict(list)
    for i, array in enumerate(inputs):
        groups[array.shape].append(i)
    out = np.empty((len(inputs), encoder.dim), np.float32)
    for members in groups.values():
        for start in range(0, len(members), FORWARD_ROWS):
            rows = members[start : start + FORWARD_ROWS]
            padded = [inputs[i] for i in rows] + [inputs[rows[0]]] * (FORWARD_ROWS - len(rows))
            out[rows] = encoder.forward(np.stack(padded))[: len(rows)]
    return out


def encode_images(
    encoder: Encoder, paths: Sequence[str], *, batch_size: int = 16, workers: int = 2
) -> Iterator[np.ndarray]:
    """Descriptors of ``paths`` in order, one (B, dim) float32 block per batch.

    Up to ``workers + 1`` batches are decoded ahead by ``workers`` threads while the encoder runs;
    ``workers=0`` decodes in the calling thread. A corrupt or missing image raises the
    :class:`InputError` of :func:`read_image_bgr` (naming the file) and stops the work in flight.
    """
    if batch_size < 1 or workers < 0:
        raise ShapeError(f"batch_size must be ≥ 1 and workers ≥ 0, got {batch_size} and {workers}")
    batches = [paths[i : i + batch_size] for i in range(0, len(paths), batch_size)]
    if workers == 0:
        for batch in batches:
            yield forward_grouped(encoder, [_load(encoder, p) for p in batch])
        return
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="vtslam-decode")
    try:
        pending: collections.deque[list[concurrent.futures.Future[np.ndarray]]] = collections.deque()
        upcoming = iter(batches)

        def submit_next() -> None:
            batch = next(upcoming, None)
            if batch is not None:
                pending.append([pool.submit(_load, encoder, p) for p in batch])

        for _ in range(workers + 1):
            submit_next()
        while pending:
            inputs = [future.result() for future in pending.popleft()]
            submit_next()
            yield forward_grouped(encoder, inputs)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def chunk_spans(count: int, size: int) -> list[tuple[int, int]]:
    """``[start, end)`` spans of ``size`` frames: a recording's rows in the Ray stream, one resumable chunk each."""
    return [(start, min(start + size, count)) for start in range(0, count, size)]


def _lineage(identity: str, frames_sha256: str) -> tuple[dict[str, str], dict[str, str]]:
    """The config and inputs a descriptors manifest records (what makes it fresh)."""
    return {"encoder": identity}, {FRAMES.name: frames_sha256}


def up_to_date(conf: EmbedConfig, run_dir: Path, out_dir: Path | None = None) -> bool:
    """Whether :func:`run` would skip: the descriptors exist for this encoder and this frames table."""
    run_dir = Path(run_dir)
    frames_manifest = read_manifest(FRAMES.path(run_dir), FRAMES.name, FRAMES.schema_version)
    config, inputs = _lineage(encoder_identity(conf.encoder, short_side_px=conf.short_side_px),
                              frames_manifest.sha256)
    return is_fresh(DESCRIPTORS.path(Path(run_dir if out_dir is None else out_dir)), config, inputs,
                    DESCRIPTORS.schema_version)


# complexity: a stage's steps in order (inputs, skip, resume, encode, write), as STYLE.md's stages read
@locks_output("out_dir", "run_dir")
def run(  # noqa: C901
    conf: EmbedConfig,
    run_dir: Path,
    out_dir: Path | None = None,
    *,
    overwrite: bool = False,
    progress: ProgressFn | None = None,
    encoder: Encoder | None = None,
    block_source: tuple[BlockSource, int] | None = None,
) -> EmbedOutputs:
    """Embed the frames of ``run_dir/frames.parquet`` into ``out_dir/descriptors.npz`` (``out_dir`` = ``run_dir``).

    Skips when the descriptors are up to date (same encoder identity, same frames table); resumes
    from ``out_dir/.embed-partial/`` when an earlier call was interrupted.

    Args:
        conf: the ``embed:`` section.
        run_dir: run folder holding ``frames.parquet``.
        out_dir: where to write (default: ``run_dir``).
        overwrite: recompute even when up to date (finished chunks are discarded too).
        progress: ``progress(frames_done, frames_total, note)``; the note gives frames/s.
        encoder: an already loaded encoder (its identity replaces ``conf.encoder``'s).
        block_source: ``(source, dim)``: ``conf.encoder``'s descriptors computed by ``source`` instead of an encoder
            loaded here (``vtslam batch --executor ray``); everything written is the same.
    """
    started = time.perf_counter()
    report = progress or no_progress
    run_dir = Path(run_dir)
    out_dir = Path(run_dir if out_dir is None else out_dir)
    frames, frames_manifest = read_frames(run_dir)
    check_lineage({FRAMES.name: frames_manifest})
    count = len(frames)
    frames_file = FRAMES.path(run_dir)
    if count == 0:
        raise InputError(f"{frames_file}: the frames table is empty")
    missing = [i for i, p in enumerate(frames.image_path) if p is None]
    if missing:
        what = "has no images" if len(missing) == count else f"has no image for {len(missing)} of {count} frames"
        raise InputError(f"{frames_file}: the dataset {what}; vtslam embed needs the camera frames (std_cam/)")
    paths = [str(p) for p in frames.image_path]

    given = encoder is not None
    identity = encoder.identity if encoder is not None else encoder_identity(
        conf.encoder, short_side_px=conf.short_side_px
    )
    config, inputs = _lineage(identity, frames_manifest.sha256)
    path = DESCRIPTORS.path(out_dir)
    if not overwrite and is_fresh(path, config, inputs, DESCRIPTORS.schema_version):
        ChunkStore(out_dir / PARTIAL_DIR, {}).clear()  # a kill after the final write left it
        report(count, count, "up to date")
        manifest = read_manifest(path, DESCRIPTORS.name, DESCRIPTORS.schema_version)
        dim = int(manifest.extra.get("dim", 0))
        return EmbedOutputs(path, count, dim, identity, skipped=True, resumed_frames=0,
                            seconds=time.perf_counter() - started, frames_per_s=0.0)

    if block_source is not None:  # encoded elsewhere (a Ray cluster): its workers hold the network
        source, dim = block_source
    else:
        input_hw = size_for_short_side(read_image_bgr(paths[0]).shape[:2], conf.short_side_px)
        check_memory(embed_peak_bytes(conf, count, input_hw), f"vtslam embed ({conf.encoder}, batches of "
                     f"{conf.batch_size} at {input_hw[1]}x{input_hw[0]} px)", "lower embed.batch_size, "
                     "embed.workers or embed.short_side_px")
        if encoder is None:
            encoder = load_encoder(conf.encoder, short_side_px=conf.short_side_px)
        dim = encoder.dim
        loaded = encoder

        def source(todo: Sequence[str]) -> Iterator[np.ndarray]:
            return encode_images(loaded, todo, batch_size=conf.batch_size, workers=conf.workers)
    store = ChunkStore(out_dir / PARTIAL_DIR, {"config": config, "inputs": inputs, "frames": count, "dim": dim})
    if overwrite:
        store.clear()
    chunks = store.resumable(dim)
    resumed = chunks[-1][1] if chunks else 0
    encoded = 0
    encode_started = time.perf_counter()
    report(resumed, count, "resuming" if resumed else "")
    chunk_start, chunk_started, blocks = resumed, time.monotonic(), []
    for block in source(paths[resumed:]):
        blocks.append(block)
        encoded += len(block)
        position = resumed + encoded
        if (position - chunk_start >= conf.checkpoint_frames or position == count
                or time.monotonic() - chunk_started >= conf.checkpoint_seconds):
            store.save(chunk_start, np.concatenate(blocks))
            chunks.append((chunk_start, position))
            chunk_start, chunk_started, blocks = position, time.monotonic(), []
        rate = encoded / max(time.perf_counter() - encode_started, 1e-9)
        report(position, count, f"{rate:.1f} frames/s")

    def merged() -> Iterator[np.ndarray]:
        for start, end in chunks:
            block = store.load(start, end, dim)
            if block is None:
                raise InputError(f"{store.folder}: chunk {start}-{end} changed while embedding; rerun vtslam embed")
            yield block

    extra = {
        "encoder": identity,
        "encoder_name": None if given else conf.encoder,  # what load_encoder() takes to make more of them
        "dim": dim,
        "frames": count,
        "short_side_px": conf.short_side_px,
        "batch_size": conf.batch_size,
        "workers": conf.workers,
        "odometry": frames_manifest.extra.get("odometry"),  # the recording's simulated odometry, carried along
    }
    write_descriptors(path, merged(), count=count, dim=dim, frame=np.arange(count, dtype=np.int64),
                      stage="embed", config=config, inputs=inputs, extra=extra)
    store.clear()
    seconds = time.perf_counter() - started
    encode_seconds = time.perf_counter() - encode_started
    return EmbedOutputs(path, count, dim, identity, skipped=False, resumed_frames=resumed, seconds=seconds,
                        frames_per_s=encoded / encode_seconds if encoded else 0.0)
