"""Read and write floor-plan folders: ``map.png`` + ``map.yaml``, ``rooms.json``, ``traj_to_map.yaml``."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import yaml

from vtslam_cli.core.floorplan import Floorplan, Room
from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.artefacts import atomic_path, read_manifest, write_json
from vtslam_cli.io.schemas import FRAMES, NODES

__all__ = ["read_floorplan", "recorded_floorplan", "recorded_floorplan_dir", "write_floorplan"]


def _yaml(path: Path) -> dict:
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: not found") from None
    except yaml.YAMLError:
        raise InputError(f"{path}: not valid YAML") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a mapping")
    return data


def _outline_polygon(room_id: str, outline: list) -> np.ndarray:
    """rooms.json stores closed segment lists ``[[x1, y1, 0], [x2, y2, 0]]``; keep each start point."""
    try:
        points = np.array([[seg[0][0], seg[0][1]] for seg in outline], dtype=float)
    except (TypeError, IndexError, ValueError):
        raise InputError(f"rooms.json: outline of {room_id!r} is not a list of segments") from None
    if len(points) < 3:
        raise InputError(f"rooms.json: outline of {room_id!r} has fewer than 3 segments")
    return points


def read_floorplan(folder: str | Path) -> Floorplan:
    """Read a floor-plan folder; ``rooms.json`` and ``traj_to_map.yaml`` are optional."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: floor-plan folder not found")
    meta = _yaml(folder / "map.yaml")
    try:
        resolution = float(meta["resolution"])
        origin = (float(meta["origin"][0]), float(meta["origin"][1]))
        image_name = str(meta.get("image", "map.png"))
    except (KeyError, TypeError, ValueError, IndexError):
        raise InputError(f"{folder / 'map.yaml'}: needs resolution and origin [x, y, yaw]") from None
    grid = cv2.imread(str(folder / image_name), cv2.IMREAD_GRAYSCALE)
    if grid is None:
        raise InputError(f"{folder / image_name}: missing or not a readable image")
    rooms: list[Room] = []
    rooms_file = folder / "rooms.json"
    if rooms_file.exists():
        try:
            raw = json.loads(rooms_file.read_text(encoding="utf-8"))["rooms"]
        except (json.JSONDecodeError, KeyError, TypeError):
            raise InputError(f"{rooms_file}: expected {{'rooms': {{id: {{'outline': [...]}}}}}}") from None
        for room_id, entry in raw.items():
            rooms.append(Room(room_id, Room.category_of(room_id), _outline_polygon(room_id, entry["outline"])))
    transform = (0.0, 0.0, 0.0)
    transform_file = folder / "traj_to_map.yaml"
    if transform_file.exists():
        t = _yaml(transform_file)
        try:
            transform = (float(t["theta"]), float(t["tx"]), float(t["ty"]))
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{transform_file}: needs theta, tx, ty") from None
    return Floorplan(grid, resolution, origin, tuple(rooms), transform)


def write_floorplan(folder: str | Path, plan: Floorplan) -> Path:
    """Write ``plan`` in the same format :func:`read_floorplan` reads (atomically, file by file)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder / "map.png") as tmp:
        if not cv2.imwrite(str(tmp) + ".png", plan.occupancy):
            raise InputError(f"{folder}: cannot write map.png")
        Path(str(tmp) + ".png").replace(tmp)
    meta = {"image": "map.png", "resolution": plan.resolution_m, "origin": [*plan.origin_m, 0.0],
            "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196}
    with atomic_path(folder / "map.yaml") as tmp:
        tmp.write_text(yaml.safe_dump(meta, sort_keys=True), encoding="utf-8")
    rooms = {
        r.room_id: {"outline": [[[float(a[0]), float(a[1]), 0], [float(b[0]), float(b[1]), 0]]
                                for a, b in zip(r.polygon_m, np.roll(r.polygon_m, -1, axis=0), strict=True)]}
        for r in plan.rooms
    }
    write_json(folder / "rooms.json", {"rooms": rooms})
    theta, tx, ty = plan.traj_to_map
    with atomic_path(folder / "traj_to_map.yaml") as tmp:
        tmp.write_text(yaml.safe_dump({"theta": theta, "tx": tx, "ty": ty}), encoding="utf-8")
    return folder


def recorded_floorplan_dir(run_dir: str | Path) -> str | None:
    """The floor-plan folder a run's artefacts recorded: its graph's manifest, else its frames table's."""
    for spec in (NODES, FRAMES):
        path = spec.path(Path(run_dir))
        if not path.is_file():
            continue
        try:
            folder = read_manifest(path).extra.get("floorplan")
        except ArtefactError:
            folder = None
        if folder is not None:
            return str(folder)
    return None


def recorded_floorplan(run_dir: str | Path, override: str | Path | None = None) -> Floorplan | None:
    """The floor plan of a run: ``override`` when given, else the one its artefacts recorded (when that
    folder still exists), else None."""
    if override is not None:
        return read_floorplan(override)
    folder = recorded_floorplan_dir(run_dir)
    return read_floorplan(folder) if folder and Path(folder).is_dir() else None
