"""Whole-pipeline determinism: every artefact of ``vtslam run`` (frames, embed, segment, build-graph, label)
is byte for byte the same across two runs, embed batch sizes and decoding threads, and segment worker
counts; a batch's recordings are the same run serially and in two local processes.

Files are compared byte for byte; manifests too, less their ``created`` time, the folder's own path,
and the settings the embed and segment manifests record of how they ran (``batch_size``, ``workers``).
The reference run is made on a machine said to have 3 GB free: the defaults must not be refused there.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from tests.support.helpers import run_cli
from tests.support.kill_harness import without_created
from tests.support.segment_data import rooms_sequence
from vtslam_cli.cli.main import main
from vtslam_cli.core.mapping import lambda2 as l2
from vtslam_cli.io import resources

#: The defaults (the CNN encoder included) but a smaller image, a window for 40 frames, the ground-truth detector.
SETS = ["--set", "label.detector=groundtruth", "--set", "segment.window=8", "--set", "embed.short_side_px=64"]
#: What the embed and segment manifests record of how they ran (batch, threads, processes): not the result.
HOW_IT_RAN = {"batch_size", "workers"}


def digest(folder: Path, root: Path) -> dict[str, str]:
    """Relative path → SHA-256 of every file under ``folder``; manifests without times, ``root`` and HOW_IT_RAN."""
    out = {}
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        data = path.read_bytes()
        if path.name.endswith(".manifest.json"):
            manifest = without_created(json.loads(data.decode("utf-8").replace(str(root), "ROOT")))
            for part in ("config", "extra"):
                manifest[part] = {k: v for k, v in manifest[part].items() if k not in HOW_IT_RAN}
            data = json.dumps(manifest, sort_keys=True).encode()
        out[str(path.relative_to(folder))] = hashlib.sha256(data).hexdigest()
    return out


def _run(out: Path, office: Path, *extra: str) -> dict[str, str]:
    assert main(["run", str(office), "-o", str(out), *SETS, *extra]) == 0
    return digest(out, out)


@pytest.fixture(scope="module")
def office(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("determinism")
    assert main(["simulate", "--frames", "40", "--size", "48x36", "-o", str(root / "office")]) == 0
    return root / "office"


@pytest.fixture(scope="module")
def reference(office: Path) -> dict[str, str]:
    """The run every other one is compared with, on a machine with 3 GB free (not refused)."""
    patch = pytest.MonkeyPatch()
    patch.setattr(resources, "available_memory_bytes", lambda: 3 * 1024**3)
    try:
        found = _run(office.parent / "reference", office)
    finally:
        patch.undo()
    assert {"descriptors.npz", "segments.parquet", "nodes.parquet", "edges.parquet", "labels.parquet",
            "label_embeddings.npz"} <= set(found)
    return found


def test_a_second_run_writes_the_same_bytes(office: Path, reference: dict[str, str], tmp_path: Path) -> None:
    assert _run(tmp_path / "again", office) == reference


def test_embed_batch_size_decoding_threads_and_segment_workers_change_no_byte(
    office: Path, reference: dict[str, str], tmp_path: Path
) -> None:
    found = _run(tmp_path / "other-sizes", office, "--set", "embed.batch_size=3", "--set", "embed.workers=0",
                 "--set", "segment.workers=1")
    assert found == reference


def test_lambda2_is_the_same_bytes_for_any_worker_count() -> None:
    """Above ``_PARALLEL_FROM`` windows the chunks run in forked workers: the chunks are cut the same for
    any count, so every λ2 is bit for bit the same (a run of 40 frames never forks)."""
    desc, _ = rooms_sequence(3, l2._PARALLEL_FROM + 200, dim=16)
    one, _ = l2.window_lambda2(desc, 30, chunk_frames=500, workers=1)
    for workers in (2, 3):
        values, _ = l2.window_lambda2(desc, 30, chunk_frames=500, workers=workers)
        assert values.tobytes() == one.tobytes(), workers


def test_a_batch_in_two_local_processes_writes_what_a_serial_one_does(
    office: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``vtslam batch`` of two recordings, serially and in two processes (the colour encoder: the CNN's
    float sums follow torch's thread count, which differs between the two; see tests/stages/test_batch.py)."""
    second = tmp_path / "office2"
    assert run_cli(capsys, ["simulate", "--seed", "2", "--frames", "30", "--size", "48x36", "-o", second]).code == 0
    spec = tmp_path / "batch.yaml"
    spec.write_text("set: [label.detector=groundtruth, segment.window=8, embed.encoder=colour-logchroma]\n"
                    f"recordings:\n  - {office}\n  - {second}\n", encoding="utf-8")
    found = {}
    for workers in (1, 2):
        out = tmp_path / f"batch{workers}"
        result = run_cli(capsys, ["batch", spec, "-o", out, "--workers", str(workers)])
        assert result.code == 0, result.err
        found[workers] = digest(out, out)
    assert found[1] == found[2] and any(name.endswith("labels.parquet") for name in found[1])


def test_the_digest_sees_a_changed_byte(office: Path, reference: dict[str, str]) -> None:
    folder = office.parent / "reference"
    path = folder / "segments.parquet"
    data = path.read_bytes()
    try:
        path.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))
        assert digest(folder, folder) != reference
    finally:
        path.write_bytes(data)
    np.testing.assert_equal(digest(folder, folder), reference)
