"""One-file maps (``.vtmap``): a run folder's map artefacts and their manifests in one zip, with checksums.

``vtslam export RUN --format vtmap -o floor2.vtmap`` packs the graph (nodes, edges, node descriptors)
and whatever else of the map the folder holds (decisions, trajectory, labels and their embeddings,
frames, segments, frame descriptors): every artefact with its manifest, plus ``vtmap.json`` naming the
format, its version and each member's SHA-256. No pickle: members are Parquet, NPZ and JSON.

Every command that reads a run folder takes a ``.vtmap`` too, through :func:`map_folder`: the file is
checked and unpacked once into a cache folder named by its checksum (``$VTSLAM_CACHE``, else
``$XDG_CACHE_HOME/vtslam`` or ``~/.cache/vtslam``, then ``maps/<sha256>``), so unpacking costs once and
an aligned map that names an unpacked input as its source finds it again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import zipfile
from pathlib import Path

from vtslam_cli import __version__
from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.artefacts import atomic_path, file_sha256, manifest_path, read_manifest
from vtslam_cli.io.schemas import (
    DECISIONS,
    DESCRIPTORS,
    EDGES,
    FRAMES,
    LABEL_EMBEDDINGS,
    LABELS,
    NODE_DESCRIPTORS,
    NODES,
    SEGMENT_FRAMES,
    SEGMENTS,
    TRAJECTORY,
    ArtefactSpec,
)

__all__ = ["FORMAT", "VERSION", "VTMAP_SUFFIX", "PackedMap", "beside", "cache_root", "is_vtmap", "map_folder",
           "pack_map", "unpack_map"]

VTMAP_SUFFIX = ".vtmap"
FORMAT = "vtslam-map"
VERSION = 1
INDEX = "vtmap.json"
#: What a map file must hold, and what it holds when the run folder has it.
REQUIRED: tuple[ArtefactSpec, ...] = (NODES, EDGES, NODE_DESCRIPTORS)
OPTIONAL: tuple[ArtefactSpec, ...] = (DECISIONS, TRAJECTORY, LABELS, LABEL_EMBEDDINGS, FRAMES, SEGMENTS,
                                      SEGMENT_FRAMES, DESCRIPTORS)


@dataclasses.dataclass(frozen=True)
class PackedMap:
    """What :func:`pack_map` wrote."""

    path: Path
    files: int  # artefacts packed (each with its manifest)
    bytes: int


def is_vtmap(path: str | Path) -> bool:
    """True for a file named ``*.vtmap`` (whether it really is one is checked on opening)."""
    path = Path(path)
    return path.suffix.lower() == VTMAP_SUFFIX and not path.is_dir()


def pack_map(run_dir: Path, path: Path) -> PackedMap:
    """Pack the map of ``run_dir`` into ``path`` (atomically). Every packed artefact is checked first."""
    run_dir = Path(run_dir)
    specs = list(REQUIRED)
    for spec in REQUIRED:
        read_manifest(spec.path(run_dir), spec.name, spec.schema_version)  # present, intact, of this version
    for spec in OPTIONAL:
        if spec.path(run_dir).exists():
            read_manifest(spec.path(run_dir), spec.name, spec.schema_version)
            specs.append(spec)
    members = [name for spec in specs for name in (spec.filename, manifest_path(spec.path(run_dir)).name)]
    index = {
        "format": FORMAT,
        "version": VERSION,
        "package_version": __version__,
        "artefacts": [spec.name for spec in specs],
        "sha256": {name: file_sha256(run_dir / name) for name in members},
    }
    path = Path(path)
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(INDEX, json.dumps(index, indent=1, sort_keys=True))
        for name in members:
            archive.write(run_dir / name, name)
    return PackedMap(path, len(specs), path.stat().st_size)


def cache_root() -> Path:
    """Where map files are unpacked: ``$VTSLAM_CACHE``, else ``$XDG_CACHE_HOME/vtslam`` or ``~/.cache/vtslam``."""
    if os.environ.get("VTSLAM_CACHE"):
        return Path(os.environ["VTSLAM_CACHE"])
    base = Path(os.environ["XDG_CACHE_HOME"]) if os.environ.get("XDG_CACHE_HOME") else Path.home() / ".cache"
    return base / "vtslam"


def _read_index(archive: zipfile.ZipFile, path: Path) -> dict[str, object]:
    try:
        index = json.loads(archive.read(INDEX))
    except KeyError:
        raise InputError(f"{path}: not a vtslam map file (no {INDEX})") from None
    except (json.JSONDecodeError, UnicodeDecodeError, zipfile.BadZipFile, OSError) as exc:
        raise InputError(f"{path}: corrupt map file ({exc})") from None
    if not isinstance(index, dict) or index.get("format") != FORMAT:
        raise InputError(f"{path}: not a vtslam map file ({INDEX} names another format)")
    if index.get("version") != VERSION:
        raise InputError(f"{path}: map file version {index.get('version')}, this vtslam reads {VERSION}")
    return index


def _checked_member(archive: zipfile.ZipFile, path: Path, name: str, expected: object) -> bytes:
    """The bytes of member ``name``, refused in one line unless a plain name whose SHA-256 is ``expected``."""
    if Path(name).name != name:
        raise InputError(f"{path}: corrupt map file (member {name!r} is not a plain name)")
    try:
        data = archive.read(name)
    except KeyError:
        raise InputError(f"{path}: corrupt map file ({name} is missing)") from None
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise InputError(f"{path}: corrupt or truncated map file ({name}: {exc})") from None
    if hashlib.sha256(data).hexdigest() != expected:
        raise InputError(f"{path}: corrupt map file ({name} does not match its checksum)")
    return data


def unpack_map(path: Path, into: Path | None = None) -> Path:
    """Check ``path`` and unpack it into ``into`` (default: the cache folder of its checksum); returns the folder.

    A truncated, foreign or altered file is refused with one line: not a zip, no or another index, a
    member missing or with another checksum.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: map file not found")
    digest = file_sha256(path)
    folder = Path(into) if into is not None else cache_root() / "maps" / digest
    if into is None and (folder / INDEX).is_file():
        return folder
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError):
        raise InputError(f"{path}: not a vtslam map file, or truncated (not a readable zip archive)") from None
    with archive:
        index = _read_index(archive, path)
        checksums = index.get("sha256")
        if not isinstance(checksums, dict) or NODES.filename not in checksums:
            raise InputError(f"{path}: corrupt map file (its index lists no graph)")
        folder.parent.mkdir(parents=True, exist_ok=True)
        staging = folder.with_name(f".{folder.name}.tmp-{os.getpid()}")
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir()
        try:
            for name, expected in checksums.items():
                (staging / name).write_bytes(_checked_member(archive, path, name, expected))
            (staging / INDEX).write_text(json.dumps(index), encoding="utf-8")
            if folder.exists():
                shutil.rmtree(folder)
            os.replace(staging, folder)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    return folder


def map_folder(path: str | Path) -> Path:
    """The run folder of ``path``: itself for a folder, the checked and unpacked contents of a ``.vtmap``
    (or of any other existing file, which is refused unless it is a map file)."""
    path = Path(path)
    if path.is_dir() or (not path.exists() and not is_vtmap(path)):
        return path  # a run folder (a missing one is refused by the reader with its usual line)
    if not path.exists():
        raise InputError(f"{path}: map file not found")
    if not zipfile.is_zipfile(path):
        raise InputError(f"{path}: not a vtslam map file, or truncated (not a readable zip archive)")
    folder = unpack_map(path)
    try:
        read_manifest(NODES.path(folder), NODES.name, NODES.schema_version)
    except ArtefactError as exc:
        raise InputError(f"{path}: {exc}") from None
    return folder


def beside(path: str | Path, name: str) -> Path:
    """Where a command writes its default output ``name`` for map ``path``: inside a run folder, beside a map
    file (``floor2.vtmap`` → ``floor2.map.png`` for ``map.png``)."""
    path = Path(path)
    if is_vtmap(path):
        return path.with_name(f"{path.stem}.{name}")
    return path / name
