"""``RUN/descriptors.npz`` (written chunk by chunk, so memory stays flat in the number of frames) and the
resumable chunk store of an interrupted ``vtslam embed`` (``RUN/.embed-partial/``).

The NPZ is what :func:`vtslam_cli.io.artefacts.write_arrays` would write — an uncompressed zip of
``descriptors.npy`` (N, D) float32 L2-normalised and ``frame.npy`` (N,) int64 — but its rows are
streamed in, never held all at once.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import re
import shutil
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vtslam_cli.errors import ArtefactError, ShapeError
from vtslam_cli.io.artefacts import Manifest, atomic_path, file_sha256, read_arrays, write_json, write_manifest
from vtslam_cli.io.schemas import DESCRIPTORS

__all__ = ["ChunkStore", "Descriptors", "read_descriptors", "read_frame_descriptors", "write_descriptors"]


@dataclasses.dataclass(frozen=True)
class Descriptors:
    """A run's per-frame descriptors."""

    descriptors: np.ndarray  # (N, D) float32, unit rows
    frame: np.ndarray  # (N,) int64, frame index of each row
    manifest: Manifest

    @property
    def encoder(self) -> str:
        """Identity of the encoder that made them (name, weights checksum, input size)."""
        return str(self.manifest.extra.get("encoder", ""))


def write_descriptors(
    path: Path,
    chunks: Iterable[np.ndarray],
    *,
    count: int,
    dim: int,
    frame: np.ndarray,
    stage: str,
    config: Mapping[str, Any],
    inputs: Mapping[str, str],
    extra: Mapping[str, Any] | None = None,
) -> Manifest:
    """Stream ``chunks`` of (k, dim) float32 rows into ``path`` (atomically), then its manifest.

    Args:
        path: the NPZ to write.
        chunks: row blocks in order; together exactly ``count`` rows.
        count: total rows N.
        dim: row length D.
        frame: (N,) frame index of each row.
    """
    frame = np.asarray(frame, dtype=np.int64)
    if frame.shape != (count,):
        raise ShapeError(f"frame must be ({count},), got {frame.shape}")
    header = {"descr": np.lib.format.dtype_to_descr(np.dtype("<f4")), "fortran_order": False, "shape": (count, dim)}
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED, allowZip64=True) as archive:
        with archive.open("descriptors.npy", "w", force_zip64=True) as handle:
            np.lib.format.write_array_header_1_0(handle, header)
            written = 0
            for chunk in chunks:
                block = np.ascontiguousarray(chunk, dtype="<f4")
                if block.ndim != 2 or block.shape[1] != dim:
                    raise ShapeError(f"descriptor chunk must be (k, {dim}), got {block.shape}")
                written += len(block)
                if written > count:
                    raise ShapeError(f"more than the {count} descriptor rows announced")
                handle.write(block.tobytes())
            if written != count:
                raise ShapeError(f"{written} descriptor rows written, {count} announced")
        with archive.open("frame.npy", "w") as handle:
            np.lib.format.write_array(handle, frame, allow_pickle=False)
    return write_manifest(
        path, artefact=DESCRIPTORS.name, schema_version=DESCRIPTORS.schema_version, stage=stage,
        config=config, inputs=inputs, extra=extra,
    )


def read_descriptors(run_dir: Path) -> Descriptors:
    """Read and check ``RUN/descriptors.npz``: present, intact, (N, D) float32 with (N,) int64 frames."""
    path = DESCRIPTORS.path(run_dir)
    arrays, manifest = read_arrays(path, DESCRIPTORS.name, DESCRIPTORS.schema_version)
    desc, frame = arrays.get("descriptors"), arrays.get("frame")
    if desc is None or frame is None:
        raise ArtefactError(f"{path}: needs arrays 'descriptors' and 'frame', has {sorted(arrays)}")
    if desc.ndim != 2 or desc.dtype != np.float32 or frame.shape != (len(desc),) or frame.dtype != np.int64:
        raise ArtefactError(f"{path}: descriptors {desc.shape} {desc.dtype} and frame {frame.shape} {frame.dtype} "
                            "do not form (N, D) float32 and (N,) int64")
    return Descriptors(desc, frame, manifest)


def read_frame_descriptors(run_dir: Path, n_frames: int | None = None) -> np.ndarray:
    """``RUN/descriptors.npz``'s (N, D) rows in frame order, checked to cover frames 0 … ``n_frames`` − 1 once
    (``n_frames`` None: as many frames as there are rows)."""
    found = read_descriptors(run_dir)
    n_frames = len(found.frame) if n_frames is None else n_frames
    frames = np.arange(n_frames)
    if len(found.frame) == n_frames and np.array_equal(found.frame, frames):
        return found.descriptors
    if len(found.frame) == n_frames and np.array_equal(np.sort(found.frame), frames):
        return found.descriptors[np.argsort(found.frame)]
    raise ArtefactError(f"{DESCRIPTORS.path(run_dir)}: descriptors cover {len(found.frame)} frames, the frames "
                        f"table has {n_frames}; rerun vtslam embed")


class ChunkStore:
    """Finished chunks of an interrupted run: ``chunk-<start>-<end>.npy`` (rows start…end-1) plus ``state.json``.

    ``state.json`` records the key the chunks were made under (configuration, inputs) and the SHA-256
    of every chunk; a store opened under another key, or whose state cannot be read, starts empty, and
    a chunk whose bytes no longer match is computed again. Chunks end wherever a checkpoint fell (by
    frames or by time), so a resumed run continues from the end of the intact chunks that start at row 0.
    """

    STATE = "state.json"

    def __init__(self, folder: Path, key: Mapping[str, Any]) -> None:
        self.folder = Path(folder)
        self.key = json.loads(json.dumps(dict(key)))
        self._checksums: dict[tuple[int, int], str] = {}
        state = self._read_state()
        if state is not None and state.get("key") == self.key:
            self._checksums = state["chunks"]
        elif self.folder.exists():
            self.clear()

    def _read_state(self) -> dict[str, Any] | None:
        """The state file, or None when it is missing, not UTF-8, not JSON or not of this layout."""
        try:
            state = json.loads((self.folder / self.STATE).read_text(encoding="utf-8"))
        except (OSError, ValueError):  # ValueError: bad JSON or bytes that are not UTF-8
            return None
        chunks = state.get("chunks") if isinstance(state, dict) else None
        if not isinstance(chunks, dict):
            return None
        ranges: dict[tuple[int, int], str] = {}
        for name, checksum in chunks.items():
            match = _RANGE.match(str(name))
            if match is None or not isinstance(checksum, str):
                return None
            ranges[int(match[1]), int(match[2])] = checksum
        return {"key": state.get("key"), "chunks": ranges}

    def _path(self, start: int, end: int) -> Path:
        return self.folder / f"chunk-{start:09d}-{end:09d}.npy"

    def load(self, start: int, end: int, dim: int) -> np.ndarray | None:
        """Rows ``start…end-1`` as (end-start, dim) float32 if stored intact, else None."""
        path, checksum = self._path(start, end), self._checksums.get((start, end))
        if checksum is None or not path.is_file() or file_sha256(path) != checksum:
            return None
        try:
            block = np.load(path, allow_pickle=False)
        except (ValueError, OSError):
            return None
        return block if block.shape == (end - start, dim) and block.dtype == np.float32 else None

    def resumable(self, dim: int) -> list[tuple[int, int]]:
        """The intact chunks that follow each other from row 0, in order: what a resumed run reuses."""
        ranges: list[tuple[int, int]] = []
        position = 0
        for start, end in sorted(self._checksums):
            if start != position:
                continue
            if self.load(start, end, dim) is None:
                break
            ranges.append((start, end))
            position = end
        return ranges

    def save(self, start: int, block: np.ndarray) -> None:
        """Store the rows of ``block`` as rows ``start…`` (atomically), then record the checksum."""
        self.folder.mkdir(parents=True, exist_ok=True)
        end = start + len(block)
        path = self._path(start, end)
        with atomic_path(path) as tmp, open(tmp, "wb") as handle:
            np.save(handle, np.ascontiguousarray(block, dtype=np.float32), allow_pickle=False)
        self._checksums[start, end] = file_sha256(path)
        chunks = {f"{a}-{b}": checksum for (a, b), checksum in sorted(self._checksums.items())}
        write_json(self.folder / self.STATE, {"key": self.key, "chunks": chunks})

    def __len__(self) -> int:
        return len(self._checksums)

    def clear(self) -> None:
        """Remove the store's folder."""
        self._checksums = {}
        with contextlib.suppress(FileNotFoundError):
            shutil.rmtree(self.folder)


_RANGE = re.compile(r"^(\d+)-(\d+)$")
