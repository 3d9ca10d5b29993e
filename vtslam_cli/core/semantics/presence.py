"""A node's objects and room fit, from its frames' detections: what ``vtslam label`` keeps per node.

Per-frame detections are aggregated per node (:func:`aggregate_node`), weighted by how large each
object shows (:func:`prominence_weights`), fitted to the building's room types frame by frame
(:func:`frame_room_affinity`) and turned into the presence of every concept of the vocabulary
(:func:`node_presence`); :func:`presence_from_detections` is the whole chain. The method is told in
:mod:`vtslam_cli.core.semantics.semantic`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Mapping, Sequence

import numpy as np

from vtslam_cli.core.semantics.config import LabelConfig, RoomType
from vtslam_cli.core.semantics.semantic import Vocabulary
from vtslam_cli.errors import ShapeError

__all__ = [
    "NodeAreas",
    "NodeDetections",
    "NodeObjects",
    "NodePresence",
    "aggregate_node",
    "frame_room_affinity",
    "node_frames",
    "node_presence",
    "presence_from_detections",
    "prominence_weights",
    "room_affinity",
]


@dataclasses.dataclass(frozen=True)
class NodeObjects:
    """What the detector saw at one node, aggregated over its frames (classes in sentence order).

    The ``keyframes`` in the field names are the frames the detector saw: the node's keyframes or its
    segment frames (:class:`FrameSource`); ``best_keyframe`` indexes that frame list.
    """

    node: int
    objects: tuple[str, ...]
    counts: tuple[int, ...]  # detections of each class over all keyframes
    best_confidence: tuple[float, ...]  # in [0, 1]
    keyframes_seen: tuple[int, ...]  # keyframes in which each class was detected
    num_keyframes: int
    best_keyframe: int  # position (in the node's keyframe list) of the keyframe with most classes; -1 if none

    def weights(self, *, by_frequency: bool = False, object_share: float = 0.0) -> dict[str, float]:
        """Presence of each class in [0, 1]: its best confidence, times the share of frames that saw it.

        ``by_frequency``: times the share itself; else with ``object_share`` > 0: times
        ``min(1, share / object_share)`` (an object seen in that share of the frames is fully present,
        one glimpsed through a doorway in a few frames partly); else the best confidence alone.
        """
        n = max(self.num_keyframes, 1)
        if by_frequency:
            return {o: c * s / n for o, c, s in zip(self.objects, self.best_confidence, self.keyframes_seen,
                                                     strict=True)}
        if object_share > 0:
            return {o: c * min(1.0, s / n / object_share)
                    for o, c, s in zip(self.objects, self.best_confidence, self.keyframes_seen, strict=True)}
        return dict(zip(self.objects, self.best_confidence, strict=True))


def node_frames(keyframes: Sequence[int], segment_ranges: Sequence[tuple[int, int]], stride: int = 1
                ) -> tuple[int, ...]:
    """Frames (increasing, unique) a node's detections are aggregated over.

    Every ``stride``-th frame of each segment ``(start, end)`` (inclusive, first frame included) and
    the node's keyframes. A node's few keyframes are a small, noisy sample of what its place shows;
    its segment frames say how much of the place each object fills, so that an object glimpsed
    through a doorway weighs less than one the room shows throughout.
    """
    if stride < 1:
        raise ShapeError(f"stride must be at least 1, got {stride}")
    frames = {int(f) for f in keyframes}
    for start, end in segment_ranges:
        if end < start or start < 0:
            raise ShapeError(f"segment frame range must be 0 <= start <= end, got ({start}, {end})")
        frames.update(range(int(start), int(end) + 1, int(stride)))
    return tuple(sorted(frames))


def aggregate_node(
    node: int,
    detections: Sequence[Sequence[tuple[str, float]]],
    *,
    min_confidence: float = 0.5,
    min_keyframes: int = 1,
) -> NodeObjects:
    """Aggregate per-keyframe detections ``[(class, confidence), …]`` of one node.

    Detections under ``min_confidence`` are dropped; a class is kept when seen in at least
    ``min_keyframes`` keyframes. Classes are ordered by keyframes seen, best confidence, count (all
    descending), then name, so the sentence does not depend on detection order.
    """
    counts: dict[str, int] = {}
    best: dict[str, float] = {}
    seen: dict[str, int] = {}
    per_keyframe_classes = []
    for frame_dets in detections:
        classes = set()
        for name, conf in frame_dets:
            conf = float(conf)
            if not np.isfinite(conf) or conf < min_confidence:
                continue
            counts[name] = counts.get(name, 0) + 1
            best[name] = max(best.get(name, 0.0), min(conf, 1.0))
            classes.add(name)
        for name in classes:
            seen[name] = seen.get(name, 0) + 1
        per_keyframe_classes.append(classes)
    kept = [name for name in counts if seen[name] >= min_keyframes]
    kept.sort(key=lambda n: (-seen[n], -best[n], -counts[n], n))
    kept_set = set(kept)
    best_keyframe = -1
    if kept:
        sizes = [len(c & kept_set) for c in per_keyframe_classes]
        best_keyframe = int(np.argmax(sizes))
    return NodeObjects(
        node=int(node),
        objects=tuple(kept),
        counts=tuple(counts[n] for n in kept),
        best_confidence=tuple(best[n] for n in kept),
        keyframes_seen=tuple(seen[n] for n in kept),
        num_keyframes=len(detections),
        best_keyframe=best_keyframe,
    )


def room_affinity(weights: Mapping[str, float], rooms: Sequence[RoomType], empty_room: str = "",
                  sharpness: float = 1.0, completeness: float = 0.0) -> np.ndarray:
    """How well (R,) a node fits each room type, in [0, 1]: 1 for its best fit(s) (completeness 0); 0 if unknown.

    The fit of a room type is the weighted Jaccard index between the node's objects (weights in
    [0, 1]) and the room's list, divided by the best fit of that node: a node is fully "present" as
    its best-fitting room type and partly as similar ones, the ratio raised to ``sharpness`` (higher:
    less credit to look-alike rooms). A room with ``requires`` fits only a node that shows one of
    them. With ``completeness`` > 0 the ratio is also multiplied by the Jaccard index itself raised
    to it: what shows a room only partly (a clock alone, shared by corridor and printer area) is less
    that room than what shows most of its objects. A node that fits no room (no object of any room
    seen) fits ``empty_room`` (e.g. a corridor) only.
    """
    affinity = np.zeros(len(rooms), dtype=np.float64)
    total = sum(weights.values())
    for i, room in enumerate(rooms):
        if not room.objects or (room.requires and not any(weights.get(o, 0.0) > 0 for o in room.requires)):
            continue
        inside = sum(weights.get(o, 0.0) for o in room.objects)
        outside = total - inside
        affinity[i] = inside / (len(room.objects) + outside)
    if affinity.max(initial=0.0) > 0:
        return (affinity / affinity.max()) ** sharpness * affinity**completeness
    names = [r.name for r in rooms]
    if empty_room in names:
        affinity[names.index(empty_room)] = 1.0
    return affinity


def frame_room_affinity(detections: Sequence[Sequence[tuple[str, float]]], rooms: Sequence[RoomType],
                        empty_room: str = "", sharpness: float = 1.0, *, completeness: float = 0.0,
                        prior_frames: float = 0.0, min_confidence: float = 0.0,
                        classes: Collection[str] | None = None, evidence_exponent: float = 0.0) -> np.ndarray:
    """How well (R,) a node fits each room type: the mean over its frames of each frame's :func:`room_affinity`.

    ``detections`` are the node's per-frame ``[(class, confidence), …]``; a frame's weights are the
    best confidence of each class (at least ``min_confidence``, in ``classes`` when given). A room's
    ``requires`` applies to the node (one of them seen in any frame), not to each frame: a meeting
    room's frames that miss its table still look like the meeting room. Frames that fit no room
    (nothing of any room seen) do not count. A node is then as much a room type as the
    share of its frames that look like one — the way its ground-truth category is the majority of its
    frames — so a corridor node that glimpses a toilet through a door in a few frames is mostly a
    corridor, while the node-level affinity would call it a toilet. No fitting frame: ``empty_room``.

    ``prior_frames`` > 0 adds that many frames that show nothing to the mean (a pseudo-count): a room
    shown in a handful of frames — a short segment that looks through a doorway — is less that room
    than one shown in dozens, so of two nodes that fit a room type alike, the better-seen one answers.
    The same holds for ``empty_room``: a node that saw nothing in n frames fits it n / (n + prior_frames).

    ``evidence_exponent`` > 0 counts each fitting frame with its strongest weight raised to it, so that a
    frame that shows its objects only faintly (small and far, see :func:`prominence_weights`) is less
    that room than one that shows them close.
    """
    if prior_frames < 0:
        raise ShapeError(f"prior_frames must be at least 0, got {prior_frames}")
    frames: list[dict[str, float]] = []
    for frame in detections:
        weights: dict[str, float] = {}
        for name, conf in frame:
            conf = float(conf)
            if np.isfinite(conf) and conf >= min_confidence and (classes is None or name in classes):
                weights[name] = max(weights.get(name, 0.0), min(conf, 1.0))
        frames.append(weights)
    seen = {name for weights in frames for name, w in weights.items() if w > 0}
    per_frame = tuple(dataclasses.replace(room, requires=(), objects=room.objects if not room.requires
                                          or seen & set(room.requires) else ()) for room in rooms)
    total = np.zeros(len(rooms), dtype=np.float64)
    fitting = 0
    for weights in frames:
        affinity = room_affinity(weights, per_frame, "", sharpness, completeness)
        if affinity.max(initial=0.0) > 0:
            total += affinity * (max(weights.values()) ** evidence_exponent if evidence_exponent else 1.0)
            fitting += 1
    if fitting:
        return total / (fitting + prior_frames)
    empty = room_affinity({}, rooms, empty_room, sharpness)
    return empty * (len(frames) / (len(frames) + prior_frames)) if prior_frames else empty


def node_presence(nodes: Sequence[NodeObjects], vocabulary: Vocabulary, empty_room: str = "",
                  sharpness: float = 1.0, *, by_frequency: bool = False, object_share: float = 0.0,
                  room_presence: np.ndarray | None = None) -> np.ndarray:
    """Presence (K, C) in [0, 1] of each concept at each node: room affinity, then object weight.

    Room columns are ``room_presence`` (K, R) when given (e.g. :func:`frame_room_affinity` of each
    node), else the :func:`room_affinity` of the node's object weights. Object columns are
    :meth:`NodeObjects.weights` (``by_frequency``, ``object_share``); ``by_frequency`` gives the
    *support* used to break ties between nodes that saw the same classes (a room that shows an object
    in every frame beats a corridor that glimpsed it once).
    """
    presence = np.zeros((len(nodes), len(vocabulary.keys)), dtype=np.float32)
    if room_presence is not None:
        room_presence = np.asarray(room_presence, dtype=np.float64)
        if room_presence.shape != (len(nodes), vocabulary.num_rooms):
            raise ShapeError(f"room_presence must be ({len(nodes)}, {vocabulary.num_rooms}), got "
                             f"{room_presence.shape}")
    column = {key: i for i, key in enumerate(vocabulary.keys)}
    for row, node in enumerate(nodes):
        weights = node.weights(by_frequency=by_frequency, object_share=object_share)
        presence[row, : vocabulary.num_rooms] = (room_affinity(weights, vocabulary.rooms, empty_room, sharpness)
                                                 if room_presence is None else room_presence[row])
        for name, weight in weights.items():
            col = column.get(f"object:{name}")
            if col is not None:
                presence[row, col] = weight
    return presence


@dataclasses.dataclass(frozen=True)
class NodePresence:
    """What ``vtslam label`` keeps of K nodes' detections: objects, room fit, presence and support."""

    objects: tuple[NodeObjects, ...]  # (K,)
    room_affinity: np.ndarray  # (K, R) float64 in [0, 1], :func:`frame_room_affinity` of each node
    presence: np.ndarray  # (K, C) float32 :func:`node_presence` with ``object_share``
    support: np.ndarray  # (K, C) float32 :func:`node_presence` ``by_frequency`` (the tie-breaker)


#: Per node, per labelled frame: its detections ``(class, confidence)``.
NodeDetections = Sequence[Sequence[Sequence[tuple[str, float]]]]
#: Per node, per labelled frame, per detection: the share of the image its box covers (NaN: unknown).
NodeAreas = Sequence[Sequence[Sequence[float]]]


# complexity: two passes over the node × frame × detection nesting; its loops are the data's shape
def prominence_weights(detections: NodeDetections, areas: NodeAreas, *, quantile: float = 0.75,  # noqa: C901
                       exponent: float = 0.25, min_confidence: float = 0.0, floor: float = 0.01
                       ) -> list[list[list[tuple[str, float]]]]:
    """Detections re-weighted by how large each shows: ``confidence × min(1, area / reference) ** exponent``.

    The reference of a class is the ``quantile`` of its box areas over the whole map (detections of at
    least ``min_confidence``; others are dropped), so that each class is fully present where the map
    sees it closest — a toilet inside the toilet, not the same toilet through the doorway from the
    stairs three metres back, which a frame count alone cannot tell apart. Sizes are compared within a
    class only (a clock is small wherever it hangs). A weight is at least ``floor`` × confidence; an
    unknown (NaN) area keeps the confidence.
    """
    if len(areas) != len(detections):
        raise ShapeError(f"areas for {len(areas)} nodes but detections for {len(detections)}")
    by_class: dict[str, list[float]] = {}
    for node_dets, node_areas in zip(detections, areas, strict=True):
        if len(node_areas) != len(node_dets):
            raise ShapeError(f"a node has {len(node_dets)} labelled frames but areas for {len(node_areas)}")
        for frame, frame_areas in zip(node_dets, node_areas, strict=True):
            if len(frame_areas) != len(frame):
                raise ShapeError(f"a frame has {len(frame)} detections but {len(frame_areas)} areas")
            for (name, conf), area in zip(frame, frame_areas, strict=True):
                if float(conf) >= min_confidence and np.isfinite(area) and area > 0:
                    by_class.setdefault(name, []).append(float(area))
    reference = {name: float(np.quantile(values, quantile)) for name, values in by_class.items()}
    out: list[list[list[tuple[str, float]]]] = []
    for node_dets, node_areas in zip(detections, areas, strict=True):
        node_out = []
        for frame, frame_areas in zip(node_dets, node_areas, strict=True):
            frame_out = []
            for (name, conf), area in zip(frame, frame_areas, strict=True):
                conf = float(conf)
                if not conf >= min_confidence:
                    continue
                ref = reference.get(name)
                if ref is None or not np.isfinite(area):
                    frame_out.append((name, conf))
                    continue
                ratio = min(1.0, max(float(area) / ref, floor))
                frame_out.append((name, conf * ratio**exponent))
            node_out.append(frame_out)
        out.append(node_out)
    return out


def presence_from_detections(node_ids: Sequence[int], detections: NodeDetections, conf: LabelConfig,
                             vocabulary: Vocabulary, areas: NodeAreas | None = None,
                             corridor: Sequence[bool] | None = None) -> NodePresence:
    """Aggregate each node's per-frame detections and derive the presence of every concept (the label stage).

    The room fit's pseudo-count is ``room_prior_share`` of the map's median labelled frames per node, so
    that it means the same at any frame rate, frame stride or keyframe count. With ``areas`` (each
    detection's box area share) presence and room fit use :func:`prominence_weights`; the objects
    returned (what the labels list) keep the detector's confidences. With ``conf.consistency_presence`` a
    detection at the threshold counts 1 whatever its confidence: an object is as present as consistently the
    place's frames saw it (a desk chair the detector calls at 0.55 in every frame is there). ``corridor``
    marks the nodes the map's shape calls corridors
    (:func:`~vtslam_cli.core.semantics.room_shape.corridor_shaped`): they fit ``conf.corridor_room`` fully,
    whatever objects they show.
    """
    if len(node_ids) != len(detections):
        raise ShapeError(f"{len(node_ids)} node ids but detections for {len(detections)} nodes")
    objects = tuple(aggregate_node(n, d, min_confidence=conf.min_confidence, min_keyframes=conf.min_keyframes)
                    for n, d in zip(node_ids, detections, strict=True))
    weighted, weighted_objects = detections, objects
    if conf.consistency_presence:
        weighted = [[[(name, 1.0 if float(c) >= conf.min_confidence else float("nan")) for name, c in frame]
                     for frame in node] for node in detections]
        weighted_objects = tuple(aggregate_node(n, d, min_confidence=conf.min_confidence,
                                                min_keyframes=conf.min_keyframes)
                                 for n, d in zip(node_ids, weighted, strict=True))
    if areas is not None and conf.prominence_exponent > 0:
        weighted = prominence_weights(weighted, areas, quantile=conf.prominence_quantile,
                                      exponent=conf.prominence_exponent, min_confidence=conf.min_confidence)
        weighted_objects = tuple(aggregate_node(n, d, min_confidence=0.0, min_keyframes=conf.min_keyframes)
                                 for n, d in zip(node_ids, weighted, strict=True))
    affinity = np.zeros((len(objects), len(conf.rooms)), dtype=np.float64)
    prior_frames = conf.room_prior_share * float(np.median([len(d) for d in detections])) if detections else 0.0
    for row, (node, dets) in enumerate(zip(objects, weighted, strict=True)):
        affinity[row] = frame_room_affinity(dets, conf.rooms, conf.empty_room, conf.room_sharpness,
                                            completeness=conf.room_completeness, prior_frames=prior_frames,
                                            min_confidence=conf.min_confidence if weighted is detections else 0.0,
                                            classes=set(node.objects), evidence_exponent=conf.room_evidence_exponent)
    room_names = [r.name for r in conf.rooms]
    if corridor is not None and conf.corridor_room in room_names:
        if len(corridor) != len(objects):
            raise ShapeError(f"corridor flags for {len(corridor)} nodes but detections for {len(objects)}")
        affinity[np.asarray(corridor, dtype=bool), room_names.index(conf.corridor_room)] = 1.0
    presence = node_presence(weighted_objects, vocabulary, conf.empty_room, conf.room_sharpness,
                             object_share=conf.object_share, room_presence=affinity)
    support = node_presence(weighted_objects, vocabulary, conf.empty_room, conf.room_sharpness, by_frequency=True,
                            room_presence=affinity)
    return NodePresence(objects, affinity, presence, support)

