"""The ground truth ``vtslam simulate`` writes beside a sequence: schemas and readers.

``<sequence>/groundtruth/frames.parquet`` (per frame: pose in both frames, room, doorway, visible
objects, condition), ``<sequence>/groundtruth/revisits.parquet`` (per frame: earlier frames of the
same place, the loop-closure truth) and ``<sequence>/floorplan/place_names.json`` (outline id →
place name). Columns are listed in ``data/README.md``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.artefacts import read_manifest

__all__ = [
    "GROUNDTRUTH",
    "PLACE_NAMES",
    "REVISITS",
    "ground_truth_schema",
    "read_ground_truth",
    "read_odometry_model",
    "read_place_names",
    "read_revisits",
    "revisits_schema",
]

GROUNDTRUTH = Path("groundtruth") / "frames.parquet"
REVISITS = Path("groundtruth") / "revisits.parquet"
PLACE_NAMES = "place_names.json"


def ground_truth_schema() -> pa.Schema:
    """Columns of ``groundtruth/frames.parquet``."""
    return pa.schema([
        ("image_name", pa.string()),
        ("timestamp", pa.float64()),
        ("x", pa.float64()),
        ("y", pa.float64()),
        ("theta", pa.float64()),
        ("x_map", pa.float64()),
        ("y_map", pa.float64()),
        ("theta_map", pa.float64()),
        ("room", pa.string()),
        ("category", pa.string()),
        ("in_doorway", pa.bool_()),
        ("visible_objects", pa.list_(pa.string())),
        ("visible_object_areas", pa.list_(pa.float64())),
        ("condition", pa.string()),
    ])


#: Ground-truth columns a sidecar may lack: written since a later version, read as unknown when absent.
OPTIONAL_GROUND_TRUTH = ("visible_object_areas",)


def revisits_schema() -> pa.Schema:
    """Columns of ``groundtruth/revisits.parquet``."""
    return pa.schema([("frame", pa.int64()), ("image_name", pa.string()), ("revisit_of", pa.list_(pa.int64()))])


def _read(path: Path, schema: pa.Schema, optional: tuple[str, ...] = ()) -> pa.Table:
    if not path.is_file():
        raise InputError(f"{path}: not found (a sequence written by vtslam simulate has it)")
    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise InputError(f"{path}: not a readable Parquet file ({exc})") from None
    missing = [n for n in schema.names if n not in table.column_names and n not in optional]
    if missing:
        raise InputError(f"{path}: lacks column(s) {', '.join(missing)}")
    return table


def read_ground_truth(sequence_dir: str | Path) -> pa.Table:
    """The per-frame ground truth of a simulated sequence."""
    return _read(Path(sequence_dir) / GROUNDTRUTH, ground_truth_schema(), OPTIONAL_GROUND_TRUTH)


def read_revisits(sequence_dir: str | Path) -> tuple[list[str], list[np.ndarray]]:
    """(image names, per frame the int64 indices of earlier frames that see the same place)."""
    table = _read(Path(sequence_dir) / REVISITS, revisits_schema())
    lists = [np.asarray(v or [], np.int64) for v in table.column("revisit_of").to_pylist()]
    return table.column("image_name").to_pylist(), lists


def read_place_names(folder: str | Path) -> dict[str, str]:
    """Outline id → place name of a floor-plan folder (or of a sequence's ``floorplan/``); {} when absent."""
    folder = Path(folder)
    path = folder / PLACE_NAMES if (folder / PLACE_NAMES).is_file() else folder / "floorplan" / PLACE_NAMES
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError:
        raise InputError(f"{path}: not valid JSON") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected an object of outline id → place name")
    return {str(k): str(v) for k, v in data.items()}


def read_odometry_model(root: str | Path) -> dict[str, object] | None:
    """The simulated odometry of the sequence at ``root``: ``{"noise": level, "seed": seed}`` from its
    ground truth's manifest (sequences of an older vtslam: the protocol's model), None for a recording the
    simulator did not write."""
    path = Path(root) / GROUNDTRUTH
    if not path.is_file():
        return None
    try:
        manifest = read_manifest(path)
    except ArtefactError:
        return None
    if manifest.stage != "simulate":
        return None
    return {"noise": manifest.config.get("odometry_noise", "protocol"), "seed": manifest.config.get("odometry_seed")}
