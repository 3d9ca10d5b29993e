"""Self-describing artefacts: Parquet tables and NPZ arrays, each with a JSON manifest.

Every artefact ``name.ext`` has a manifest ``name.manifest.json`` holding the stage that wrote it,
its schema and version, the resolved configuration, the checksums of its inputs, its own checksum,
the package version and the time. Writes go to a temporary file that is renamed into place, and the
manifest is written last, so a reader never accepts a half-written artefact. A write that fails for
want of space or permission is one :class:`ArtefactError` naming the file (its temporary removed);
the temporaries a killed process left beside it go with the next successful write.

A stage that writes a folder holds its lock (``.vtslam.lock``: the holder's pid and command), so two
writers never interleave; a lock whose process is gone is taken over. Readers take no lock.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as dt
import functools
import hashlib
import inspect
import io
import json
import os
import re
import sys
import time
import zipfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from vtslam_cli import __version__
from vtslam_cli.errors import ArtefactError
from vtslam_cli.io.write_errors import is_write_error, write_error

__all__ = [
    "LOCK_FILE",
    "Manifest",
    "atomic_path",
    "check_lineage",
    "check_writable",
    "file_sha256",
    "folder_lock",
    "is_fresh",
    "locks_output",
    "manifest_path",
    "read_arrays",
    "read_manifest",
    "read_table",
    "write_arrays",
    "write_json",
    "write_manifest",
    "write_table",
]

F = TypeVar("F", bound=Callable[..., Any])

#: The lock file of a folder being written.
LOCK_FILE = ".vtslam.lock"

_TEMPORARY = re.compile(r"^\..+\.tmp-(?P<pid>\d+)$")


@dataclasses.dataclass(frozen=True)
class Manifest:
    """What an artefact is, how it was made and from what."""

    artefact: str
    schema_version: int
    stage: str
    config: dict[str, Any]
    inputs: dict[str, str]
    sha256: str
    package_version: str = __version__
    created: str = ""
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)


def manifest_path(path: Path) -> Path:
    """``run/nodes.parquet`` → ``run/nodes.manifest.json``."""
    return path.with_name(f"{path.name.split('.')[0]}.manifest.json")


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes, read in chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def json_sha256(payload: object) -> str:
    """Hex SHA-256 of ``payload`` as canonical JSON (sorted keys; what JSON cannot hold, as ``str``): the one
    content key of configurations and cache entries."""
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


def _make_folder(folder: Path) -> None:
    """Create ``folder`` (and its parents), or raise the one-line error of why it cannot be."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise ArtefactError(f"{folder}: exists and is not a folder; choose another output folder") from None
    except OSError as exc:
        if is_write_error(exc):
            raise write_error(folder, exc, "the folder") from None
        raise


def check_writable(folder: Path, what: str = "") -> Path:
    """Make sure ``folder`` exists and takes a new file, before any work is done for it."""
    folder = Path(folder)
    _make_folder(folder)
    probe = folder / f".vtslam-probe.tmp-{os.getpid()}"
    try:
        probe.touch()
    except OSError as exc:
        if is_write_error(exc):
            raise write_error(folder, exc, what or "into the folder") from None
        raise
    probe.unlink()
    return folder


def _process_alive(pid: int) -> bool:
    """True when process ``pid`` runs (a zombie, killed but not yet reaped, counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rsplit(")", 1)[-1].split()[0] != "Z"


def remove_stale_temporaries(folder: Path) -> None:
    """Remove ``.NAME.tmp-PID`` files in ``folder`` whose process is gone (left by a kill)."""
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for entry in entries:
        match = _TEMPORARY.match(entry.name)
        if match is None or int(match["pid"]) == os.getpid() or _process_alive(int(match["pid"])):
            continue
        with contextlib.suppress(OSError):
            if entry.is_dir(follow_symlinks=False):
                continue
            os.unlink(entry.path)


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary sibling path; on success it replaces ``path``, on failure it is removed.

    A write the file system refuses (no space, read-only, no permission) becomes one
    :class:`ArtefactError` naming ``path``; ``path`` itself is left as it was.
    """
    _make_folder(path.parent)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        if is_write_error(exc):
            raise write_error(path, exc) from None
        raise
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
    remove_stale_temporaries(path.parent)


#: Folders this process holds the lock of, with how deeply (a stage inside ``vtslam run`` nests).
_HELD: dict[Path, int] = {}


def _read_lock(lock: Path) -> dict[str, Any] | None:
    try:
        holder = json.loads(lock.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return holder if isinstance(holder, dict) and isinstance(holder.get("pid"), int) else None


def _take_lock(folder: Path) -> None:
    """Create ``folder/.vtslam.lock`` for this process, taking over one whose process is gone."""
    lock = folder / LOCK_FILE
    payload = json.dumps({
        "pid": os.getpid(),
        "command": " ".join(["vtslam", *sys.argv[1:]]),
        "started": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
    })
    for _ in range(3):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            holder = _read_lock(lock)
            if holder is None:
                with contextlib.suppress(OSError):
                    if time.time() - lock.stat().st_mtime < 5.0:  # being written by its taker right now
                        time.sleep(0.5)
                        continue
            elif _process_alive(holder["pid"]) and holder["pid"] != os.getpid():
                raise ArtefactError(
                    f"{folder}: being written by process {holder['pid']} ({holder.get('command', '?')}, since "
                    f"{holder.get('started', '?')}); wait for it to finish, or stop it"
                ) from None
            with contextlib.suppress(FileNotFoundError):  # its holder is gone: take it over
                lock.unlink()
            continue
        except OSError as exc:
            if is_write_error(exc):
                raise write_error(folder, exc, "into the folder") from None
            raise
        try:
            os.write(fd, payload.encode("utf-8"))
        except OSError as exc:
            os.close(fd)
            lock.unlink(missing_ok=True)
            if is_write_error(exc):
                raise write_error(folder, exc, "into the folder") from None
            raise
        os.close(fd)
        return
    raise ArtefactError(f"{lock}: could not take the folder's lock; another vtslam is starting on it")


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[Path]:
    """Hold ``folder``'s write lock for the block (created if missing; reentrant within a process).

    A second writer is refused with one line naming the holder's pid and command; the lock of a
    process that no longer runs (killed) is taken over. Also checks early that the folder is writable;
    a folder it had to create and that is still empty at the end is removed.
    """
    folder = Path(folder)
    created = not folder.exists()
    _make_folder(folder)
    key = folder.resolve()
    if key in _HELD:
        _HELD[key] += 1
        try:
            yield folder
        finally:
            _HELD[key] -= 1
        return
    _take_lock(folder)
    _HELD[key] = 1
    try:
        yield folder
    finally:
        del _HELD[key]
        holder = _read_lock(folder / LOCK_FILE)
        if holder is not None and holder["pid"] == os.getpid():
            with contextlib.suppress(OSError):
                (folder / LOCK_FILE).unlink()
        if created:  # refused before writing anything: leave no empty folder behind
            with contextlib.suppress(OSError):
                folder.rmdir()


def locks_output(*folder_args: str) -> Callable[[F], F]:
    """Decorate a stage's ``run``: it holds the lock of the first of ``folder_args`` that is given (not None).

    The first name is the output folder (created if missing); the others are the input folders it
    defaults to, which are locked only when they exist.
    """

    def decorate(stage: F) -> F:
        signature = inspect.signature(stage)

        @functools.wraps(stage)
        def locked(*args: Any, **kwargs: Any) -> Any:
            bound = signature.bind(*args, **kwargs)
            bound.apply_defaults()
            name = next(name for name in folder_args if bound.arguments.get(name) is not None)
            folder = Path(bound.arguments[name])
            if name != folder_args[0] and not folder.is_dir():
                return stage(*args, **kwargs)  # an input folder that is missing: the stage says so
            with folder_lock(folder):
                return stage(*args, **kwargs)

        return locked  # type: ignore[return-value]

    return decorate


def write_json(path: Path, payload: Mapping[str, Any]) -> Path:
    """Write JSON atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(payload, indent=2, sort_keys=True, default=_json_default), encoding="utf-8")
    return path


def _json_default(value: Any) -> Any:
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "value"):
        return value.value
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def write_manifest(
    path: Path,
    *,
    artefact: str,
    schema_version: int,
    stage: str,
    config: Mapping[str, Any],
    inputs: Mapping[str, str],
    extra: Mapping[str, Any] | None = None,
) -> Manifest:
    """Write the manifest of the (already written) artefact at ``path``."""
    manifest = Manifest(
        artefact=artefact,
        schema_version=schema_version,
        stage=stage,
        config=json.loads(json.dumps(dict(config), default=_json_default)),
        inputs=dict(inputs),
        sha256=file_sha256(path),
        created=dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        extra=json.loads(json.dumps(dict(extra or {}), default=_json_default)),
    )
    write_json(manifest_path(path), dataclasses.asdict(manifest))
    return manifest


def read_manifest(path: Path, artefact: str | None = None, schema_version: int | None = None) -> Manifest:
    """Read and check the manifest of ``path``: present, of the expected kind and version, checksum matching."""
    if not path.exists():
        if not path.parent.is_dir():
            raise ArtefactError(f"{path.parent}: no such run folder")
        raise ArtefactError(f"{path}: artefact not found (run the stage that writes it first)")
    mpath = manifest_path(path)
    if not mpath.exists():
        raise ArtefactError(f"{path}: no manifest {mpath.name}; not written by vtslam or interrupted")
    try:
        raw = json.loads(mpath.read_text(encoding="utf-8"))
        manifest = Manifest(**raw)
    except UnicodeDecodeError:
        raise ArtefactError(f"{mpath}: unreadable manifest (not UTF-8 text)") from None
    except (json.JSONDecodeError, TypeError) as exc:
        raise ArtefactError(f"{mpath}: unreadable manifest ({exc})") from None
    except OSError as exc:
        raise ArtefactError(f"{mpath}: unreadable manifest ({exc.strerror})") from None
    _check_manifest_types(manifest, mpath)
    if artefact is not None and manifest.artefact != artefact:
        raise ArtefactError(f"{path}: is a {manifest.artefact!r} artefact, expected {artefact!r}")
    if schema_version is not None and manifest.schema_version != schema_version:
        raise ArtefactError(
            f"{path}: schema version {manifest.schema_version}, this vtslam reads {schema_version}; "
            "rerun the stage that wrote it"
        )
    actual = file_sha256(path)
    if actual != manifest.sha256:
        raise ArtefactError(f"{path}: checksum does not match its manifest (truncated or modified)")
    return manifest


_MANIFEST_TYPES = {
    "artefact": str, "schema_version": int, "stage": str, "config": dict, "inputs": dict, "sha256": str,
    "package_version": str, "created": str, "extra": dict,
}


def _check_manifest_types(manifest: Manifest, mpath: Path) -> None:
    """Refuse a manifest whose fields are JSON of the wrong kind (``extra`` a list, a version a string …)."""
    for name, kind in _MANIFEST_TYPES.items():
        value = getattr(manifest, name)
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise ArtefactError(f"{mpath}: unreadable manifest ({name} is {type(value).__name__}, not {kind.__name__})")
    if not all(isinstance(v, str) for v in manifest.inputs.values()):
        raise ArtefactError(f"{mpath}: unreadable manifest (inputs must map names to checksums)")


def write_table(
    path: Path,
    table: pa.Table,
    *,
    artefact: str,
    schema_version: int,
    stage: str,
    config: Mapping[str, Any],
    inputs: Mapping[str, str],
    extra: Mapping[str, Any] | None = None,
) -> Manifest:
    """Write a Parquet table and its manifest atomically."""
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return write_manifest(
        path, artefact=artefact, schema_version=schema_version, stage=stage,
        config=config, inputs=inputs, extra=extra,
    )


def read_table(path: Path, artefact: str, schema_version: int) -> tuple[pa.Table, Manifest]:
    """Read a checked Parquet artefact.

    Through ``ParquetFile``, not ``pq.read_table``: the latter imports ``pyarrow.dataset`` (about 40 ms of
    every cold command) for a single file that needs none of it.
    """
    manifest = read_manifest(path, artefact, schema_version)
    try:
        with pq.ParquetFile(path) as parquet:
            table = parquet.read()
    except (pa.ArrowInvalid, OSError) as exc:
        raise ArtefactError(f"{path}: not a readable Parquet file ({exc})") from None
    return table, manifest


def write_arrays(
    path: Path,
    arrays: Mapping[str, np.ndarray],
    *,
    artefact: str,
    schema_version: int,
    stage: str,
    config: Mapping[str, Any],
    inputs: Mapping[str, str],
    extra: Mapping[str, Any] | None = None,
) -> Manifest:
    """Write arrays to an uncompressed NPZ and its manifest atomically (no pickled objects)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        np.savez(handle, **{k: np.asarray(v) for k, v in arrays.items()})
    return write_manifest(
        path, artefact=artefact, schema_version=schema_version, stage=stage,
        config=config, inputs=inputs, extra=extra,
    )


def read_arrays(path: Path, artefact: str, schema_version: int) -> tuple[dict[str, np.ndarray], Manifest]:
    """Read a checked NPZ artefact, refusing pickled object arrays."""
    manifest = read_manifest(path, artefact, schema_version)
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {key: npz[key] for key in npz.files}
    except (ValueError, OSError, zipfile.BadZipFile, io.UnsupportedOperation) as exc:
        raise ArtefactError(f"{path}: not a readable NPZ file ({exc})") from None
    return arrays, manifest


def is_fresh(path: Path, config: Mapping[str, Any], inputs: Mapping[str, str], schema_version: int) -> bool:
    """True when ``path`` exists, is intact, and was made from this config and these inputs in this version
    of its schema: an artefact of an older vtslam is recomputed, not read and refused."""
    try:
        manifest = read_manifest(path)
    except ArtefactError:
        return False
    if manifest.schema_version != schema_version:
        return False
    expected = json.loads(json.dumps(dict(config), default=_json_default))
    return manifest.config == expected and manifest.inputs == dict(inputs)


def check_lineage(manifests: Mapping[str, Manifest]) -> None:
    """Refuse a set of inputs where one was made from another that has since changed.

    ``manifests`` maps artefact names (``frames``, ``descriptors`` …) to their manifests; whenever
    one lists another of the set among its inputs, the recorded checksum must be the current one.
    """
    for name, manifest in manifests.items():
        for input_name, checksum in manifest.inputs.items():
            other = manifests.get(input_name)
            if other is not None and other.sha256 != checksum:
                raise ArtefactError(
                    f"{name} is stale: it was made from another {input_name} than the one present; "
                    f"rerun the stage that writes {name}"
                )
