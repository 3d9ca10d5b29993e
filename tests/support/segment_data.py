"""Descriptor walks through rooms and run folders made of them, for the segmentation tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tests.support.datasets import cold_name
from vtslam_cli.io.artefacts import read_manifest
from vtslam_cli.io.descriptors import write_descriptors
from vtslam_cli.io.schemas import DESCRIPTORS, FRAMES
from vtslam_cli.stages import frames as frames_stage

ROOM_NAMES = ["CR-A", "KT-A", "1PO-A", "2PO-A", "TL-A"]


def rooms_sequence(seed: int, n_frames: int = 400, dim: int = 24, rooms: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Descriptors of a walk through rooms: a random-walk drift around each room's centre, plus noise."""
    rng = np.random.default_rng(seed)
    centres = rng.standard_normal((rooms, dim))
    out = np.empty((n_frames, dim))
    room = np.empty(n_frames, dtype=np.int64)
    t = 0
    while t < n_frames:
        r = int(rng.integers(rooms))
        length = min(int(rng.integers(30, 90)), n_frames - t)
        drift = np.cumsum(rng.standard_normal((length, dim)), axis=0) * 0.03
        out[t:t + length] = centres[r] + drift + 0.25 * rng.standard_normal((length, dim))
        room[t:t + length] = r
        t += length
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return out.astype(np.float32), room


def make_segment_run(root: Path, n_frames: int = 240, seed: int = 0) -> Path:
    """A run folder: frames.parquet of a COLD places.lst (rooms from the synthetic walk) + descriptors.npz."""
    desc, room = rooms_sequence(seed, n_frames, rooms=len(ROOM_NAMES))
    seq = root / "seq"
    (seq / "localization").mkdir(parents=True)
    lines = [f"{cold_name(100.0 + 0.5 * i, 0.1 * i, float(room[i]), 0.0)} {ROOM_NAMES[room[i]]}"
             for i in range(n_frames)]
    (seq / "localization" / "places.lst").write_text("\n".join(lines) + "\n")
    run = root / "run"
    frames_stage.run(seq, run)
    frames_sha = read_manifest(FRAMES.path(run)).sha256
    write_descriptors(DESCRIPTORS.path(run), [desc], count=n_frames, dim=desc.shape[1],
                      frame=np.arange(n_frames), stage="embed", config={"encoder": "synthetic"},
                      inputs={FRAMES.name: frames_sha}, extra={"encoder": "synthetic"})
    return run
