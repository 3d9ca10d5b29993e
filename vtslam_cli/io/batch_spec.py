"""The YAML file ``vtslam batch`` reads: which recordings to map, with which config, and which to fuse.

```yaml
config: [panoramic]              # optional: config files (or bundled names) for every recording
set: ["embed.batch_size=8"]      # optional: --set overrides for every recording
recordings:
  - ../renders/seq-a             # a dataset folder (relative to this file); named after the folder
  - dataset: /data/cold/seq-b
    name: seq-b-night            # optional; names must be unique
    config: [freiburg_a]         # optional, layered over the global ones
    set: ["graph.poses=gt"]
fuse:                            # optional: aligned maps, each written to OUT/<its name>/
  office: [seq-a, seq-b-night]   # or {recordings: [...], assume_same_frame: true}
```

The per-recording config layers as: defaults, the global ``config`` files, the recording's, the command
line's ``--config``; then the global ``set``, the recording's, the command line's ``--set``.
"""

from __future__ import annotations

import dataclasses
import re
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from vtslam_cli.errors import InputError

__all__ = ["BatchSpec", "FuseSpec", "RecordingSpec", "read_batch_spec", "unique_names"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


@dataclasses.dataclass(frozen=True)
class RecordingSpec:
    """One recording: its dataset folder, its name (its run folder under OUT) and its config layers."""

    name: str
    dataset: Path
    config_files: tuple[str, ...]
    overrides: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class FuseSpec:
    """Recordings of one building to align into ``OUT/<name>/``."""

    name: str
    recordings: tuple[str, ...]
    assume_same_frame: bool = False


@dataclasses.dataclass(frozen=True)
class BatchSpec:
    """A parsed batch file."""

    path: Path
    recordings: tuple[RecordingSpec, ...]
    fuse: tuple[FuseSpec, ...]
    config_files: tuple[str, ...] = ()  # the global layers (what the fused maps' align config comes from)
    overrides: tuple[str, ...] = ()


def _strings(value: Any, where: str) -> tuple[str, ...]:
    if value is None:
        return ()
    if isinstance(value, str):
        return (value,)
    if isinstance(value, dict):  # set: {section.key: value}
        return tuple(f"{k}={yaml.safe_dump(v, default_flow_style=True).strip().removesuffix('...').strip()}"
                     for k, v in value.items())
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return tuple(value)
    raise InputError(f"{where} must be a string or a list of strings, got {value!r}")


def _config_files(names: tuple[str, ...], base: Path) -> tuple[str, ...]:
    """Config files relative to the batch file; a bundled name (``panoramic``) stays as it is."""
    return tuple(str(base / n) if (base / n).is_file() else n for n in names)


def unique_names(datasets: Sequence[Path]) -> list[str]:
    """Each dataset's folder name; folders of the same name get their parent's name in front, then ``-2``, ``-3``."""
    names = [d.resolve().stem if d.is_file() else d.resolve().name for d in datasets]
    counts = Counter(names)
    names = [f"{d.resolve().parent.name}-{n}" if counts[n] > 1 else n for d, n in zip(datasets, names, strict=True)]
    seen: Counter[str] = Counter()
    out = []
    for n in names:
        seen[n] += 1
        out.append(n if seen[n] == 1 else f"{n}-{seen[n]}")
    return out


def _recording_entries(raw: Any, where: str) -> list[dict[str, Any]]:
    if not isinstance(raw, list) or not raw:
        raise InputError(f"{where}: 'recordings' must be a non-empty list of dataset folders")
    entries = []
    for i, item in enumerate(raw):
        entry = {"dataset": item} if isinstance(item, str) else item
        if not isinstance(entry, dict) or not isinstance(entry.get("dataset"), str):
            raise InputError(f"{where}: recordings[{i}] must be a folder or a mapping with 'dataset', got {item!r}")
        unknown = set(entry) - {"dataset", "name", "config", "set"}
        if unknown:
            raise InputError(f"{where}: recordings[{i}] has unknown key(s) {', '.join(sorted(unknown))}")
        entries.append(entry)
    return entries


def read_batch_spec(path: Path) -> BatchSpec:
    """Parse and check ``path``: the datasets exist, names are unique and well formed, fused names are known.

    Raises :class:`InputError` with one line naming what is wrong.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such batch file")
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    where = str(path)
    if not isinstance(raw, dict):
        raise InputError(f"{where}: expected a mapping with 'recordings'")
    unknown = set(raw) - {"config", "set", "recordings", "fuse"}
    if unknown:
        raise InputError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
    base = path.resolve().parent
    global_files = _config_files(_strings(raw.get("config"), f"{where}: config"), base)
    global_sets = _strings(raw.get("set"), f"{where}: set")
    entries = _recording_entries(raw.get("recordings"), where)
    datasets = [(base / e["dataset"]) if not Path(e["dataset"]).is_absolute() else Path(e["dataset"])
                for e in entries]
    for e, d in zip(entries, datasets, strict=True):
        if not d.exists():
            raise InputError(f"{where}: dataset {e['dataset']!r} does not exist ({d})")
    default_names = unique_names(datasets)
    recordings = []
    for i, (e, d) in enumerate(zip(entries, datasets, strict=True)):
        name = e.get("name", default_names[i])
        if not isinstance(name, str) or not _NAME.match(name):
            raise InputError(f"{where}: recordings[{i}]: name {name!r} must be letters, digits, '.', '_' or '-'")
        recordings.append(RecordingSpec(
            name, d,
            global_files + _config_files(_strings(e.get("config"), f"{where}: recordings[{i}].config"), base),
            global_sets + _strings(e.get("set"), f"{where}: recordings[{i}].set"),
        ))
    duplicates = sorted(n for n, c in Counter(r.name for r in recordings).items() if c > 1)
    if duplicates:
        raise InputError(f"{where}: recording name(s) used twice: {', '.join(duplicates)}")
    fuse = _fuse_entries(raw.get("fuse"), where, {r.name for r in recordings})
    return BatchSpec(path, tuple(recordings), fuse, global_files, global_sets)


def _fuse_entries(raw: Any, where: str, names: set[str]) -> tuple[FuseSpec, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, dict):
        raise InputError(f"{where}: 'fuse' must map a name to the recordings to align")
    groups = []
    for name, value in raw.items():
        entry = {"recordings": value} if isinstance(value, list) else value
        if not isinstance(name, str) or not _NAME.match(name):
            raise InputError(f"{where}: fuse name {name!r} must be letters, digits, '.', '_' or '-'")
        if name in names:
            raise InputError(f"{where}: fuse name {name!r} is also a recording's name")
        if not isinstance(entry, dict) or set(entry) - {"recordings", "assume_same_frame"}:
            raise InputError(f"{where}: fuse.{name} must be a list of recordings or "
                             "{recordings: [...], assume_same_frame: bool}")
        members = entry.get("recordings")
        if not isinstance(members, list) or len(members) < 2 or not all(isinstance(m, str) for m in members):
            raise InputError(f"{where}: fuse.{name} needs two or more recording names")
        missing = [m for m in members if m not in names]
        if missing:
            raise InputError(f"{where}: fuse.{name} names unknown recording(s) {', '.join(missing)}")
        same = entry.get("assume_same_frame", False)
        if not isinstance(same, bool):
            raise InputError(f"{where}: fuse.{name}.assume_same_frame must be true or false")
        groups.append(FuseSpec(name, tuple(members), same))
    return tuple(groups)
