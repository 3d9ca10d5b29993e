import json
import shutil
from pathlib import Path

import pytest

from tests.support.helpers import run_cli
from vtslam_cli.cli.run_cmd import STEPS
from vtslam_cli.stages.pipeline import Step

GT_LABELS = ["--set", "label.detector=groundtruth"]


def test_steps_listed_in_help_are_the_pipeline_steps() -> None:
    assert tuple(step.value for step in Step) == STEPS


def test_run_twice_second_skips_every_step(
    sim_office: Path, sim_office_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    shutil.copytree(sim_office_run, run)  # embedding is the slow step: reuse the fixture's descriptors
    first = run_cli(capsys, ["run", sim_office, "-o", run, "--json", *GT_LABELS])
    assert first.code == 0, first.err
    steps = json.loads(first.out)["steps"]
    assert [s["step"] for s in steps] == list(STEPS)
    assert [s["skipped"] for s in steps] == [True, True, False, False, False]
    for name in ("segments.parquet", "nodes.parquet", "edges.parquet", "labels.parquet"):
        assert (run / name).is_file()
    second = run_cli(capsys, ["run", sim_office, "-o", run, "--json", *GT_LABELS])
    assert all(s["skipped"] for s in json.loads(second.out)["steps"])
    before = (run / "segments.parquet").read_bytes()
    changed = run_cli(capsys, ["run", sim_office, "-o", run, "--json", *GT_LABELS, "--set", "segment.window=20"])
    skipped = [s["skipped"] for s in json.loads(changed.out)["steps"]]
    assert skipped[:3] == [True, True, False]
    # later steps rerun exactly when what they read changed (artefacts are keyed by content)
    segments_changed = (run / "segments.parquet").read_bytes() != before
    assert skipped[3:] == ([False, False] if segments_changed else [True, True])


def test_until_stops_early_and_bad_values_exit_2(
    sim_office: Path, sim_office_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    shutil.copytree(sim_office_run, run)
    result = run_cli(capsys, ["run", sim_office, "-o", run, "--until", "segment", "--json"])
    assert [s["step"] for s in json.loads(result.out)["steps"]] == ["frames", "embed", "segment"]
    assert not (run / "nodes.parquet").exists()
    bad = run_cli(capsys, ["run", sim_office, "-o", run, "--until", "everything"])
    assert bad.code == 2 and "--until" in bad.err
    bad_key = run_cli(capsys, ["run", sim_office, "-o", run, "--set", "graph.nope=1"])
    assert bad_key.code == 2 and "graph.nope" in bad_key.err
