"""A small synthetic building for the graph tests and benchmark: rooms off a corridor, a robot
touring them more than once, drifting odometry, descriptors that cluster by room and vary with the
viewpoint, and segments cut at room changes (as the segment stage would roughly give).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pyarrow as pa

from vtslam_cli.core.frames import Frames
from vtslam_cli.core.geometry import compose, relative, wrap_angle
from vtslam_cli.core.mapping.dead_reckoning import MotionNoise, rtr_from_increment
from vtslam_cli.core.mapping.graph import PoseFrame
from vtslam_cli.core.mapping.graph_build import GraphInputs
from vtslam_cli.io.artefacts import write_arrays, write_table
from vtslam_cli.io.frames_table import frames_to_table
from vtslam_cli.io.schemas import DESCRIPTORS, FRAMES, SEGMENTS

ROOM_W_M = 4.0  # width of a room along the corridor
ROOM_D_M = 4.0  # depth of a room away from the corridor
CORRIDOR_HALF_M = 1.0
STEP_M = 0.06  # 0.3 m/s at 5 Hz
TURN_RAD = 0.25  # turn on the spot per frame


@dataclasses.dataclass(frozen=True)
class World:
    frames: Frames
    descriptors: np.ndarray  # (N, D) float32
    seg_start: np.ndarray
    seg_end: np.ndarray
    seg_rep: np.ndarray
    seg_keyframes: tuple[np.ndarray, ...]
    rooms_per_side: int

    def inputs(self, pose_frame: PoseFrame = PoseFrame.ODOMETRY) -> GraphInputs:
        poses = self.frames.pose_odom if pose_frame is PoseFrame.ODOMETRY else self.frames.pose_gt
        return GraphInputs(
            poses=poses, pose_frame=pose_frame, descriptors=self.descriptors, seg_start=self.seg_start,
            seg_end=self.seg_end, seg_representative=self.seg_rep, seg_keyframes=self.seg_keyframes,
            image_name=self.frames.image_name, gt=self.frames.pose_gt, room=self.frames.room,
            category=self.frames.category, sequence=self.frames.sequence,
        )


def room_of(xy: np.ndarray, rooms_per_side: int) -> list[str]:
    """Room instance of each point: CR-A in the corridor, 1PO-<letter> for the rooms."""
    out = []
    for x, y in xy:
        if abs(y) <= CORRIDOR_HALF_M:
            out.append("CR-A")
            continue
        col = int(np.clip(x // ROOM_W_M, 0, rooms_per_side - 1))
        idx = col + (rooms_per_side if y < 0 else 0)
        out.append(f"1PO-{chr(ord('A') + idx)}" if idx < 26 else f"1PO-Z{idx}")
    return out


def _route(rooms_per_side: int, laps: int, rng: np.random.Generator) -> np.ndarray:
    """Waypoints (W, 2): along the corridor, into each room and a small loop inside, back out."""
    points = [np.array([0.5, 0.0])]
    for lap in range(laps):
        order = list(range(2 * rooms_per_side))
        if lap % 2:
            order = order[::-1]
        for idx in order:
            col, sign = idx % rooms_per_side, (1 if idx < rooms_per_side else -1)
            door_x = (col + 0.5) * ROOM_W_M
            centre = np.array([door_x, sign * (CORRIDOR_HALF_M + ROOM_D_M / 2)])
            jitter = rng.uniform(-0.4, 0.4, 2)
            points += [np.array([door_x, 0.0]), np.array([door_x, sign * (CORRIDOR_HALF_M + 0.5)]),
                       centre + jitter + np.array([-0.8, 0.0]), centre + jitter + np.array([0.8, sign * 0.8]),
                       centre + jitter + np.array([0.8, -sign * 0.3]), np.array([door_x, sign * 1.5]),
                       np.array([door_x, 0.0])]
    return np.array(points)


def _walk(waypoints: np.ndarray) -> np.ndarray:
    """Poses (N, 3): straight moves of STEP_M along the route, turns on the spot at the corners."""
    poses = [np.array([*waypoints[0], 0.0])]
    for target in waypoints[1:]:
        x, y, th = poses[-1]
        d = target - np.array([x, y])
        dist = float(np.hypot(*d))
        if dist < 1e-9:
            continue
        heading = float(np.arctan2(d[1], d[0]))
        turn = float(wrap_angle(heading - th))
        steps = int(np.ceil(abs(turn) / TURN_RAD))
        for k in range(1, steps + 1):
            poses.append(np.array([x, y, wrap_angle(th + turn * k / steps)]))
        n = max(1, round(dist / STEP_M))
        for k in range(1, n + 1):
            p = np.array([x, y]) + d * k / n
            poses.append(np.array([p[0], p[1], heading]))
    return np.array(poses)


def sample_odometry(gt: np.ndarray, noise: MotionNoise, rng: np.random.Generator) -> np.ndarray:
    """Odometry poses (N, 3) from ground truth, with the rotation–translation–rotation noise model."""
    inc = relative(gt[:-1], gt[1:])
    rtr = rtr_from_increment(inc)
    a1, a2, a3, a4 = noise.alpha
    r1, t, r2 = rtr[:, 0], rtr[:, 1], rtr[:, 2]
    r1n = r1 + rng.normal(size=len(r1)) * np.sqrt(a1 * r1**2 + a2 * t**2)
    tn = t + rng.normal(size=len(t)) * np.sqrt(a3 * t**2 + a4 * (r1**2 + r2**2))
    r2n = r2 + rng.normal(size=len(r2)) * np.sqrt(a1 * r2**2 + a2 * t**2)
    noisy = np.column_stack([tn * np.cos(r1n), tn * np.sin(r1n), r1n + r2n])
    odom = np.zeros_like(gt)
    theta = np.concatenate([[0.0], np.cumsum(noisy[:, 2])])
    c, s = np.cos(theta[:-1]), np.sin(theta[:-1])
    odom[1:, 0] = np.cumsum(c * noisy[:, 0] - s * noisy[:, 1])
    odom[1:, 1] = np.cumsum(s * noisy[:, 0] + c * noisy[:, 1])
    odom[:, 2] = wrap_angle(theta)
    return compose(np.array([3.0, -2.0, 0.7]), odom)  # the odometry frame is not the trajectory frame


def _descriptors(gt: np.ndarray, rooms: list[str], dim: int, rng: np.random.Generator,
                 aliased: set[str]) -> np.ndarray:
    names = sorted(set(rooms))
    centres = {r: rng.normal(size=dim) for r in names}
    shared = rng.normal(size=dim)
    for r in aliased:  # rooms in ``aliased`` look the same (perceptual aliasing)
        centres[r] = shared
    centre = np.array([centres[r] / np.linalg.norm(centres[r]) for r in rooms])
    freq = rng.normal(size=(dim, 4))
    phase = rng.uniform(0, 2 * np.pi, dim)
    feat = np.column_stack([gt[:, 0] / 1.5, gt[:, 1] / 1.5, 2 * np.cos(gt[:, 2]), 2 * np.sin(gt[:, 2])])
    view = np.cos(feat @ freq.T + phase) * np.sqrt(2.0 / dim)
    desc = centre + 0.45 * view + 0.08 * rng.normal(size=(len(gt), dim)) / np.sqrt(dim)
    return (desc / np.linalg.norm(desc, axis=1, keepdims=True)).astype(np.float32)


def _segments(rooms: list[str], max_len: int, keyframes: int) -> tuple[np.ndarray, ...]:
    starts = [0]
    for i in range(1, len(rooms)):
        if rooms[i] != rooms[i - 1] or i - starts[-1] >= max_len:
            starts.append(i)
    start = np.array(starts, dtype=np.int64)
    end = np.append(start[1:] - 1, len(rooms) - 1)
    rep = (start + end) // 2
    kfs = tuple(np.unique(np.linspace(a, b, keyframes).round().astype(np.int64)) for a, b in zip(start, end,
                                                                                                     strict=True))
    return start, end, rep, kfs


def make_world(rooms_per_side: int = 3, laps: int = 2, seed: int = 0, dim: int = 64,
               noise: MotionNoise | None = None, aliased: tuple[str, ...] = (), max_segment: int = 60,
               keyframes: int = 5, min_frames: int = 0) -> World:
    """A seeded synthetic recording; ``min_frames`` adds laps until the trajectory is that long."""
    rng = np.random.default_rng(seed)
    noise = noise or MotionNoise()
    gt = _walk(_route(rooms_per_side, laps, rng))
    while len(gt) < min_frames:
        more = _walk(np.vstack([gt[-1:, :2], _route(rooms_per_side, laps, rng)]))
        gt = np.vstack([gt, more[1:]])
    n = len(gt)
    rooms = room_of(gt[:, :2], rooms_per_side)
    odom = sample_odometry(gt, noise, rng)
    door = np.array([abs(abs(y) - CORRIDOR_HALF_M) < 0.3 for y in gt[:, 1]])
    frames = Frames(
        sequence="synthetic", timestamp_s=np.arange(n) * 0.2,
        image_name=[f"t{i * 0.2:.6f}.jpeg" for i in range(n)], image_path=[None] * n,
        pose_gt=gt, pose_odom=odom, room=rooms, category=[r.split("-")[0] for r in rooms],
        in_doorway=door, visible_objects=None,
    )
    desc = _descriptors(gt, rooms, dim, rng, set(aliased))
    start, end, rep, kfs = _segments(rooms, max_segment, keyframes)
    return World(frames, desc, start, end, rep, kfs, rooms_per_side)


def write_run(world: World, run_dir: Path) -> Path:
    """Write frames.parquet, descriptors.npz and segments.parquet as the upstream stages would."""
    run_dir.mkdir(parents=True, exist_ok=True)
    frames_manifest = write_table(FRAMES.path(run_dir), frames_to_table(world.frames), artefact=FRAMES.name,
                                  schema_version=FRAMES.schema_version, stage="frames", config={},
                                  inputs={"dataset": "synthetic"},
                                  extra={"floorplan": None, "has_odometry": True, "has_gt": True})
    desc_manifest = write_arrays(
        DESCRIPTORS.path(run_dir),
        {"descriptors": world.descriptors, "frame": np.arange(len(world.descriptors), dtype=np.int64)},
        artefact=DESCRIPTORS.name, schema_version=DESCRIPTORS.schema_version, stage="embed",
        config={"encoder": "synthetic"}, inputs={FRAMES.name: frames_manifest.sha256},
        extra={"encoder": "synthetic"},
    )
    table = pa.table({
        "segment": pa.array(np.arange(len(world.seg_start)), pa.int64()),
        "start": pa.array(world.seg_start, pa.int64()),
        "end": pa.array(world.seg_end, pa.int64()),
        "representative": pa.array(world.seg_rep, pa.int64()),
        "keyframes": pa.array([k.tolist() for k in world.seg_keyframes], pa.list_(pa.int64())),
    })
    write_table(SEGMENTS.path(run_dir), table, artefact=SEGMENTS.name, schema_version=SEGMENTS.schema_version,
                stage="segment", config={"window": 30},
                inputs={FRAMES.name: frames_manifest.sha256, DESCRIPTORS.name: desc_manifest.sha256})
    return run_dir
