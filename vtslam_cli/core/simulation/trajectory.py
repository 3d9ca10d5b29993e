"""Robot trajectories: generated routes through an office, and real COLD ones mapped into the floor plan.

A generated route starts in the first corridor, visits every room in the order met along the
corridors (in through the doorway, round the room, out through the doorway), then revisits some
rooms on the way back and returns to the start — loops for loop closure. The robot turns on the
spot and drives straight, at COLD-like speed (0.3 m/s), sampled at 5 Hz.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path
from scipy.spatial import cKDTree

from vtslam_cli.core.geometry import relative, wrap_angle
from vtslam_cli.core.simulation.office import Office
from vtslam_cli.core.simulation.render import stable_hash
from vtslam_cli.errors import ShapeError

__all__ = [
    "Motion",
    "Trajectory",
    "generate_route",
    "revisits",
    "revisits_csr",
    "to_trajectory_frame",
    "trajectory_to_map",
    "visits",
]


@dataclasses.dataclass(frozen=True)
class Motion:
    """How the robot moves: speed (m/s), turn rate (rad/s), frame rate (Hz), relative jitter of both."""

    speed_m_s: float = 0.3
    turn_rate_rad_s: float = 0.5
    rate_hz: float = 5.0
    jitter: float = 0.1

    def __post_init__(self) -> None:
        for name in ("speed_m_s", "turn_rate_rad_s", "rate_hz"):
            if not getattr(self, name) > 0:
                raise ShapeError(f"Motion.{name} must be positive, got {getattr(self, name)}")
        if not 0 <= self.jitter < 0.5:
            raise ShapeError(f"Motion.jitter must be within [0, 0.5), got {self.jitter}")


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """Poses in the floor-plan frame at increasing timestamps."""

    timestamp_s: np.ndarray  # (N,) float64
    pose_map: np.ndarray  # (N, 3) x_m, y_m, theta_rad in the floor-plan frame

    def __post_init__(self) -> None:
        n = len(self.timestamp_s)
        if self.pose_map.shape != (n, 3):
            raise ShapeError(f"Trajectory.pose_map must be ({n}, 3), got {self.pose_map.shape}")

    def __len__(self) -> int:
        return len(self.timestamp_s)


# complexity: gathers three kinds of nodes (centreline ends, junctions, room approaches), then chains them
def _corridor_graph(office: Office) -> tuple[np.ndarray, csr_matrix, dict[int, int]]:  # noqa: C901
    """Nodes (K, 2) along the corridor centrelines, their graph, and room index → approach node."""
    points: list[tuple[float, float]] = []

    def node(p: tuple[float, float]) -> int:
        for i, q in enumerate(points):
            if math.hypot(p[0] - q[0], p[1] - q[1]) < 1e-6:
                return i
        points.append((float(p[0]), float(p[1])))
        return len(points) - 1

    per_corridor: list[list[int]] = [[] for _ in office.corridors]
    for ci, corridor in enumerate(office.corridors):
        a, b = corridor.centreline_m
        per_corridor[ci] += [node(a), node(b)]
    # the start of a later corridor's centreline lies on an earlier corridor: a junction
    for ci, corridor in enumerate(office.corridors[1:], start=1):
        start = corridor.centreline_m[0]
        for cj in range(ci):
            a, b = (np.asarray(p) for p in office.corridors[cj].centreline_m)
            if _on_segment(np.asarray(start), a, b):
                per_corridor[cj].append(node(start))
    approach: dict[int, int] = {}
    for ri, room in enumerate(office.rooms):
        k = node(room.approach_m)
        approach[ri] = k
        per_corridor[room.corridor].append(k)
    xy = np.array(points)
    rows, cols, weights = [], [], []
    for ci, members in enumerate(per_corridor):
        a, b = (np.asarray(p) for p in office.corridors[ci].centreline_m)
        direction = (b - a) / max(np.linalg.norm(b - a), 1e-9)
        order = sorted(set(members), key=lambda k: float((xy[k] - a) @ direction))
        for u, v in itertools.pairwise(order):
            rows += [u, v]
            cols += [v, u]
            weights += [float(np.linalg.norm(xy[u] - xy[v])) + 1e-6] * 2
    graph = csr_matrix((weights, (rows, cols)), shape=(len(xy), len(xy)))
    return xy, graph, approach


def _on_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray, tol: float = 0.05) -> bool:
    ab = b - a
    t = float(np.clip((p - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(a + t * ab - p)) < tol


def _waypoints(office: Office, rng: np.random.Generator, revisit_count: int, min_points: int,
               from_far_end: bool) -> np.ndarray:
    """The route as a polyline (M, 2): every room once, then revisits, then back to the start."""
    xy, graph, approach = _corridor_graph(office)
    dist, pred = shortest_path(graph, directed=False, return_predecessors=True)
    # the first corridor's centreline start, or the far end of the last corridor
    start = 0 if not from_far_end else 2 * len(office.corridors) - 1
    order = sorted(range(len(office.rooms)), key=lambda r: (dist[start, approach[r]], r))

    path: list[np.ndarray] = [xy[start]]
    current = start

    def walk_to(target: int) -> None:
        nonlocal current
        hops = []
        k = target
        while k != current and k >= 0:
            hops.append(k)
            k = pred[current, k]
        path.extend(xy[h] for h in reversed(hops))
        current = target

    def visit(r: int) -> None:
        room = office.rooms[r]
        walk_to(approach[r])
        door = np.asarray(room.door_m)
        tour = [np.asarray(p) for p in room.tour_m]
        path.append(door)
        path.extend(tour)
        path.extend(reversed(tour[:-1]))
        path.append(door)
        path.append(xy[approach[r]])

    for r in order:
        visit(r)
    # revisits on the way back, in reverse order of the first pass
    chosen = rng.choice(len(order), size=min(revisit_count, len(order)), replace=False) if revisit_count else []
    for r in sorted((order[int(i)] for i in chosen), key=lambda r: -dist[start, approach[r]]):
        visit(r)
    walk_to(start)
    # longer sequences: keep touring rooms at random until the route is long enough
    while len(path) < min_points:
        visit(int(rng.integers(len(office.rooms))))
        if rng.random() < 0.3:
            walk_to(start)
    cleaned = [path[0]]
    for p in path[1:]:
        if np.linalg.norm(p - cleaned[-1]) > 1e-6:
            cleaned.append(p)
    return np.array(cleaned)


def _sample_polyline(points: np.ndarray, start_heading: float, motion: Motion, rng: np.random.Generator,
                     max_frames: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Turn on the spot to face each leg, drive it straight; sample at the frame rate."""
    # build a timeline of (duration, x0, y0, th0, x1, y1, th1) pieces
    pieces = []
    heading = start_heading
    for a, b in itertools.pairwise(points):
        target = math.atan2(b[1] - a[1], b[0] - a[0])
        turn = float(wrap_angle(target - heading))
        if abs(turn) > 1e-6:
            rate = motion.turn_rate_rad_s * (1.0 + motion.jitter * float(rng.uniform(-1, 1)))
            pieces.append((abs(turn) / rate, a[0], a[1], heading, a[0], a[1], heading + turn))
        heading = heading + turn
        speed = motion.speed_m_s * (1.0 + motion.jitter * float(rng.uniform(-1, 1)))
        pieces.append((float(np.linalg.norm(b - a)) / speed, a[0], a[1], heading, b[0], b[1], heading))
    table = np.array(pieces, float)  # (P, 7)
    ends = np.cumsum(table[:, 0])
    total = float(ends[-1])
    n = math.floor(total * motion.rate_hz) + 1
    if max_frames is not None:
        n = min(n, max_frames)
    t = np.arange(n) / motion.rate_hz
    k = np.minimum(np.searchsorted(ends, t, side="right"), len(table) - 1)
    begin = ends[k] - table[k, 0]
    s = np.clip((t - begin) / np.maximum(table[k, 0], 1e-9), 0.0, 1.0)
    x = table[k, 1] + s * (table[k, 4] - table[k, 1])
    y = table[k, 2] + s * (table[k, 5] - table[k, 2])
    th = table[k, 3] + s * (table[k, 6] - table[k, 3])
    return t, np.column_stack([x, y, wrap_angle(th)])


def generate_route(office: Office, *, seed: int, variant: int = 0, motion: Motion = Motion(),
                   revisit_count: int = 3, frames: int = 0, start_time_s: float = 1_200_000_000.0) -> Trajectory:
    """A route through ``office`` in the floor-plan frame.

    Args:
        office: the generated office.
        seed: route randomness (which rooms are revisited, speed jitter).
        variant: another route through the same office; odd variants start at the far end.
        motion: speeds and frame rate.
        revisit_count: rooms revisited after the first pass.
        frames: 0 for the whole route; otherwise exactly this many frames (the route is cut, or
            extended with more room visits).
        start_time_s: timestamp of the first frame.
    """
    if frames < 0:
        raise ShapeError(f"frames must be >= 0, got {frames}")
    rng = np.random.default_rng(stable_hash("route", seed, variant))
    # a generous number of polyline points per frame wanted: about one leg per 6 frames
    min_points = int(frames / 6) if frames else 0
    while True:
        points = _waypoints(office, rng, revisit_count, min_points, from_far_end=variant % 2 == 1)
        first = points[1] - points[0]
        heading = math.atan2(first[1], first[0])
        t, poses = _sample_polyline(points, heading, motion, rng, frames or None)
        if not frames or len(t) >= frames:
            break
        min_points = int(min_points * 1.5) + 10
        rng = np.random.default_rng(stable_hash("route", seed, variant, min_points))
    return Trajectory(start_time_s + t, poses)


def trajectory_to_map(start_pose_map: np.ndarray) -> tuple[float, float, float]:
    """``traj_to_map`` (theta_rad, tx_m, ty_m) of a trajectory frame whose origin is ``start_pose_map``."""
    x, y, theta = (float(v) for v in start_pose_map)
    return (theta, x, y)


def to_trajectory_frame(pose_map: np.ndarray, traj_to_map: tuple[float, float, float]) -> np.ndarray:
    """Floor-plan poses (N, 3) → trajectory frame, the inverse of ``traj_to_map``."""
    theta, tx, ty = traj_to_map
    origin = np.array([tx, ty, theta])
    return relative(np.broadcast_to(origin, pose_map.shape), pose_map)


def visits(rooms: list[str | None]) -> np.ndarray:
    """(N,) int64 visit number: consecutive frames in the same room share one (−1 where no room)."""
    out = np.full(len(rooms), -1, np.int64)
    visit = -1
    previous: str | None = None
    for i, room in enumerate(rooms):
        if room is not None and room != previous:
            visit += 1
        if room is not None:
            out[i] = visit
        previous = room
    return out


def revisits_csr(xy_map: np.ndarray, rooms: list[str | None], *, radius_m: float = 1.5, min_path_m: float = 3.0,
                 start: int = 0, stop: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Loop-closure truth for frames ``start``…``stop``: earlier frames in the same room within ``radius_m``.

    An earlier frame counts when the robot has travelled at least ``min_path_m`` along its path
    since, so that the frames of one continuous pass (or of a turn on the spot) are not revisits of
    each other. Returns the compressed rows: ``offsets`` (K + 1,) and sorted ``values`` (M,) int64,
    frame ``start + k`` owning ``values[offsets[k]:offsets[k + 1]]`` (no Python lists: memory stays
    proportional to the answer).
    """
    xy_map = np.asarray(xy_map, float)
    if xy_map.ndim != 2 or xy_map.shape[1] != 2 or len(xy_map) != len(rooms):
        raise ShapeError(f"xy_map must be ({len(rooms)}, 2), got {xy_map.shape}")
    stop = len(rooms) if stop is None else stop
    path = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy_map, axis=0), axis=1))])
    codes = {name: k for k, name in enumerate(sorted({r for r in rooms if r is not None}))}
    room_code = np.array([-1 if r is None else codes[r] for r in rooms], np.int64)
    pairs = cKDTree(xy_map[start:stop]).sparse_distance_matrix(cKDTree(xy_map), radius_m, output_type="ndarray")
    i = pairs["i"].astype(np.int64) + start
    j = pairs["j"].astype(np.int64)
    keep = (j < i) & (room_code[i] >= 0) & (room_code[j] == room_code[i]) & (path[i] - path[j] >= min_path_m)
    i, j = i[keep], j[keep]
    order = np.lexsort((j, i))
    i, j = i[order], j[order]
    offsets = np.searchsorted(i, np.arange(start, stop + 1)).astype(np.int64)
    return offsets, j


def revisits(xy_map: np.ndarray, rooms: list[str | None], *, radius_m: float = 1.5, min_path_m: float = 3.0,
             start: int = 0, stop: int | None = None) -> list[np.ndarray]:
    """:func:`revisits_csr` as one sorted int64 array per frame."""
    offsets, values = revisits_csr(xy_map, rooms, radius_m=radius_m, min_path_m=min_path_m, start=start,
                                   stop=stop)
    return [values[a:b] for a, b in itertools.pairwise(offsets)]
