"""Incremental alignment's inputs: an aligned map given to ``vtslam align`` is replaced by the run folders it
was aligned from when they are all still there and unchanged (see :mod:`vtslam_cli.stages.align`)."""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Sequence
from pathlib import Path

from vtslam_cli.core.mapping.graph import PoseFrame
from vtslam_cli.errors import ArtefactError
from vtslam_cli.io.artefacts import Manifest, check_lineage, read_manifest
from vtslam_cli.io.graph_store import read_graph_manifest
from vtslam_cli.io.schemas import (
    DECISIONS,
    DESCRIPTORS,
    EDGES,
    FRAMES,
    NODE_DESCRIPTORS,
    NODES,
    SEGMENTS,
    TRAJECTORY,
)

__all__ = [
    "PER_FRAME",
    "Expansion",
    "Incremental",
    "check_input_lineage",
    "expand_inputs",
    "input_checksums",
    "input_manifests_of",
]

#: the per-frame artefacts an alignment combines when every input has them
PER_FRAME = (FRAMES, SEGMENTS, DECISIONS, TRAJECTORY)


class Incremental(str, enum.Enum):
    """How an aligned map given as input entered the alignment."""

    EXPANDED = "expanded"  # replaced by its (unchanged) sources: the result is the all-at-once one
    FALLBACK = "fallback"  # aligned whole, as one input (a source is missing or changed, or expansion is off)


@dataclasses.dataclass(frozen=True)
class Expansion:
    """One aligned map among the inputs and what was aligned in its place."""

    map_dir: str
    mode: Incremental
    sources: tuple[str, ...]  # the run folders aligned in its place (itself for the fallback)
    reasons: tuple[str, ...]  # why it (or an aligned map among its sources) was not expanded


def input_manifests_of(run_dir: Path) -> tuple[dict[str, Manifest], set[str]]:
    """The manifests of the artefacts ``run_dir`` contributes as an input, and the per-frame artefacts it lacks."""
    manifests = {NODES.name: read_graph_manifest(run_dir)}
    for spec in (EDGES, NODE_DESCRIPTORS):
        manifests[spec.name] = read_manifest(spec.path(run_dir), spec.name, spec.schema_version)
    missing: set[str] = set()
    for spec in (*PER_FRAME, DESCRIPTORS):
        try:
            manifests[spec.name] = read_manifest(spec.path(run_dir), spec.name, spec.schema_version)
        except ArtefactError:
            missing.add(spec.name)
    return manifests, missing


def input_checksums(manifests: dict[str, Manifest], index: int) -> dict[str, str]:
    """The artefact checksums an input contributes as input ``index``."""
    return {f"{name}[{index}]": manifest.sha256 for name, manifest in manifests.items()}


def check_input_lineage(run_dir: Path, manifests: dict[str, Manifest]) -> None:
    """Refuse an input whose graph was built from segments or frames that have since been recomputed: its
    segment ids would no longer name the segments (and representatives) present."""
    try:
        check_lineage({name: manifests[name] for name in (NODES.name, SEGMENTS.name, FRAMES.name) if name in manifests})
    except ArtefactError as exc:
        raise ArtefactError(f"{run_dir}: {exc}") from None


def _is_aligned(manifest: Manifest) -> bool:
    return manifest.extra.get("pose_frame") == PoseFrame.ALIGNED.value and "aligned_from" in manifest.extra


def _sources(map_dir: Path, manifest: Manifest, visiting: tuple[Path, ...]) -> tuple[list[Path], list[str]]:
    """The run folders an aligned map was made from, recursively, when all are unchanged; else [map_dir] and why.

    A source is unchanged when every checksum the map's manifest recorded for it (graph and per-frame
    artefacts) is the current one and it has gained no artefact the alignment would have read.
    """
    sources = [Path(s) for s in manifest.extra["aligned_from"]]
    whole = "aligned whole, as one input"
    for i, source in enumerate(sources):
        recorded = {k: v for k, v in manifest.inputs.items() if k.endswith(f"[{i}]")}
        if not source.is_dir():
            return [map_dir], [f"its source {source} is missing ({whole})"]
        try:
            current = input_checksums(input_manifests_of(source)[0], i)
        except ArtefactError:
            return [map_dir], [f"its source {source} no longer holds a readable graph ({whole})"]
        if current != recorded:
            return [map_dir], [f"its source {source} changed since the map was aligned ({whole})"]
        if source in visiting:
            return [map_dir], [f"its source {source} is one of its own sources ({whole})"]
    out: list[Path] = []
    reasons: list[str] = []
    for source in sources:
        source_manifest = read_graph_manifest(source)
        if _is_aligned(source_manifest):
            inner, why = _sources(source, source_manifest, (*visiting, source))
            out.extend(inner)
            reasons.extend(f"{source}: {w}" for w in why)
        else:
            out.append(source)
    return out, reasons


def expand_inputs(graph_dirs: Sequence[Path], expand: bool = True) -> tuple[list[Path], tuple[Expansion, ...]]:
    """The run folders to align for ``graph_dirs`` (resolved paths), and what replaced each aligned map.

    With ``expand``, an aligned map whose sources are all unchanged is replaced by them (recursively),
    so that the result is the all-at-once alignment; otherwise it stays one input. Aligned maps come
    first (in the order given; an existing map keeps its frame), then the other inputs as given.
    """
    first: list[Path] = []
    rest: list[Path] = []
    expansions: list[Expansion] = []
    for d in graph_dirs:
        manifest = read_graph_manifest(d)
        if not _is_aligned(manifest):
            rest.append(d)
            continue
        if expand:
            sources, reasons = _sources(d, manifest, (d,))
        else:
            sources, reasons = [d], ["expansion turned off: aligned whole, as one input"]
        mode = Incremental.FALLBACK if sources == [d] else Incremental.EXPANDED
        first.extend(sources)
        expansions.append(Expansion(str(d), mode, tuple(str(p) for p in sources), tuple(reasons)))
    return first + rest, tuple(expansions)


def recording_names(sequences: Sequence[str], origins: Sequence[Path]) -> list[str]:
    """Names for the inputs' recordings that tell them apart: each one's sequence, except where two share
    it (or it is empty) — COLD's sequences all live in a folder ``data`` — then the nearest folder above its
    origin (dataset root, else run folder) whose name the recordings do not share."""
    counts = {s: sequences.count(s) for s in sequences}
    out = []
    for sequence, origin in zip(sequences, origins, strict=True):
        if sequence and counts[sequence] == 1:
            out.append(sequence)
            continue
        parts = [p for p in reversed(Path(origin).parts) if p not in (sequence, "/")]
        others = {part for o in origins if Path(o) != Path(origin) for part in Path(o).parts}
        out.append(next((p for p in parts if p not in others), Path(origin).name or sequence))
    return out


def dataset_root(run_dir: Path) -> Path:
    """Where a run folder's recording came from: its frames table's dataset root, else the run folder."""
    try:
        root = read_manifest(FRAMES.path(run_dir), FRAMES.name, FRAMES.schema_version).extra.get("dataset_root")
    except ArtefactError:
        root = None
    return Path(root) if root else Path(run_dir)
