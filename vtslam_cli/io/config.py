"""Layered YAML configuration: packaged default, then lab/user files, then ``--set`` overrides.

The default file is the schema: a key that it does not hold is an error, and a value must have the
type of the default (an int is accepted where a float is expected). Stages turn their section into a
frozen dataclass with :func:`section`.
"""

from __future__ import annotations

import copy
import dataclasses
import enum
import functools
import importlib
import math
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import yaml

from vtslam_cli.errors import ConfigError
from vtslam_cli.io.strict_yaml import DuplicateKeyError, safe_load_unique

__all__ = [
    "SECTIONS",
    "building_file",
    "bundled_config_dir",
    "bundled_data_file",
    "load_config",
    "parse_override",
    "read_config_file",
    "section",
    "section_class",
    "stage_config",
]

T = TypeVar("T")

#: every section of ``configs/default.yaml`` and the frozen dataclass it fills, as "module:Class" (imported
#: on first use, so that reading the config does not import every stage's dependencies)
SECTIONS: dict[str, str] = {
    "train": "vtslam_cli.core.appearance.training:TrainConfig",
    "embed": "vtslam_cli.core.appearance.embed:EmbedConfig",
    "vpr": "vtslam_cli.core.evaluation.vpr:VprConfig",
    "align": "vtslam_cli.core.mapping.align.types:AlignConfig",
    "label": "vtslam_cli.core.semantics.config:LabelConfig",
    "query": "vtslam_cli.core.semantics.config:QueryConfig",
    "graph": "vtslam_cli.core.mapping.graph_build.types:GraphConfig",
    "simulate": "vtslam_cli.core.simulation.simulation:SimulateConfig",
    "segment": "vtslam_cli.core.mapping.segment:SegmentConfig",
}


def bundled_config_dir() -> Path:
    """Folder holding ``default.yaml`` and ``labs/``: inside the wheel, or the source checkout."""
    packaged = Path(__file__).resolve().parents[1] / "configs"
    if (packaged / "default.yaml").is_file():
        return packaged
    return Path(__file__).resolve().parents[2] / "configs"


@functools.lru_cache(maxsize=4)
def _parsed_default(path: Path, mtime_ns: int, size: int) -> dict[str, Any]:
    """The packaged default, parsed once per process and file version (the fuzzers load it 10,000 times)."""
    return read_config_file(path)


def _read_default(path: Path) -> dict[str, Any]:
    """A fresh copy of the default config (callers layer onto it)."""
    try:
        stat = path.stat()
    except OSError:
        return read_config_file(path)  # the reader's own one-line error
    return copy.deepcopy(_parsed_default(path, stat.st_mtime_ns, stat.st_size))


def read_config_file(path: Path) -> dict[str, Any]:
    """One YAML config file as a mapping (duplicate keys refused); a bad file is one :class:`ConfigError` line."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"config file {path} is not UTF-8 text") from None
    except OSError as exc:
        raise ConfigError(f"cannot read config file {path}: {exc.strerror}") from None
    try:
        data = safe_load_unique(text)
    except (yaml.YAMLError, ValueError, RecursionError) as exc:  # ValueError: a date such as 2024-13-45
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        why = f": {exc.problem}" if isinstance(exc, DuplicateKeyError) else ""
        raise ConfigError(f"config file {path} is not valid YAML{where}{why}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a mapping of sections, got {type(data).__name__}")
    return data


#: folders of bundled config files a bare name is looked up in, in order: per-lab values, camera presets
_BUNDLED_LAYERS = ("labs", "presets")


def _resolve_config_path(name: str | Path) -> Path:
    """A path, or the bare name of a bundled lab file (``freiburg_a``) or preset (``panoramic``)."""
    path = Path(name)
    if path.exists() or path.suffix in {".yaml", ".yml"} or len(path.parts) > 1:
        return path
    for folder in _BUNDLED_LAYERS:
        bundled = bundled_config_dir() / folder / f"{name}.yaml"
        if bundled.is_file():
            return bundled
    known = sorted(p.stem for folder in _BUNDLED_LAYERS for p in (bundled_config_dir() / folder).glob("*.yaml"))
    raise ConfigError(f"config {name!r} is neither a file nor a bundled lab or preset ({', '.join(known)})")


def _type_name(value: Any) -> str:
    return "null" if value is None else type(value).__name__


#: the YAML value types a default can have, most specific first (bool is an int, so it comes before it)
_VALUE_TYPES = (bool, float, int, str, list, dict)


def _has_type(value: Any, kind: type) -> bool:
    """Whether ``value`` may stand where a default of type ``kind`` stands (an int where a float does)."""
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, kind)


def _check_value(key: str, value: Any, default: Any) -> Any:
    """Return ``value`` if it has the default's type (int widens to float), else raise."""
    kind = next((t for t in _VALUE_TYPES if isinstance(default, t)), None)
    if default is None or value is None or kind is None:
        return value
    if not _has_type(value, kind):
        raise ConfigError(
            f"config key {key!r} expects {_type_name(default)}, got {_type_name(value)} ({value!r})"
        )
    if kind is float:
        if math.isnan(value):
            raise ConfigError(f"config key {key!r} expects a number, got nan")
        return float(value)
    if kind is list and default and value:
        return [_check_value(f"{key}[{i}]", v, default[0]) for i, v in enumerate(value)]
    return value


def _layer(base: dict[str, Any], layer: Mapping[str, Any], origin: str) -> None:
    for section_name, values in layer.items():
        if section_name not in base:
            raise ConfigError(
                f"unknown config section {section_name!r} in {origin} (known: {', '.join(sorted(base))})"
            )
        if not isinstance(values, dict):
            raise ConfigError(f"config section {section_name!r} in {origin} must be a mapping")
        target = base[section_name]
        for key, value in values.items():
            full = f"{section_name}.{key}"
            if key not in target:
                raise ConfigError(f"unknown config key {full!r} in {origin}")
            if isinstance(target[key], dict) and isinstance(value, dict) and target[key]:
                for sub, sub_value in value.items():
                    if sub not in target[key]:
                        raise ConfigError(f"unknown config key {full}.{sub!r} in {origin}")
                    target[key][sub] = _check_value(f"{full}.{sub}", sub_value, target[key][sub])
            else:
                target[key] = _check_value(full, value, target[key])


def parse_override(text: str) -> tuple[str, str, Any]:
    """Split ``section.key=value``; the value is parsed as YAML (``0.5``, ``true``, ``[1, 2]``)."""
    if "=" not in text:
        raise ConfigError(f"--set expects section.key=value, got {text!r}")
    dotted, raw = text.split("=", 1)
    parts = dotted.strip().split(".")
    if len(parts) != 2 or not all(parts):
        raise ConfigError(f"--set expects section.key=value, got {text!r}")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except (yaml.YAMLError, ValueError):
        value = raw
    return parts[0], parts[1], value


def load_config(
    config_files: Sequence[str | Path] = (), overrides: Sequence[str] = ()
) -> dict[str, dict[str, Any]]:
    """Resolve the configuration: default, then each file in order, then each ``--set``."""
    default_path = bundled_config_dir() / "default.yaml"
    resolved = _read_default(default_path)
    for name in config_files:
        path = _resolve_config_path(name)
        _layer(resolved, read_config_file(path), str(path))
    for text in overrides:
        section_name, key, value = parse_override(text)
        _layer(resolved, {section_name: {key: value}}, f"--set {text}")
    _apply_building(resolved)
    return resolved


def bundled_data_file(name: str, folder: str, key: str, what: str) -> Path:
    """A data file a config key names: a path as given, else the bundled ``configs/<folder>/<name>.yaml``; one
    ConfigError line (naming ``key`` and the bundled ones) when it is missing."""
    path = Path(name)
    if path.suffix in {".yaml", ".yml"} or len(path.parts) > 1:
        if not path.is_file():
            raise ConfigError(f"{key}: {what} not found: {path}")
        return path
    bundled = bundled_config_dir() / folder / f"{name}.yaml"
    if not bundled.is_file():
        known = sorted(p.stem for p in (bundled_config_dir() / folder).glob("*.yaml"))
        raise ConfigError(f"{key}: no {what} for {name!r} (bundled: {', '.join(known)}; or give a path to a YAML "
                          "file)")
    return bundled


def building_file(name: str) -> Path:
    """The room-type file of ``label.building``: a path as given, else the bundled ``configs/buildings/<name>.yaml``."""
    return bundled_data_file(name, "buildings", "label.building", "room-type file")


def _apply_building(resolved: dict[str, dict[str, Any]]) -> None:
    """``label.building`` names the room types a building has: its file's ``rooms`` replace ``label.rooms``, so
    the resolved configuration (and every manifest made from it) holds the list itself."""
    label = resolved.get("label", {})
    name = label.get("building", "")
    if not name:
        return
    path = building_file(str(name))
    data = read_config_file(path)
    unknown = sorted(set(data) - {"rooms"})
    if unknown:
        raise ConfigError(f"{path}: unknown keys {unknown} (a room-type file holds rooms only)")
    rooms = data.get("rooms")
    if not isinstance(rooms, list) or not rooms or not all(isinstance(r, dict) for r in rooms):
        raise ConfigError(f"{path}: rooms must be a non-empty list of room types ({{name, also, objects}})")
    label["rooms"] = rooms


def _coerce(key: str, value: Any, annotation: Any) -> Any:
    """Convert a YAML value to a dataclass field's annotated type."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        non_none = [a for a in args if a is not type(None)]
        return _coerce(key, value, non_none[0]) if len(non_none) == 1 else value
    if isinstance(annotation, type) and issubclass(annotation, enum.Enum):
        try:
            return annotation(value)
        except ValueError:
            choices = ", ".join(str(m.value) for m in annotation)
            raise ConfigError(f"config key {key!r} must be one of {choices}, got {value!r}") from None
    if origin is tuple:
        return _coerce_tuple(key, value, args)
    return _coerce_scalar(key, value, annotation)


def _coerce_tuple(key: str, value: Any, args: tuple[Any, ...]) -> tuple[Any, ...]:
    """A YAML list as a ``tuple[T, ...]`` or fixed-length ``tuple[A, B, …]`` field."""
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"config key {key!r} expects a list, got {_type_name(value)}")
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_coerce(key, v, args[0]) for v in value)
    if len(args) != len(value):
        raise ConfigError(f"config key {key!r} expects {len(args)} values, got {len(value)}")
    return tuple(_coerce(key, v, a) for v, a in zip(value, args, strict=True))


def _coerce_scalar(key: str, value: Any, annotation: Any) -> Any:
    """A YAML scalar checked against an ``int``, ``float``, ``str`` or ``bool`` field (int widens to float)."""
    if annotation is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if annotation is float and isinstance(value, float) and math.isnan(value):
        raise ConfigError(f"config key {key!r} expects a number, got nan")
    if annotation in (int, float, str, bool) and not isinstance(value, annotation):
        raise ConfigError(f"config key {key!r} expects {annotation.__name__}, got {_type_name(value)}")
    if annotation is int and isinstance(value, bool):
        raise ConfigError(f"config key {key!r} expects int, got bool")
    return value


@functools.cache
def _fields_of(cls: type) -> tuple[dict[str, Any], frozenset[str]]:
    """A config dataclass's resolved type hints and field names (resolving them is slow; they never change)."""
    return typing.get_type_hints(cls), frozenset(f.name for f in dataclasses.fields(cls))


def section(config: Mapping[str, Mapping[str, Any]], name: str, cls: type[T]) -> T:
    """Build the frozen dataclass ``cls`` from section ``name``; keys must match its fields exactly."""
    if name not in config:
        raise ConfigError(f"config has no section {name!r}")
    values = dict(copy.deepcopy(config[name]))
    hints, fields = _fields_of(cls)
    unknown = sorted(set(values) - fields)
    if unknown:
        raise ConfigError(f"unknown config key(s) in section {name!r}: {', '.join(unknown)}")
    kwargs = {key: _coerce(f"{name}.{key}", value, hints[key]) for key, value in values.items()}
    return cls(**kwargs)


def section_class(name: str) -> type:
    """The config dataclass that section ``name`` fills."""
    if name not in SECTIONS:
        raise ConfigError(f"config has no section {name!r} (known: {', '.join(sorted(SECTIONS))})")
    module, cls_name = SECTIONS[name].split(":")
    return getattr(importlib.import_module(module), cls_name)


def stage_config(config: Mapping[str, Mapping[str, Any]], cls: type[T]) -> T:
    """Build ``cls`` from the section :data:`SECTIONS` assigns to it."""
    target = f"{cls.__module__}:{cls.__qualname__}"
    names = [name for name, path in SECTIONS.items() if path == target]
    if not names:
        raise ConfigError(f"no config section fills {cls.__qualname__}")
    return section(config, names[0], cls)
