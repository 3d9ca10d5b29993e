"""Seeded synthetic labelled worlds for the label/query/route tests: a corridor with rooms that hold objects.

A world is a corridor of nodes along x with a room node off every other corridor node. Each room
category holds COCO classes (as the simulator's rooms do); each keyframe of a node sees a random
subset of its room's objects (partial visibility, seeded), and corridor keyframes sometimes see a
corridor object. The graph is written with the graph store, and a frames table carrying the
per-frame ``visible_objects`` (what the ``groundtruth`` detector reads) is written beside it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vtslam_cli.core.frames import Frames
from vtslam_cli.core.mapping.graph import EdgeKind, Graph, PoseFrame
from vtslam_cli.io.artefacts import write_table
from vtslam_cli.io.frames_table import frames_to_table
from vtslam_cli.io.graph_store import write_graph
from vtslam_cli.io.schemas import FRAMES

#: What each room category of the synthetic world holds (COCO classes).
WORLD_OBJECTS: dict[str, tuple[str, ...]] = {
    "CR": ("potted plant", "bench", "clock"),
    "1PO": ("chair", "laptop", "tv", "keyboard", "mouse", "book"),
    "2PO": ("chair", "laptop", "tv", "keyboard", "mouse", "book", "cup"),
    "KT": ("refrigerator", "microwave", "sink", "oven", "cup", "bottle", "toaster"),
    "TL": ("toilet", "sink"),
    "PA": ("book", "clock", "potted plant"),
    "ST": ("potted plant",),
    "CNR": ("chair", "dining table", "tv", "laptop", "bottle"),
}

#: Rooms off the corridor of the default world, in order along it.
ALL_ROOMS = ("1PO", "KT", "TL", "2PO", "CNR", "PA", "ST", "1PO", "TL")


def make_world_graph(rooms: tuple[str, ...] = ALL_ROOMS, *, keyframes: int = 4, seed: int = 0,
                     visibility: float = 0.6) -> tuple[Graph, list[list[str]]]:
    """The graph and the per-frame visible objects (frame index = position in the list)."""
    rng = np.random.default_rng(seed)
    pose, category, visible_per_node = [], [], []
    edges_u, edges_v = [], []
    for i, room in enumerate(rooms):
        corridor = len(pose)
        pose.append((3.0 * i, 0.0, 0.0))
        category.append("CR")
        room_node = len(pose)
        pose.append((3.0 * i, 2.5, np.pi / 2))
        category.append(room)
        edges_u += [corridor]
        edges_v += [room_node]
        if i:
            edges_u.append(corridor - 2)
            edges_v.append(corridor)
    for cat in category:
        held = WORLD_OBJECTS[cat]
        frames = []
        for _ in range(keyframes):
            p = visibility if cat != "CR" else 0.2
            seen = [o for o in held if rng.random() < p]
            if cat != "CR" and not seen:
                seen = [held[int(rng.integers(len(held)))]]
            frames.append(seen)
        visible_per_node.append(frames)
    k = len(pose)
    node_keyframes = tuple(tuple(range(n * keyframes, (n + 1) * keyframes)) for n in range(k))
    pose_arr = np.asarray(pose, dtype=np.float64)
    u, v = np.asarray(edges_u), np.asarray(edges_v)
    desc = rng.normal(size=(k * keyframes, 8)).astype(np.float32)
    desc /= np.linalg.norm(desc, axis=1, keepdims=True)
    graph = Graph(
        node_id=np.arange(k) * 10 + 3,  # ids are not rows
        pose=pose_arr,
        cov=np.tile(np.eye(3) * 0.01, (k, 1, 1)),
        keyframes=node_keyframes,
        keyframe_images=tuple(tuple(f"t{f}.jpeg" for f in kf) for kf in node_keyframes),
        segments=tuple((n,) for n in range(k)),
        gt_xy=pose_arr[:, :2].copy(),
        room=tuple(f"{c}-A" for c in category),
        category=tuple(category),
        edge_u=u * 10 + 3,
        edge_v=v * 10 + 3,
        edge_kind=tuple(EdgeKind.SEQUENTIAL for _ in u),
        edge_length_m=np.linalg.norm(pose_arr[u, :2] - pose_arr[v, :2], axis=1),
        descriptors=desc,
        descriptor_node=np.repeat(np.arange(k) * 10 + 3, keyframes),
        descriptor_frame=np.arange(k * keyframes),
        pose_frame=PoseFrame.GT,
        sequence="synthetic",
    )
    visible = [objs for node in visible_per_node for objs in node]
    return graph, visible


def write_world(run_dir: Path, rooms: tuple[str, ...] = ALL_ROOMS, *, seed: int = 0, keyframes: int = 4,
                image_paths: list[str] | None = None, with_objects: bool = True) -> Path:
    """Write frames.parquet and the graph of a synthetic world into ``run_dir``."""
    graph, visible = make_world_graph(rooms, keyframes=keyframes, seed=seed)
    n = len(visible)
    frames = Frames(
        sequence="synthetic",
        timestamp_s=np.arange(n, dtype=np.float64) * 0.2,
        image_name=[f"t{f}.jpeg" for f in range(n)],
        image_path=image_paths if image_paths is not None else [None] * n,
        pose_gt=np.zeros((n, 3)),
        pose_odom=np.zeros((n, 3)),
        room=[None] * n,
        category=[None] * n,
        visible_objects=visible if with_objects else None,
    )
    manifest = write_table(FRAMES.path(run_dir), frames_to_table(frames), artefact=FRAMES.name,
                           schema_version=FRAMES.schema_version, stage="frames", config={}, inputs={})
    write_graph(run_dir, graph, stage="build-graph", config={"seed": seed}, inputs={FRAMES.name: manifest.sha256})
    return Path(run_dir)
