"""Ground truth of a fused folder (``vtslam align``): what the recordings it fuses visited.

A fused map is scored against every room its recordings visited, not only against the rooms its nodes
still hold: a room that fusion lost must show as a miss (``vtslam evaluate query``), not as absent.
"""

from __future__ import annotations

from pathlib import Path

from vtslam_cli.core.mapping.graph import PoseFrame
from vtslam_cli.errors import ArtefactError
from vtslam_cli.io.frames_table import read_frames
from vtslam_cli.io.graph_store import read_graph_manifest

__all__ = ["visited_categories"]


def visited_categories(graph_dir: Path) -> tuple[str, ...]:
    """Room categories any recording of a fused map visited (its combined frames table); () for a single
    recording's map or a fused folder without per-frame artefacts."""
    try:
        manifest = read_graph_manifest(Path(graph_dir))
        if manifest.extra.get("pose_frame") != PoseFrame.ALIGNED.value:
            return ()
        frames, _ = read_frames(Path(graph_dir))
    except (ArtefactError, FileNotFoundError):
        return ()
    return tuple(sorted({c for c in frames.category if c}))
