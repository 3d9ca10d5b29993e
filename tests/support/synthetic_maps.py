"""Seeded synthetic topological maps of one world, as several recordings would build them.

A world is a lattice of places (4 m apart, as segments are long), each with a room label and an appearance (a random
unit descriptor). A recording walks a route over the places; every visit is a node unless the
recording closes the loop onto its earlier node of that place (with probability ``p_close``,
otherwise a duplicate node appears, as a real builder sometimes fails to close). Its node poses are
ground truth plus a drifting error, expressed in the recording's own odometry frame (an arbitrary
SE(2) away from the world frame); its keyframe descriptors are the place's appearance plus noise.

The appearance depends on the place alone, as a panoramic camera's views do: recordings that cross a place
along the rows and along the columns see one view. :data:`EITHER_WAY` is the alignment that takes them so.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pyarrow as pa

from vtslam_cli.core.floorplan import Floorplan
from vtslam_cli.core.frames import Frames
from vtslam_cli.core.geometry import apply_se2, wrap_angle
from vtslam_cli.core.mapping.align import AlignConfig
from vtslam_cli.core.mapping.graph import Decision, DecisionKind, EdgeKind, Graph, PoseFrame, Trajectory
from vtslam_cli.io.artefacts import write_table
from vtslam_cli.io.floorplan import write_floorplan
from vtslam_cli.io.frames_table import frames_to_table
from vtslam_cli.io.graph_store import write_graph
from vtslam_cli.io.schemas import FRAMES, SEGMENTS

SPACING_M = 4.0

#: Alignment of these maps' views by position alone: their appearance is a place's, whichever way it is crossed.
EITHER_WAY = AlignConfig(appearance_max_turn_rad=None)


@dataclasses.dataclass(frozen=True)
class World:
    xy: np.ndarray  # (P, 2) place centres, world frame
    room: list[str]
    appearance: np.ndarray  # (P, D) float32 unit vectors
    shape: tuple[int, int]  # lattice (rows, cols)


@dataclasses.dataclass(frozen=True)
class Recording:
    graph: Graph
    place: np.ndarray  # (K,) place index of each node
    world_from_frame: np.ndarray  # (3,) SE(2) taking the recording's frame into the world frame


def make_world(rows: int = 6, cols: int = 8, dim: int = 32, seed: int = 0) -> World:
    rng = np.random.default_rng(seed)
    iy, ix = np.divmod(np.arange(rows * cols), cols)
    xy = np.column_stack([ix * SPACING_M, iy * SPACING_M]).astype(float)
    room = [f"R{r // 2}{c // 3}-A" for r, c in zip(iy, ix, strict=True)]
    appearance = rng.normal(size=(rows * cols, dim)).astype(np.float32)
    appearance /= np.linalg.norm(appearance, axis=1, keepdims=True)
    return World(xy, room, appearance, (rows, cols))


def snake_route(world: World, by: str = "rows") -> list[int]:
    rows, cols = world.shape
    route: list[int] = []
    if by == "rows":
        for r in range(rows):
            cs = range(cols) if r % 2 == 0 else range(cols - 1, -1, -1)
            route.extend(r * cols + c for c in cs)
    else:
        for c in range(cols):
            rs = range(rows) if c % 2 == 0 else range(rows - 1, -1, -1)
            route.extend(r * cols + c for r in rs)
    return route


def loop_route(world: World, laps: int = 2) -> list[int]:
    """The lattice's outer ring, walked ``laps`` times (revisits for loop closures)."""
    rows, cols = world.shape
    ring = [c for c in range(cols)] + [r * cols + cols - 1 for r in range(1, rows)]
    ring += [(rows - 1) * cols + c for c in range(cols - 2, -1, -1)] + [r * cols for r in range(rows - 2, 0, -1)]
    return ring * laps


def make_recording(
    world: World,
    route: list[int],
    *,
    seed: int,
    world_from_frame: tuple[float, float, float] = (0.0, 0.0, 0.0),
    drift_m: float = 0.05,
    place_noise_m: float = 0.3,
    desc_noise: float = 0.3,
    p_close: float = 0.8,
    keyframes: int = 3,
    sequence: str = "rec",
    pose_frame: PoseFrame = PoseFrame.ODOMETRY,
) -> Recording:
    rng = np.random.default_rng(seed)
    node_of_place: dict[int, int] = {}
    place: list[int] = []
    pose_world: list[np.ndarray] = []
    gt: list[np.ndarray] = []
    visit_node: list[int] = []
    loop_visit: list[bool] = []
    drift = np.zeros(2)
    for step, p in enumerate(route):
        drift = drift + rng.normal(scale=drift_m, size=2)
        nxt = route[min(step + 1, len(route) - 1)]
        prv = route[max(step - 1, 0)]
        heading = np.arctan2(*(world.xy[nxt] - world.xy[prv])[::-1]) if nxt != prv else 0.0
        if p in node_of_place and rng.random() < p_close:
            visit_node.append(node_of_place[p])
            loop_visit.append(True)
            continue
        node = len(place)
        node_of_place[p] = node
        place.append(p)
        true_xy = world.xy[p] + rng.normal(scale=place_noise_m, size=2)
        gt.append(true_xy)
        pose_world.append(np.array([*(true_xy + drift), wrap_angle(heading + rng.normal(scale=0.05))]))
        visit_node.append(node)
        loop_visit.append(False)
    k = len(place)
    pose_w = np.array(pose_world)
    # Recording frame: world = T · frame, so frame = T⁻¹ · world.
    theta, tx, ty = world_from_frame
    c, s = np.cos(-theta), np.sin(-theta)
    inv = np.array([-theta, -(c * tx - s * ty), -(s * tx + c * ty)])
    pose = apply_se2(inv, pose_w)
    edges: dict[tuple[int, int], EdgeKind] = {}
    for a, b, is_loop in zip(visit_node[:-1], visit_node[1:], loop_visit[1:], strict=True):
        if a != b and (min(a, b), max(a, b)) not in edges:
            edges[(min(a, b), max(a, b))] = EdgeKind.LOOP if is_loop else EdgeKind.SEQUENTIAL
    eu = np.array([e[0] for e in edges], dtype=np.int64)
    ev = np.array([e[1] for e in edges], dtype=np.int64)
    frames = [tuple(range(n * keyframes, (n + 1) * keyframes)) for n in range(k)]
    desc = np.repeat(world.appearance[place], keyframes, axis=0)
    desc = desc + rng.normal(scale=desc_noise / np.sqrt(desc.shape[1]), size=desc.shape).astype(np.float32)
    desc /= np.linalg.norm(desc, axis=1, keepdims=True)
    graph = Graph(
        node_id=np.arange(k) * 10 + 7,  # ids are not rows
        pose=pose,
        cov=np.tile(np.diag([0.1, 0.1, 0.01]), (k, 1, 1)),
        keyframes=tuple(frames),
        keyframe_images=tuple(tuple(f"{sequence}_{f:05d}.jpeg" for f in fr) for fr in frames),
        segments=tuple((n,) for n in range(k)),
        gt_xy=np.array(gt),
        room=tuple(world.room[p] for p in place),
        category=tuple(world.room[p].split("-")[0] for p in place),
        edge_u=eu * 10 + 7,
        edge_v=ev * 10 + 7,
        edge_kind=tuple(edges.values()),
        edge_length_m=np.linalg.norm(pose[eu, :2] - pose[ev, :2], axis=1),
        descriptors=desc.astype(np.float32),
        descriptor_node=np.repeat(np.arange(k) * 10 + 7, keyframes),
        descriptor_frame=np.arange(k * keyframes, dtype=np.int64),
        pose_frame=pose_frame,
        sequence=sequence,
    )
    return Recording(graph, np.array(place), np.asarray(world_from_frame, dtype=float))



def write_recording(run_dir: Path, graph: Graph, *, traj_to_map: tuple[float, float, float] | None = None,
                    grid: np.ndarray | None = None, per_frame: bool = False, t0_s: float = 0.0) -> Path:
    """Write ``graph`` as ``vtslam build-graph`` would, with a floor plan beside it when a transform is given.

    ``grid`` is the floor plan's occupancy (the same one for every recording unless given). With
    ``per_frame`` the run also gets frames, segments, decisions and a trajectory: each node's
    keyframes are its segment's frames, every frame sits at its node's pose (ground truth at the
    node's), one decision per segment.
    """
    extra = {}
    if traj_to_map is not None:
        plan = Floorplan(np.full((8, 8), 254, np.uint8) if grid is None else grid, 1.0, (0.0, 0.0), (), traj_to_map)
        extra["floorplan"] = str(write_floorplan(run_dir.parent / f"{run_dir.name}-floorplan", plan))
    decisions = trajectory = None
    if per_frame:
        frame_node = np.zeros(max(f for row in graph.keyframes for f in row) + 1, dtype=np.int64)
        for row, frames in enumerate(graph.keyframes):
            frame_node[list(frames)] = row
        n = len(frame_node)
        pose = graph.pose[frame_node]
        gt = np.column_stack([graph.gt_xy[frame_node], np.zeros(n)])
        frames = Frames(
            sequence=graph.sequence, timestamp_s=t0_s + 0.2 * np.arange(n), image_name=[f"f{f}.jpeg" for f in range(n)],
            image_path=[f"/data/{graph.sequence}/f{f}.jpeg" for f in range(n)], pose_gt=gt, pose_odom=pose,
            room=[graph.room[r] for r in frame_node], category=[graph.category[r] for r in frame_node],
        )
        common = {"stage": "frames", "config": {}, "inputs": {}}
        write_table(FRAMES.path(run_dir), frames_to_table(frames), artefact=FRAMES.name,
                    schema_version=FRAMES.schema_version, extra={"frames": n, **extra}, **common)
        seg = [(s, min(k), max(k), k[0], list(k)) for row in range(graph.num_nodes)
               for s, k in [(graph.segments[row][0], graph.keyframes[row])]]
        segments = pa.table({
            "segment": pa.array([r[0] for r in seg], pa.int64()), "start": pa.array([r[1] for r in seg], pa.int64()),
            "end": pa.array([r[2] for r in seg], pa.int64()),
            "representative": pa.array([r[3] for r in seg], pa.int64()),
            "keyframes": pa.array([r[4] for r in seg], pa.list_(pa.int64())),
        })
        write_table(SEGMENTS.path(run_dir), segments, artefact=SEGMENTS.name, schema_version=SEGMENTS.schema_version,
                    **common)
        decisions = [
            Decision(segment=s, node=int(graph.node_id[row]), candidates=(), best_candidate=-1,
                     mahalanobis=float("nan"), visual_similarity=float("nan"), margin=float("nan"), accepted=False,
                     kind=DecisionKind.FIRST if row == 0 else DecisionKind.NEW, reason="synthetic", frame_new=rep)
            for row, (s, _, _, rep, _) in enumerate(seg)
        ]
        trajectory = Trajectory(np.arange(n), pose, pose, gt, graph.node_id[frame_node])
    write_graph(run_dir, graph, stage="build-graph", config={"source": graph.sequence}, inputs={}, extra=extra,
                decisions=decisions, trajectory=trajectory)
    return run_dir
