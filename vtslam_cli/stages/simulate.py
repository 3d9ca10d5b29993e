"""Stage ``simulate``: render a COLD-format camera sequence from a floor plan, with full ground truth.

The sequence is a generated route through a procedural office (``layout``) or a real COLD
trajectory (a folder with ``localization/places.lst`` and ``floorplan/``). The output folder is a
COLD sequence the dataset reader reads unchanged::

    OUT/std_cam/t<sec>.<usec>_x<x>_y<y>_a<theta>.jpeg   frames (pose in the trajectory frame)
    OUT/localization/places.lst                        "<image name> <place name>"
    OUT/odom_scans/odom.tdf                            "<t> <x> <y> <theta>", odometry frame
    OUT/floorplan/                                     map.png, map.yaml, rooms.json, traj_to_map.yaml,
                                                       place_names.json (outline id → place name)
    OUT/groundtruth/frames.parquet (+ manifest)        per frame ground truth
    OUT/groundtruth/revisits.parquet                   per frame loop-closure truth

Frames stream to disk one by one, so memory does not grow with the sequence. The whole folder is
built beside ``OUT`` and moved into place at the end: an interrupted run leaves nothing half-written.
"""

from __future__ import annotations

import collections
import dataclasses
import hashlib
import json
import multiprocessing
import os
import shutil
import sys
import threading
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from scipy.spatial import cKDTree

from vtslam_cli.core.floorplan import Floorplan
from vtslam_cli.core.geometry import wrap_angle
from vtslam_cli.core.memory import simulate_peak_bytes
from vtslam_cli.core.places import parse_place, room_visits
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.core.result import Result, Section, stage_title
from vtslam_cli.core.simulation.odometry import OdometryNoise, simulate_odometry
from vtslam_cli.core.simulation.office import generate_office
from vtslam_cli.core.simulation.render import Renderer
from vtslam_cli.core.simulation.scene import scene_from_floorplan, scene_from_office
from vtslam_cli.core.simulation.simulation import (
    PANORAMA_KEYS,
    SimulateConfig,
    SimulateSummary,
    cold_image_name,
    majority_places,
    path_length_m,
)
from vtslam_cli.core.simulation.trajectory import generate_route, revisits_csr, to_trajectory_frame, trajectory_to_map
from vtslam_cli.core.simulation.world import Projection, Scene
from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.artefacts import check_writable, is_fresh, read_manifest, write_json, write_manifest
from vtslam_cli.io.datasets import dataset_fingerprint, read_dataset
from vtslam_cli.io.floorplan import read_floorplan, write_floorplan
from vtslam_cli.io.resources import check_memory
from vtslam_cli.io.simulated import GROUNDTRUTH, PLACE_NAMES, REVISITS, ground_truth_schema, revisits_schema

__all__ = ["SimulateOutputs", "render_frames", "run"]

_ARTEFACT = "simulated_sequence"
_SCHEMA_VERSION = 2  # 2: visible_object_areas
_ROW_GROUP = 1000
_CHUNK = 16  # frames per task of a rendering worker
_REVISIT_BLOCK = 500  # frames per block of the loop-closure truth, at most
_PAIRS_PER_BLOCK = 100_000  # candidate frame pairs per block, at most about
_MIN_PARALLEL = {"fork": 64, "spawn": 1500}  # shorter sequences render in this process


@dataclasses.dataclass(frozen=True)
class SimulateOutputs:
    """Where the sequence went, what it holds, and whether an up-to-date one was reused."""

    sequence_dir: Path
    groundtruth_path: Path
    summary: SimulateSummary
    skipped: bool

    def as_result(self, written: Path | None = None, format_name: str = "cold") -> Result:
        """``vtslam simulate``'s report: what the sequence holds. ``written`` is where it went when that is not
        ``sequence_dir`` (a bag made from it), ``format_name`` the format it was written in."""
        summary, written = self.summary, written or self.sequence_dir
        rows = (
            ("frames", f"{summary.frames} ({summary.size}, {summary.condition})"),
            ("duration / path", f"{summary.duration_s:.1f} s / {summary.path_length_m:.1f} m"),
            ("rooms", f"{len(summary.rooms)} ({summary.room_visits} visits): " + ", ".join(summary.rooms)),
            ("revisit frames", str(summary.revisit_frames)),
            ("objects seen", ", ".join(summary.objects) or "—"),
        )
        payload = {"out": str(written), "format": format_name, "skipped": self.skipped,
                   **dataclasses.asdict(summary)}
        return Result(payload, (Section(stage_title(f"{summary.source} → {written}", self.skipped), ("", ""), rows,
                                        show_header=False),))


@dataclasses.dataclass(frozen=True)
class _Sequence:
    """Everything about a sequence except its images."""

    plan: Floorplan
    scene: Scene
    names: list[str]
    timestamp_s: np.ndarray  # (N,)
    pose_traj: np.ndarray  # (N, 3) trajectory frame (as in the names)
    pose_map: np.ndarray  # (N, 3) floor-plan frame
    rooms: list[str | None]  # place names
    place_names: dict[str, str]  # outline id → place name
    source: str
    copy_floorplan: Path | None  # a real sequence's floor-plan folder, copied unchanged


def _floorplan_checksum(folder: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        digest.update(path.relative_to(folder).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _inputs(trajectory: Path | None) -> dict[str, str]:
    if trajectory is None:
        return {}
    return {"trajectory": dataset_fingerprint(trajectory), "floorplan": _floorplan_checksum(trajectory / "floorplan")}


def _office_sequence(conf: SimulateConfig) -> _Sequence:
    office = generate_office(conf.seed, rooms_min=conf.rooms_min, rooms_max=conf.rooms_max,
                             corridors_max=conf.corridors_max, resolution_m=conf.grid_resolution_m,
                             wall_height_m=conf.wall_height_m, door_height_m=conf.door_height_m)
    route = generate_route(office, seed=conf.seed, variant=conf.route_variant, motion=conf.motion,
                           revisit_count=conf.revisits, frames=conf.frames, start_time_s=conf.start_time_s)
    transform = trajectory_to_map(route.pose_map[0])
    plan = dataclasses.replace(office.plan, traj_to_map=transform)
    exact = to_trajectory_frame(route.pose_map, transform)
    names = [cold_image_name(t, *p) for t, p in zip(route.timestamp_s, exact, strict=True)]
    # the names round poses to micro-units: the ground truth is what the names say
    pose_traj = np.round(exact, 6)
    timestamps = np.round(route.timestamp_s, 6)
    places = office.place_names
    outlines = plan.room_of(route.pose_map[:, :2])
    rooms = [None if o is None else places[o] for o in outlines]
    scene = scene_from_office(office, style_seed=conf.seed, wall_height_m=conf.wall_height_m,
                              door_height_m=conf.door_height_m)
    return _Sequence(plan, scene, names, timestamps, pose_traj, route.pose_map, rooms, places,
                     f"office seed {conf.seed}" + (f" route {conf.route_variant}" if conf.route_variant else ""),
                     None)


def _cold_sequence(conf: SimulateConfig, root: Path) -> _Sequence:
    frames = read_dataset(root)
    folder = root / "floorplan"
    if not (folder / "map.yaml").is_file():
        raise InputError(f"{root}: a trajectory to render needs a floorplan/ folder with map.yaml")
    plan = read_floorplan(folder)
    if not frames.has_gt:
        raise InputError(f"{root}: every frame needs a pose in its name to be rendered")
    theta = plan.traj_to_map[0]
    xy_map = plan.to_map(frames.pose_gt[:, :2])
    pose_map = np.column_stack([xy_map, wrap_angle(frames.pose_gt[:, 2] + theta)])
    outlines = plan.room_of(xy_map)
    places = majority_places(outlines, frames.room)
    scene = scene_from_floorplan(plan, places, resolution_m=conf.grid_resolution_m, style_seed=conf.seed,
                                 wall_height_m=conf.wall_height_m, door_height_m=conf.door_height_m,
                                 avoid_xy_m=xy_map, objects_seed=conf.seed)
    return _Sequence(plan, scene, list(frames.image_name), frames.timestamp_s, frames.pose_gt, pose_map,
                     list(frames.room), places, root.name, folder)


def _summary_of(extra: dict[str, Any]) -> SimulateSummary:
    return SimulateSummary(**extra["summary"])


def _check_target(out_dir: Path) -> None:
    """Refuse to replace a folder that is not a simulated sequence."""
    if not out_dir.exists():
        return
    if not out_dir.is_dir():
        raise InputError(f"{out_dir}: exists and is not a folder")
    if not any(out_dir.iterdir()):
        return
    try:
        manifest = read_manifest(out_dir / GROUNDTRUTH)
    except ArtefactError:
        manifest = None
    if manifest is None or manifest.stage != "simulate":
        raise InputError(f"{out_dir}: exists and is not a sequence written by vtslam simulate; choose another -o")


# complexity: a stage's steps in order (layout or trajectory, skip, render, write), as STYLE.md's stages read
def run(conf: SimulateConfig, out_dir: Path, *, trajectory: Path | None = None, overwrite: bool = False,  # noqa: C901
        progress: ProgressFn | None = None) -> SimulateOutputs:
    """Render a sequence into ``out_dir``; skip when it is already up to date.

    Args:
        conf: the ``simulate`` section.
        out_dir: the sequence folder to write (replaced when out of date).
        trajectory: a COLD sequence folder to render instead of a generated office.
        overwrite: render even when ``out_dir`` is up to date.
        progress: called as frames are rendered.
    """
    progress = progress or no_progress
    out_dir = Path(out_dir)
    if trajectory is not None:
        trajectory = Path(trajectory)
        if not trajectory.is_dir():
            raise InputError(f"{trajectory}: trajectory folder not found")
    config = dataclasses.asdict(conf)
    config.pop("workers")  # how many processes render does not change a single byte
    if conf.projection is Projection.PERSPECTIVE:  # manifests of perspective sequences stay as they were
        for key in PANORAMA_KEYS:
            config.pop(key)
    config["trajectory"] = str(trajectory.resolve()) if trajectory is not None else None
    if trajectory is not None:  # a real trajectory: the generator's keys do not apply
        for key in ("layout", "route_variant", "frames", "rooms_min", "rooms_max", "corridors_max", "revisits",
                    "speed_m_s", "turn_rate_rad_s", "rate_hz", "motion_jitter", "start_time_s"):
            config.pop(key)
    inputs = _inputs(trajectory)
    gt_path = out_dir / GROUNDTRUTH
    if not overwrite and is_fresh(gt_path, config, inputs, _SCHEMA_VERSION):
        return SimulateOutputs(out_dir, gt_path, _summary_of(read_manifest(gt_path).extra), skipped=True)
    _check_target(out_dir)
    check_writable(out_dir.parent, f"the sequence {out_dir.name}")  # before the rendering, not after it
    sequence = _office_sequence(conf) if trajectory is None else _cold_sequence(conf, trajectory)
    if not overwrite and _images_fresh(gt_path, config, inputs):
        return SimulateOutputs(out_dir, gt_path, _redraw_odometry(out_dir, sequence, conf, config, inputs),
                               skipped=False)
    check_memory(simulate_peak_bytes(len(sequence.names), conf.camera.width, conf.camera.height, conf.workers),
                 f"vtslam simulate ({len(sequence.names)} frames of {conf.camera.width}x{conf.camera.height} px)",
                 "lower simulate.workers or the image size")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.parent / f".{out_dir.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        summary = _write_sequence(conf, sequence, tmp, config, inputs, progress)
        if out_dir.exists():
            shutil.rmtree(out_dir)
        os.replace(tmp, out_dir)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return SimulateOutputs(out_dir, gt_path, summary, skipped=False)


#: keys of ``simulate`` that change only ``odom.tdf``: a sequence differing in these alone keeps its images
ODOMETRY_KEYS = ("odometry_noise", "odometry_alpha", "odometry_seed")


def _images_fresh(gt_path: Path, config: dict[str, Any], inputs: dict[str, str]) -> bool:
    """True when the sequence at ``gt_path`` differs from ``config`` in its odometry keys alone."""
    try:
        manifest = read_manifest(gt_path, _ARTEFACT, _SCHEMA_VERSION)
    except ArtefactError:
        return False
    if manifest.stage != "simulate" or manifest.inputs != inputs or "odometry_noise" not in manifest.config:
        return False
    same = {k: v for k, v in config.items() if k not in ODOMETRY_KEYS}
    stored = {k: v for k, v in manifest.config.items() if k not in ODOMETRY_KEYS}
    return stored == json.loads(json.dumps(same, default=lambda v: getattr(v, "value", str(v))))


def _redraw_odometry(out_dir: Path, seq: _Sequence, conf: SimulateConfig, config: dict[str, Any],
                     inputs: dict[str, str]) -> SimulateSummary:
    """Replace only ``odom.tdf`` (written beside it, then moved: a hard-linked copy's original stays) and the
    manifest of a sequence whose images are up to date."""
    gt_path = out_dir / GROUNDTRUTH
    manifest = read_manifest(gt_path)
    tmp = out_dir / f".odom-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        _write_odometry(tmp, seq, conf)
        (out_dir / "odom_scans").mkdir(exist_ok=True)
        os.replace(tmp / "odom_scans" / "odom.tdf", out_dir / "odom_scans" / "odom.tdf")
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    write_manifest(gt_path, artefact=_ARTEFACT, schema_version=_SCHEMA_VERSION, stage="simulate", config=config,
                   inputs=inputs, extra=manifest.extra)
    return _summary_of(manifest.extra)


def _write_sequence(conf: SimulateConfig, seq: _Sequence, root: Path, config: dict[str, Any],
                    inputs: dict[str, str], progress: ProgressFn) -> SimulateSummary:
    n = len(seq.names)
    cam_dir = root / "std_cam"
    cam_dir.mkdir(parents=True)
    renderer = Renderer(seq.scene, conf.camera, conf.condition, seed=conf.seed, noise_scale=conf.noise_scale,
                        max_range_m=conf.max_range_m, object_range_m=conf.object_range_m)
    categories = [o.category for o in seq.scene.objects]
    in_doorway = seq.plan.in_doorway(seq.pose_map[:, :2])
    (root / "groundtruth").mkdir()
    gt_tmp = root / GROUNDTRUTH
    schema = ground_truth_schema()
    seen: set[str] = set()
    buffer: dict[str, list] = {name: [] for name in schema.names}
    with pq.ParquetWriter(gt_tmp, schema) as writer:
        frames = render_frames(renderer, seq.pose_map, int(conf.jpeg_quality), conf.workers)
        for i, (encoded, visible_ids, visible_areas) in enumerate(frames):
            (cam_dir / seq.names[i]).write_bytes(encoded)
            largest: dict[str, float] = {}
            for k, area in zip(visible_ids, visible_areas, strict=True):
                largest[categories[k]] = max(largest.get(categories[k], 0.0), area)
            visible = sorted(largest)
            seen.update(visible)
            room = seq.rooms[i]
            row = {
                "image_name": seq.names[i],
                "timestamp": float(seq.timestamp_s[i]),
                "x": float(seq.pose_traj[i, 0]),
                "y": float(seq.pose_traj[i, 1]),
                "theta": float(seq.pose_traj[i, 2]),
                "x_map": float(seq.pose_map[i, 0]),
                "y_map": float(seq.pose_map[i, 1]),
                "theta_map": float(seq.pose_map[i, 2]),
                "room": room,
                "category": None if room is None else parse_place(room)[1],
                "in_doorway": bool(in_doorway[i]),
                "visible_objects": visible,
                "visible_object_areas": [round(largest[o], 6) for o in visible],
                "condition": conf.condition.value,
            }
            for key, value in row.items():
                buffer[key].append(value)
            if len(buffer["image_name"]) >= _ROW_GROUP or i == n - 1:
                writer.write_table(pa.table(buffer, schema=schema))
                buffer = {name: [] for name in schema.names}
            if i % 10 == 9 or i == n - 1:
                progress(i + 1, n, "frames")
    _write_places(root, seq)
    _write_odometry(root, seq, conf)
    _write_floorplan(root, seq)
    revisit_frames = _write_revisits(root, seq, conf)
    summary = _summarise(seq, conf, revisit_frames, sorted(seen))
    write_manifest(gt_tmp, artefact=_ARTEFACT, schema_version=_SCHEMA_VERSION, stage="simulate", config=config,
                   inputs=inputs, extra={"summary": dataclasses.asdict(summary), "frames": n})
    return summary


_WORKER: tuple[Renderer, int] | None = None


def _init_worker(renderer: Renderer, quality: int) -> None:
    global _WORKER
    _WORKER = (renderer, quality)


def _encode(renderer: Renderer, pose_map: np.ndarray, index: int, quality: int
            ) -> tuple[bytes, tuple[int, ...], tuple[float, ...]]:
    frame = renderer.render(pose_map, index)
    ok, encoded = cv2.imencode(".jpg", frame.image[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise InputError(f"cannot encode frame {index} as JPEG")
    return encoded.tobytes(), frame.visible, frame.visible_area


def _render_chunk(start: int, poses: np.ndarray) -> list[tuple[bytes, tuple[int, ...], tuple[float, ...]]]:
    """Worker side: render and encode frames ``start``… at ``poses`` (K, 3)."""
    if _WORKER is None:
        raise RuntimeError("rendering worker used before its initialiser ran")
    renderer, quality = _WORKER
    return [_encode(renderer, pose, start + k, quality) for k, pose in enumerate(poses)]


def _start_method() -> str:
    """``fork`` where it is safe (Linux, no other thread running): workers start at once and share
    the renderer; otherwise ``spawn``, whose workers import the package and receive a copy."""
    if sys.platform == "linux" and threading.active_count() == 1:
        return "fork"
    return "spawn"


def render_frames(renderer: Renderer, poses: np.ndarray, quality: int,
                   workers: int) -> Iterator[tuple[bytes, tuple[int, ...], tuple[float, ...]]]:
    """JPEG bytes, visible object indices and their box areas of every frame, in order, rendered by ``workers``
    processes.

    At most a few chunks are in flight, so memory does not grow with the sequence.
    """
    n = len(poses)
    workers = max(1, min(workers, os.cpu_count() or 1))
    method = _start_method()
    if workers == 1 or n < _MIN_PARALLEL[method]:
        for i in range(n):
            yield _encode(renderer, poses[i], i, quality)
        return
    context = multiprocessing.get_context(method)
    with ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker,
                             initargs=(renderer, quality)) as pool:
        starts = iter(range(0, n, _CHUNK))
        pending: collections.deque = collections.deque()
        try:
            for start in starts:
                pending.append(pool.submit(_render_chunk, start, poses[start:start + _CHUNK]))
                if len(pending) >= 3 * workers:
                    break
            while pending:
                results = pending.popleft().result()
                start = next(starts, None)
                if start is not None:
                    pending.append(pool.submit(_render_chunk, start, poses[start:start + _CHUNK]))
                yield from results
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise


def _write_places(root: Path, seq: _Sequence) -> None:
    (root / "localization").mkdir()
    with open(root / "localization" / "places.lst", "w", encoding="utf-8") as handle:
        for name, room in zip(seq.names, seq.rooms, strict=True):
            if room is not None:
                handle.write(f"{name} {room}\n")


def odometry_header(conf: SimulateConfig) -> str:
    """The first line of ``odom.tdf``: which odometry model, level and seed made it."""
    level = conf.odometry_noise
    model = (f"odometry motion model, alpha={list(conf.odometry_alpha)}" if level is OdometryNoise.PROTOCOL
             else "wheel odometry" if level is not OdometryNoise.NONE else "ground truth")
    return (f"# t x y theta: {model}, noise={level.value} seed={conf.odometry_seed}, "
            "odometry frame starting at the origin")


def _write_odometry(root: Path, seq: _Sequence, conf: SimulateConfig) -> None:
    odom = simulate_odometry(seq.pose_traj, seq.timestamp_s, conf.odometry_noise, seed=conf.odometry_seed,
                             alpha=conf.odometry_alpha)
    (root / "odom_scans").mkdir(parents=True, exist_ok=True)
    with open(root / "odom_scans" / "odom.tdf", "w", encoding="utf-8") as handle:
        handle.write(odometry_header(conf) + "\n")
        for t, (x, y, a) in zip(seq.timestamp_s, odom, strict=True):
            handle.write(f"{t:.6f} {x:.6f} {y:.6f} {a:.6f}\n")


def _write_floorplan(root: Path, seq: _Sequence) -> None:
    folder = root / "floorplan"
    if seq.copy_floorplan is not None:
        shutil.copytree(seq.copy_floorplan, folder)
    else:
        write_floorplan(folder, seq.plan)
    write_json(folder / PLACE_NAMES, dict(sorted(seq.place_names.items())))


def _write_revisits(root: Path, seq: _Sequence, conf: SimulateConfig) -> int:
    """Stream the loop-closure truth in blocks of frames; returns the frames that revisit a place."""
    schema = revisits_schema()
    xy = seq.pose_map[:, :2]
    n = len(seq.names)
    count = 0
    # blocks of frames holding about the same number of candidate pairs, so memory stays bounded
    near = cKDTree(xy).query_ball_point(xy, conf.revisit_radius_m, return_length=True)  # (N,) int
    bounds = np.searchsorted(np.cumsum(near), np.arange(1, 1 + int(near.sum()) // _PAIRS_PER_BLOCK) * _PAIRS_PER_BLOCK)
    starts = np.unique(np.concatenate([[0], bounds, np.arange(0, n, _REVISIT_BLOCK)]))
    starts = starts[starts < n]
    with pq.ParquetWriter(root / REVISITS, schema, use_dictionary=["image_name"]) as writer:
        for start, stop in zip(starts, [*starts[1:], n], strict=True):
            start, stop = int(start), int(stop)
            offsets, values = revisits_csr(xy, seq.rooms, radius_m=conf.revisit_radius_m,
                                           min_path_m=conf.revisit_min_path_m, start=start, stop=stop)
            count += int(np.count_nonzero(np.diff(offsets)))
            lists = pa.ListArray.from_arrays(pa.array(offsets.astype(np.int32)), pa.array(values, pa.int64()))
            writer.write_table(pa.table({
                "frame": pa.array(np.arange(start, stop, dtype=np.int64)),
                "image_name": pa.array(seq.names[start:stop], pa.string()),
                "revisit_of": lists,
            }, schema=schema))
    return count


def _summarise(seq: _Sequence, conf: SimulateConfig, revisit_frames: int, objects: list[str]) -> SimulateSummary:
    rooms, visits = room_visits(seq.rooms)
    n = len(seq.names)
    return SimulateSummary(
        frames=n,
        duration_s=round(float(seq.timestamp_s[-1] - seq.timestamp_s[0]), 6) if n > 1 else 0.0,
        path_length_m=round(path_length_m(seq.pose_map[:, :2]), 3),
        rooms=rooms,
        room_visits=visits,
        revisit_frames=revisit_frames,
        objects=objects,
        condition=conf.condition.value,
        size=f"{conf.camera.width}x{conf.camera.height}",
        source=seq.source,
    )
