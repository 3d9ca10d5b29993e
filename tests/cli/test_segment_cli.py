"""``vtslam segment``, ``evaluate segments``, ``plot lambda2``, ``plot segments`` end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.support.helpers import count_process_pools, run_cli
from tests.support.segment_data import make_segment_run
from vtslam_cli.core.mapping.lambda2 import _PARALLEL_FROM
from vtslam_cli.io.segments_table import read_segments

SETTINGS = ["--set", "segment.window=12", "--set", "segment.delta=0.03", "--set", "segment.valley_rule=fixed",
            "--set", "segment.similarity=gaussian", "--set", "segment.boundary=ncut"]


def test_segment_twice_then_evaluate_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = make_segment_run(tmp_path, seed=3)
    first = run_cli(capsys, ["segment", run, *SETTINGS, "--json"])
    assert first.code == 0, first.err
    payload = json.loads(first.out)
    assert payload["skipped"] is False and payload["frames"] == 240 and payload["segments"] >= 2
    second = run_cli(capsys, ["segment", run, *SETTINGS, "--json"])
    assert json.loads(second.out)["skipped"] is True
    table = run_cli(capsys, ["segment", run, *SETTINGS])
    assert table.code == 0 and "up to date" in table.out

    scores = run_cli(capsys, ["evaluate", "segments", run, "--json", "-k", "5"])
    assert scores.code == 0, scores.err
    s = json.loads(scores.out)
    assert s["boundary_f1"] > 0.6 and s["purity"] > 0.8 and s["tolerance_frames"] == 5
    pretty = run_cli(capsys, ["evaluate", "segments", run])
    assert pretty.code == 0 and "boundary F1" in pretty.out

    lam = run_cli(capsys, ["plot", "lambda2", run])
    assert lam.code == 0 and (run / "lambda2.png").read_bytes()[:4] == b"\x89PNG"
    seg = run_cli(capsys, ["plot", "segments", run, "-o", tmp_path / "s.png"])
    assert seg.code == 0, seg.err
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("case", ["missing_run", "no_descriptors", "bad_key", "bad_value"])
def test_bad_input_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str) -> None:
    run = tmp_path / "absent"
    extra: list[str] = []
    if case != "missing_run":
        run = make_segment_run(tmp_path)
    if case == "no_descriptors":
        (run / "descriptors.npz").unlink()
    if case == "bad_key":
        extra = ["--set", "segment.nope=1"]
    if case == "bad_value":
        extra = ["--set", "segment.similarity=cubic"]
    result = run_cli(capsys, ["segment", run, *extra])
    assert result.code == 2
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("vtslam: error:"), result.err
    assert not (run / "segments.parquet").exists() and not (run / "segment_frames.parquet").exists()


def test_evaluate_before_segment_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = make_segment_run(tmp_path)
    result = run_cli(capsys, ["evaluate", "segments", run])
    assert result.code == 2 and "segments.parquet" in result.err


def test_segment_with_forked_workers_matches_one_worker(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """A sequence long enough to share its chunks with a forked worker, through the CLI and its progress bar."""
    pools = count_process_pools(monkeypatch)
    runs = [make_segment_run(tmp_path / name, n_frames=_PARALLEL_FROM + 300, seed=4) for name in ("two", "one")]
    for run, workers in zip(runs, (2, 1), strict=True):
        result = run_cli(capsys, ["segment", run, *SETTINGS, "--set", f"segment.workers={workers}"])
        assert result.code == 0, result.err
    assert pools == [1]  # only the two-worker run forked
    (two, _), (one, _) = (read_segments(run) for run in runs)
    assert len(two) >= 2
    assert np.array_equal(two.start, one.start) and np.array_equal(two.representative, one.representative)
