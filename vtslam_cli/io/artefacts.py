"""Self-describing artefacts: Parquet tables and NPZ arrays, each with a JSON manifest.

Every artefact ``name.ext`` has a manifest ``name.manifest.json`` holding the stage that wrote it,
its schema and version, the resolved configuration, the checksums of its inputs, its own checksum,
the package version and the time. Writes go to a temporary file that is renamed into place, and the
manifest is written last, so a reader never accepts a half-written artefact.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as dt
import hashlib
import io
import json
import os
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from vtslam_cli import __version__
from vtslam_cli.errors import ArtefactError

__all__ = [
    "Manifest",
    "atomic_path",
    "check_lineage",
    "file_sha256",
    "is_fresh",
    "manifest_path",
    "read_arrays",
    "read_manifest",
    "read_table",
    "write_arrays",
    "write_json",
    "write_manifest",
    "write_table",
]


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


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary sibling path; on success it replaces ``path``, on failure it is removed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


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
    except (json.JSONDecodeError, TypeError) as exc:
        raise ArtefactError(f"{mpath}: unreadable manifest ({exc})") from None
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
    """Read a checked Parquet artefact."""
    manifest = read_manifest(path, artefact, schema_version)
    try:
        table = pq.read_table(path)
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
