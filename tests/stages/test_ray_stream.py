"""The Ray executor's embed stream and actor, no cluster: rows in, descriptors out as the local stage makes them."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("ray", reason="ray is not installed (pip install 'vtslam[ray]')")

from vtslam_cli.errors import InputError
from vtslam_cli.models.encoders import load_encoder
from vtslam_cli.stages import embed as embed_stage
from vtslam_cli.stages.ray_executor import ActorPlan, EmbedActor, _Stream, actor_plan

DIM = 3


def _row(job: int, first: int, count: int, *, error: str = "") -> dict[str, object]:
    block = np.arange(first, first + count, dtype=np.float32)[:, None] * np.ones(DIM, np.float32) + 1000 * job
    return {"job": job, "first": first, "dim": DIM, "descriptors": b"" if error else block.tobytes(), "error": error}


def _frames(blocks: list[np.ndarray]) -> list[int]:
    return [int(v) for v in np.concatenate(blocks)[:, 0] % 1000]


def test_a_recording_resumed_inside_a_chunk_gets_that_chunks_tail() -> None:
    stream = _Stream(iter([_row(0, 0, 8), _row(0, 8, 8), _row(1, 0, 4)]))
    assert _frames(list(stream.blocks(0, 5, 11))) == list(range(5, 16))
    assert _frames(list(stream.blocks(1, 0, 4))) == [0, 1, 2, 3]


def test_chunks_a_recording_resumed_past_are_passed_over() -> None:
    stream = _Stream(iter([_row(0, 0, 8), _row(0, 8, 8)]))
    assert _frames(list(stream.blocks(0, 8, 8))) == list(range(8, 16))


def test_a_failed_recordings_rows_are_passed_over_and_a_gap_is_one_line() -> None:
    stream = _Stream(iter([_row(0, 0, 4, error="std_cam/3.png: cannot be read"), _row(1, 0, 4), _row(2, 4, 4)]))
    with pytest.raises(InputError, match="cannot be read"):
        list(stream.blocks(0, 0, 4))
    assert _frames(list(stream.blocks(1, 0, 4))) == [0, 1, 2, 3]
    with pytest.raises(InputError, match="no batch at frame 0"):
        list(stream.blocks(2, 0, 8))


def test_the_actor_encodes_a_chunk_as_the_local_stage_does(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    paths = []
    for i in range(11):
        path = tmp_path / f"{i:03d}.png"
        cv2.imwrite(str(path), rng.integers(0, 255, (24, 32, 3), dtype=np.uint8))
        paths.append(str(path))
    actor = EmbedActor("colour-logchroma", 64, threads=1, decode_workers=2)
    out = actor({"job": np.array([0]), "first": np.array([0]), "paths": np.array([paths], dtype=object),
                 "batch_size": np.array([4])})
    assert out["error"][0] == ""
    got = np.frombuffer(out["descriptors"][0], dtype=np.float32).reshape(len(paths), int(out["dim"][0]))
    local = np.concatenate(list(embed_stage.encode_images(load_encoder("colour-logchroma", short_side_px=64), paths,
                                                          batch_size=4, workers=2)))
    assert np.array_equal(got, local)


def test_a_cluster_without_gpus_runs_one_single_threaded_cpu_encoder_per_cpu() -> None:
    assert actor_plan({"CPU": 4.0}) == ActorPlan(actors=4, cpus=1, gpus=0, device="cpu")
    assert actor_plan({}) == ActorPlan(actors=1, cpus=1, gpus=0, device="cpu")


def test_a_cluster_with_gpus_runs_one_encoder_per_gpu_on_the_gpu_with_cpus_to_decode_for_it() -> None:
    assert actor_plan({"CPU": 32.0, "GPU": 2.0}) == ActorPlan(actors=2, cpus=8, gpus=1, device="cuda")
    assert actor_plan({"CPU": 1.0, "GPU": 1.0}) == ActorPlan(actors=1, cpus=1, gpus=1, device="cuda")
