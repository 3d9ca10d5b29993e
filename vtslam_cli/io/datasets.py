"""Dataset readers: COLD folders and generic image folders with TUM or CSV poses → :class:`Frames`.

Layouts are documented in ``data/README.md``.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from vtslam_cli.core.frames import Frames
from vtslam_cli.core.geometry import unwrap_interp, wrap_angle
from vtslam_cli.core.places import parse_place
from vtslam_cli.errors import InputError
from vtslam_cli.io.simulated import GROUNDTRUTH

if TYPE_CHECKING:
    from vtslam_cli.io.bags import BagTopics

__all__ = [
    "COLD_NAME",
    "dataset_fingerprint",
    "find_floorplan",
    "looks_like_dataset",
    "parse_cold_name",
    "read_dataset",
    "read_groundtruth",
    "read_odometry_tdf",
]

_NUM = r"-?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
#: A COLD image name: ``t<sec>.<usec>_x<x>_y<y>_a<theta>.jpeg`` (metres, radians).
COLD_NAME = re.compile(
    rf"^t(?P<t>\d+(?:\.\d+)?)_x(?P<x>{_NUM})_y(?P<y>{_NUM})_a(?P<a>{_NUM})\.(?:jpe?g|png)$"
)
IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp", ".ppm", ".pgm"}


def parse_cold_name(name: str) -> tuple[float, float, float, float]:
    """(timestamp_s, x_m, y_m, theta_rad) from a COLD image name, at full precision."""
    match = COLD_NAME.match(name)
    if match is None:
        raise ValueError(name)
    heading = float(match["a"])  # beyond a float (1e400) it reads as infinity: kept so, and refused by the caller
    theta = float(wrap_angle(heading)) if math.isfinite(heading) else heading
    return float(match["t"]), float(match["x"]), float(match["y"]), theta


def _read_text(path: Path) -> str:
    """A dataset text file as UTF-8, or the one-line error naming it."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None


def _finite(values: tuple[float, ...], where: str, what: str) -> tuple[float, ...]:
    """``values`` when every one is finite; a NaN or infinity is refused, naming where it was."""
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"{where}: {what} must be finite numbers, got {', '.join(repr(v) for v in values)}")
    return values


def _covered(timestamps: np.ndarray, t_known: np.ndarray, source: Path) -> None:
    """Refuse frames that lie outside the time span of the poses they are interpolated from.

    Outside that span interpolation would repeat the first or last pose; a gap of one pose interval
    (the median spacing) at either end is tolerated, as a recording's streams rarely start together.
    """
    slack = float(np.median(np.diff(t_known))) if len(t_known) > 1 else 0.0
    outside = np.flatnonzero((timestamps < t_known[0] - slack) | (timestamps > t_known[-1] + slack))
    if outside.size:
        raise InputError(
            f"{source}: poses cover t={t_known[0]:.6f}..{t_known[-1]:.6f} s, but {outside.size} of "
            f"{len(timestamps)} frames lie outside (first at t={timestamps[outside[0]]:.6f} s)"
        )


def _malformed(names: list[str], where: Path) -> InputError:
    shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
    return InputError(f"{where}: {len(names)} file name(s) not in COLD form t<sec>_x<x>_y<y>_a<rad>: {shown}")


def read_odometry_tdf(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read ``odom.tdf``: lines ``<timestamp_s> <x_m> <y_m> <theta_rad>``, ``#`` comments.

    Returns (timestamps (M,), poses (M, 3)).
    """
    rows: list[tuple[float, float, float, float]] = []
    for lineno, line in enumerate(_read_text(path).splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        try:
            if len(parts) < 4:
                raise ValueError
            row = (float(parts[0]), float(parts[1]), float(parts[2]), float(parts[3]))
        except ValueError:
            raise InputError(f"{path}:{lineno}: expected '<timestamp> <x> <y> <theta>', got {line!r}") from None
        rows.append(_finite(row, f"{path}:{lineno}", "timestamp, x, y and theta"))
    if len(rows) < 2:
        raise InputError(f"{path}: needs at least two odometry readings, found {len(rows)}")
    data = np.array(rows, dtype=float)
    order = np.argsort(data[:, 0], kind="stable")
    return data[order, 0], data[order, 1:]


def _read_places(path: Path) -> dict[str, str]:
    """``places.lst``: image name → place name; an image listed twice with two places is refused."""
    entries: dict[str, str] = {}
    for lineno, line in enumerate(_read_text(path).splitlines(), start=1):
        line = line.strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) != 2:
            raise InputError(f"{path}:{lineno}: expected '<image name> <place name>', got {line!r}")
        image, place = parts
        if entries.setdefault(image, place) != place:
            raise InputError(f"{path}:{lineno}: {image} is listed twice, as {entries[image]} and as {place}")
    return entries


def _labels(place: str | None, where: str) -> tuple[str | None, str | None]:
    if place is None:
        return None, None
    try:
        return parse_place(place)
    except ValueError:
        raise InputError(f"{where}: {place!r} is not a COLD place name") from None


def read_groundtruth(root: Path, names: list[str]) -> tuple[np.ndarray | None, list[list[str]] | None,
                                                                list[str | None] | None]:
    """Doorway flags, visible objects and rooms from a simulator's ground-truth sidecar, if present."""
    path = root / GROUNDTRUTH
    if not path.exists():
        return None, None, None
    try:
        table = pq.read_table(path, columns=["image_name", "room", "in_doorway", "visible_objects"])
    except (pa.ArrowInvalid, OSError, KeyError) as exc:
        raise InputError(f"{path}: unreadable ground-truth sidecar ({exc})") from None
    index = {name: i for i, name in enumerate(table.column("image_name").to_pylist())}
    missing = [n for n in names if n not in index]
    if missing:
        raise InputError(f"{path}: no ground truth for {len(missing)} frame(s), first {missing[0]}")
    rows = [index[n] for n in names]
    doorway = np.asarray(table.column("in_doorway").to_numpy(zero_copy_only=False), dtype=bool)[rows]
    objects_col = table.column("visible_objects").to_pylist()
    rooms_col = table.column("room").to_pylist()
    return doorway, [list(objects_col[i] or []) for i in rows], [rooms_col[i] for i in rows]


def _parse_cold_names(names: list[str], where: Path) -> list[tuple[float, float, float, float]]:
    """(t, x, y, theta) of each COLD name; a name not in COLD form, or holding a NaN or infinity, is refused."""
    parsed = []
    bad = []
    for name in names:
        try:
            parsed.append(parse_cold_name(name))
        except ValueError:
            bad.append(name)
    if bad:
        raise _malformed(bad, where)
    for name, values in zip(names, parsed, strict=True):
        _finite(values, f"{where}/{name}", "the name's t, x, y and a")
    return parsed


def _read_cold(root: Path) -> Frames:
    cam = root / "std_cam"
    places_file = root / "localization" / "places.lst"
    places = _read_places(places_file) if places_file.exists() else {}
    if cam.is_dir():
        files = sorted(p for p in cam.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise InputError(f"{cam}: folder holds no images")
        names = [p.name for p in files]
        paths: list[str | None] = [str(p.resolve()) for p in files]
    elif places:
        names = list(places)
        paths = [None] * len(names)
    else:
        raise InputError(f"{root}: a COLD folder needs std_cam/ images or localization/places.lst")
    parsed = _parse_cold_names(names, cam if cam.is_dir() else places_file)
    order = np.argsort([p[0] for p in parsed], kind="stable")
    names = [names[i] for i in order]
    paths = [paths[i] for i in order]
    values = np.array([parsed[i] for i in order], dtype=float).reshape(-1, 4)
    timestamps = values[:, 0]
    duplicates = np.flatnonzero(np.diff(timestamps) <= 0)
    if duplicates.size:
        raise InputError(f"{root}: two frames share timestamp {timestamps[duplicates[0]]:.6f}")
    pose_gt = values[:, 1:]
    labels = [_labels(places.get(n), str(places_file)) for n in names]
    rooms = [r for r, _ in labels]
    categories = [c for _, c in labels]
    pose_odom = np.full_like(pose_gt, np.nan)
    odom_file = root / "odom_scans" / "odom.tdf"
    if odom_file.exists():
        t_odom, poses = read_odometry_tdf(odom_file)
        _covered(timestamps, t_odom, odom_file)
        pose_odom = unwrap_interp(timestamps, t_odom, poses)
    doorway, objects, gt_rooms = read_groundtruth(root, names)
    if gt_rooms is not None and not any(rooms):
        labels = [_labels(r, str(root / GROUNDTRUTH)) for r in gt_rooms]
        rooms = [r for r, _ in labels]
        categories = [c for _, c in labels]
    return Frames(
        sequence=root.name,
        timestamp_s=timestamps,
        image_name=names,
        image_path=paths,
        pose_gt=pose_gt,
        pose_odom=pose_odom,
        room=rooms,
        category=categories,
        in_doorway=doorway,
        visible_objects=objects,
    )


def _read_tum(path: Path) -> tuple[np.ndarray, np.ndarray]:
    rows = []
    for lineno, line in enumerate(_read_text(path).splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        try:
            if len(parts) != 8:
                raise ValueError
            values = tuple(float(v) for v in parts)
        except ValueError:
            raise InputError(f"{path}:{lineno}: expected 'timestamp tx ty tz qx qy qz qw', got {line!r}") from None
        t, tx, ty, _tz, qx, qy, qz, qw = _finite(values, f"{path}:{lineno}", "the timestamp, position and quaternion")
        if qx * qx + qy * qy + qz * qz + qw * qw == 0.0:
            raise InputError(f"{path}:{lineno}: the quaternion is zero")
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        rows.append((t, tx, ty, yaw))
    if not rows:
        raise InputError(f"{path}: no poses")
    data = np.array(rows)
    order = np.argsort(data[:, 0])
    return data[order, 0], data[order, 1:]


#: The pose files of a generic dataset folder: CSV, then the TUM-style names in the order they are looked for.
CSV_POSE_FILE = "poses.csv"
TUM_POSE_FILES = ("poses.txt", "groundtruth.txt", "poses.tum")


def looks_like_dataset(path: Path) -> bool:
    """Whether ``path`` holds a recording a reader takes (a bag, a COLD folder, images with a pose file) rather
    than, say, a run folder; it checks only which files are there, not that they read."""
    from vtslam_cli.io.bags import is_bag

    path = Path(path)
    marks = ("std_cam", "localization", CSV_POSE_FILE, *TUM_POSE_FILES)
    return is_bag(path) or (path.is_dir() and any((path / mark).exists() for mark in marks))


# complexity: one branch per pose-file layout (poses.csv, TUM-style poses.txt), each with its own checks
def _read_generic(root: Path) -> Frames:  # noqa: C901
    images_dir = root / "images" if (root / "images").is_dir() else root
    csv_file = root / CSV_POSE_FILE
    tum_file = next((root / n for n in TUM_POSE_FILES if (root / n).exists()), None)
    if csv_file.exists():
        records = []
        reader = csv.DictReader(io.StringIO(_read_text(csv_file), newline=""))
        required = {"image", "timestamp", "x", "y", "theta"}
        try:
            if reader.fieldnames is None or not required <= set(reader.fieldnames):
                raise InputError(f"{csv_file}: needs columns image,timestamp,x,y,theta, got {reader.fieldnames}")
            for row in reader:
                lineno = reader.line_num
                try:
                    values = (float(row["timestamp"]), float(row["x"]), float(row["y"]), float(row["theta"]))
                except (TypeError, ValueError):
                    raise InputError(f"{csv_file}:{lineno}: malformed row {row}") from None
                _finite(values, f"{csv_file}:{lineno}", "timestamp, x, y and theta")
                records.append((row["image"], *values))
        except csv.Error as exc:
            raise InputError(f"{csv_file}:{reader.line_num}: not readable as CSV ({exc})") from None
        if not records:
            raise InputError(f"{csv_file}: no rows")
        records.sort(key=lambda r: r[1])
        names = [r[0] for r in records]
        missing = [n for n in names if not n or not (images_dir / n).is_file()]
        if missing:
            raise InputError(f"{csv_file}: {len(missing)} image(s) not found, first {missing[0]}")
        timestamps = np.array([r[1] for r in records])
        poses = np.array([r[2:] for r in records], dtype=float)
    elif tum_file is not None:
        files = sorted(p for p in images_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise InputError(f"{images_dir}: folder holds no images")
        bad = []
        stamps = []
        for p in files:
            try:
                stamp = float(p.stem)
            except ValueError:
                stamp = math.nan
            if math.isfinite(stamp):
                stamps.append(stamp)
            else:
                bad.append(p.name)
        if bad:
            shown = ", ".join(bad[:3])
            raise InputError(f"{images_dir}: {len(bad)} image name(s) are not timestamps (<seconds>.<ext>): {shown}")
        order = np.argsort(stamps)
        files = [files[i] for i in order]
        names = [p.name for p in files]
        timestamps = np.array(stamps)[order]
        t_known, pose_known = _read_tum(tum_file)
        _covered(timestamps, t_known, tum_file)
        poses = unwrap_interp(timestamps, t_known, pose_known)
    else:
        raise InputError(
            f"{root}: not a dataset: expected a COLD folder (std_cam/, localization/places.lst) "
            "or images with poses.csv or a TUM poses.txt"
        )
    if np.any(np.diff(timestamps) <= 0):
        raise InputError(f"{root}: timestamps must be strictly increasing")
    poses = np.column_stack([poses[:, :2], wrap_angle(poses[:, 2])])
    n = len(names)
    return Frames(
        sequence=root.name,
        timestamp_s=timestamps,
        image_name=names,
        image_path=[str((images_dir / name).resolve()) for name in names],
        pose_gt=poses,
        pose_odom=np.full((n, 3), np.nan),
        room=[None] * n,
        category=[None] * n,
    )


def read_dataset(root: str | Path, *, images_dir: Path | None = None, topics: BagTopics | None = None) -> Frames:
    """Read a COLD or generic dataset folder, or a ROS bag, into :class:`Frames`.

    A bag's images are written into ``images_dir`` (None: frames without images); ``topics`` chooses its
    image and odometry topics (see :mod:`vtslam_cli.io.bags`).
    """
    from vtslam_cli.io.bags import BagTopics, is_bag, read_bag

    root = Path(root)
    if not root.exists():
        raise InputError(f"{root}: dataset folder not found")
    if is_bag(root):
        return read_bag(root, images_dir, topics=topics or BagTopics())
    if topics is not None and (topics.image or topics.odom):
        raise InputError(f"{root}: --image-topic and --odom-topic choose the topics of a bag; this is not a bag")
    if not root.is_dir():
        raise InputError(f"{root}: not a folder")
    if (root / "std_cam").is_dir() or (root / "localization" / "places.lst").exists():
        return _read_cold(root)
    return _read_generic(root)


def find_floorplan(root: str | Path) -> Path | None:
    """The dataset's ``floorplan/`` folder when it has one with a ``map.yaml``."""
    candidate = Path(root) / "floorplan"
    return candidate if (candidate / "map.yaml").is_file() else None


def _visible_files(root: Path) -> list[Path]:
    """The files under ``root``, sorted, none in or under a hidden (dot) entry; a folder that vanishes while
    it is walked is skipped."""
    found: list[Path] = []
    for folder, dirs, files in os.walk(root):
        dirs[:] = [d for d in dirs if not d.startswith(".")]
        found.extend(p for p in (Path(folder) / f for f in files if not f.startswith(".")) if p.is_file())
    return sorted(found)


def dataset_fingerprint(root: str | Path) -> str:
    """A checksum of what a dataset reader reads: file names and sizes of images, contents of the rest.

    Hidden entries (a leading dot: another process's temporary files, which come and go as it writes) are
    left out: no reader reads them, and a file that vanished between listing and reading stopped a suite
    that shared its render cache with another."""
    from vtslam_cli.io.bags import BAG_FILE_SUFFIXES, bag_checksum

    root = Path(root)
    if root.is_file():
        return bag_checksum(root)
    digest = hashlib.sha256()
    for path in _visible_files(root):
        rel = path.relative_to(root).as_posix()
        if rel.startswith("floorplan/"):
            continue
        digest.update(rel.encode())
        if path.suffix.lower() in IMAGE_SUFFIXES:
            digest.update(str(path.stat().st_size).encode())
        elif path.suffix.lower() in BAG_FILE_SUFFIXES:
            digest.update(bag_checksum(path).encode())
        else:
            digest.update(path.read_bytes())
    return digest.hexdigest()
