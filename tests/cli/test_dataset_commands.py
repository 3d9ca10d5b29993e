"""build-graph, segment and label given a dataset: the steps before them run first, as `run --until` would."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.support.helpers import run_cli
from vtslam_cli.io.bags import BagStorage, bag_from_sequence

FAST = ["--set", "embed.encoder=colour-logchroma"]


def test_build_graph_on_a_dataset_runs_what_it_needs(sim_office: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    result = run_cli(capsys, ["build-graph", sim_office, "-o", run, *FAST, "--json"])
    assert result.code == 0, result.err
    payload = json.loads(result.out)
    assert payload["nodes"] > 3 and payload["skipped"] is False
    for name in ("frames.parquet", "descriptors.npz", "segments.parquet", "nodes.parquet"):
        assert (run / name).is_file(), name
    again = run_cli(capsys, ["run", sim_office, "-o", run, "--until", "build-graph", *FAST, "--json"])
    assert all(step["skipped"] for step in json.loads(again.out)["steps"])
    labelled = run_cli(capsys, ["label", sim_office, "-o", run, "--detector", "groundtruth", *FAST, "--json"])
    assert labelled.code == 0, labelled.err
    assert json.loads(labelled.out)["labelled_nodes"] > 0


def test_segment_on_a_bag(sim_office: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = bag_from_sequence(sim_office, tmp_path / "bag", BagStorage.MCAP)
    result = run_cli(capsys, ["segment", bag, "-o", tmp_path / "run", *FAST, "--json",
                              "--image-topic", "/camera/image_raw/compressed"])
    assert result.code == 0, result.err
    assert json.loads(result.out)["segments"] > 1


@pytest.mark.parametrize("command", ["build-graph", "segment", "label"])
def test_a_dataset_without_out_says_what_to_do(sim_office: Path, command: str,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, [command, sim_office])
    assert result.code == 2
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and "is a dataset, not a run folder: add -o RUN" in lines[0], result.err
