"""Every stage that could need more memory than the machine has refuses in one line before it starts.

The free memory is read in one place (:func:`vtslam_cli.io.resources.available_memory_bytes`); here it
is replaced by a tiny figure, and each stage must exit 2 with one line naming itself, its estimate and
what is free, and leave its output folder exactly as it was. ``train``'s refusal is tested in
tests/stages/test_train.py; that a whole default run fits a small machine, in test_determinism.py.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.support.embed_data import make_vpr_dataset
from tests.support.helpers import run_cli
from tests.support.kill_harness import folder_digest
from vtslam_cli.cli.main import main
from vtslam_cli.core.appearance.embed import EmbedConfig
from vtslam_cli.core.mapping.segment import SegmentConfig
from vtslam_cli.core.memory import (
    build_graph_peak_bytes,
    embed_peak_bytes,
    label_peak_bytes,
    segment_peak_bytes,
    simulate_peak_bytes,
)
from vtslam_cli.errors import InputError
from vtslam_cli.io import resources

FAST = ["--set", "embed.encoder=colour-logchroma", "--set", "segment.window=8", "--set", "label.detector=groundtruth"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Two small rendered offices, each run up to the map (what every stage's refusal starts from)."""
    root = tmp_path_factory.mktemp("precheck")
    folders = []
    for seed in (1, 2):
        assert main(["simulate", "--seed", str(seed), "--frames", "24", "--size", "48x36", "-o",
                     str(root / f"office{seed}")]) == 0
        assert main(["run", str(root / f"office{seed}"), "-o", str(root / f"run{seed}"), "--until", "build-graph",
                     *FAST]) == 0
        folders.append(root / f"run{seed}")
    return folders


@pytest.fixture()
def small_machine(monkeypatch: pytest.MonkeyPatch) -> None:
    """A machine with 1 MB free: every stage's estimate exceeds it."""
    monkeypatch.setattr(resources, "available_memory_bytes", lambda: 1024**2)


def _refused(capsys: pytest.CaptureFixture[str], args: list[str | Path], stage: str, free: str = "0.0") -> None:
    result = run_cli(capsys, args)
    errors = [line for line in result.err.splitlines() if line.startswith("vtslam: error:")]
    assert result.code == 2 and len(errors) == 1, result.err  # (a progress bar may have opened before)
    assert f"vtslam {stage} (" in errors[0], errors
    assert f"GB of memory and this machine has {free} GB free;" in errors[0], errors


@pytest.mark.parametrize(("stage", "args"), [
    ("embed", ["embed", "{run}", "--overwrite", "--set", "embed.encoder=efficientnet-lite0"]),
    ("segment", ["segment", "{run}", "--overwrite", "--set", "segment.window=8"]),
    ("build-graph", ["build-graph", "{run}", "--overwrite", "--set", "segment.window=8"]),
    ("label", ["label", "{run}", "--set", "label.detector=groundtruth"]),
])
def test_a_stage_on_a_run_folder_refuses_and_writes_nothing(
    stage: str, args: list[str], runs: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    small_machine: None,
) -> None:
    run = shutil.copytree(runs[0], tmp_path / "run")
    before = folder_digest(run)
    _refused(capsys, [a.replace("{run}", str(run)) for a in args], stage)
    assert folder_digest(run) == before


def test_align_refuses_and_writes_nothing(runs: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          small_machine: None) -> None:
    _refused(capsys, ["align", *runs, "-o", tmp_path / "fused"], "align")
    assert not (tmp_path / "fused").exists()


def test_simulate_refuses_before_rendering(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                           small_machine: None) -> None:
    _refused(capsys, ["simulate", "--frames", "5", "--size", "16x12", "-o", tmp_path / "sim"], "simulate")
    assert not (tmp_path / "sim").exists() and list(tmp_path.iterdir()) == []


def test_vpr_refuses_before_embedding(tmp_path: Path, capsys: pytest.CaptureFixture[str], small_machine: None) -> None:
    dataset = make_vpr_dataset(tmp_path / "vpr", n=4)
    _refused(capsys, ["evaluate", "vpr", dataset, "--encoder", "colour-logchroma"], "evaluate vpr")


def test_run_refuses_at_the_stage_that_does_not_fit(runs: list[Path], tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str],
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """``vtslam run`` with room for everything but the sentence encoder: the maps are made, label refuses."""
    monkeypatch.setattr(resources, "available_memory_bytes", lambda: label_peak_bytes(False, 0) - 1)
    run = shutil.copytree(runs[0], tmp_path / "run")
    office = runs[0].parent / "office1"
    _refused(capsys, ["run", office, "-o", run, *FAST], "label", free=f"{label_peak_bytes(False, 0) / 1024**3:.1f}")
    assert not (run / "labels.parquet").exists() and not (run / ".vtslam.lock").exists()


def test_estimates_grow_with_what_sizes_them() -> None:
    """More frames, larger batches, more workers, larger images: never less memory."""
    conf = EmbedConfig()
    assert embed_peak_bytes(conf, 300, (256, 341)) < embed_peak_bytes(EmbedConfig(batch_size=256), 300, (256, 341))
    assert embed_peak_bytes(conf, 300, (256, 341)) < embed_peak_bytes(conf, 300, (512, 683))
    seg = SegmentConfig()
    assert segment_peak_bytes(seg, 1000, 1280) < segment_peak_bytes(seg, 100_000, 1280)
    assert build_graph_peak_bytes(1000, 1280, 50) < build_graph_peak_bytes(100_000, 1280, 5000)
    assert simulate_peak_bytes(300, 320, 240, 1) < simulate_peak_bytes(300, 320, 240, 4)


def test_a_huge_batch_is_refused_on_a_24_gb_machine(monkeypatch: pytest.MonkeyPatch) -> None:
    """The refusal the check exists for: a batch of 4096 full-size images does not fit 24 GB."""
    monkeypatch.setattr(resources, "available_memory_bytes", lambda: 24 * 1024**3)
    with pytest.raises(InputError, match="needs about"):
        resources.check_memory(embed_peak_bytes(EmbedConfig(batch_size=4096), 300, (480, 640)), "vtslam embed (x)", "")
