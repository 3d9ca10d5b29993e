"""``vtslam run`` killed with SIGKILL at seeded random moments, then rerun: the result equals an uninterrupted run.

``make test`` runs a short variant (3 kills, a colour encoder); the issue's acceptance run (20 kills,
the default CNN encoder) is marked slow: ``pytest -m slow tests/reliability/test_kill_harness.py``,
or ``python -m tests.support.kill_harness`` for a report per kill.
"""

from pathlib import Path

import pytest

from tests.support.helpers import run_cli
from tests.support.kill_harness import folder_digest, harness

SETS = ["--set", "label.detector=groundtruth", "--set", "embed.checkpoint_frames=4"]


def _render(capsys: pytest.CaptureFixture[str], out: Path, frames: int) -> Path:
    result = run_cli(capsys, ["simulate", "--frames", str(frames), "--size", "48x36", "-o", out])
    assert result.code == 0, result.err
    return out


def _check(outcomes: list) -> None:
    bad = [o for o in outcomes if not o.identical]
    assert not bad, bad


def test_folder_digest_sees_a_leftover(tmp_path: Path) -> None:
    (tmp_path / "a.parquet").write_bytes(b"x")
    clean = folder_digest(tmp_path)
    (tmp_path / ".a.parquet.tmp-123").write_bytes(b"half")
    assert folder_digest(tmp_path) != clean


def test_killed_runs_rerun_to_the_uninterrupted_result(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    dataset = _render(capsys, tmp_path / "office", 24)
    _, outcomes = harness(dataset, tmp_path / "work", kills=3, seed=1,
                          extra_args=[*SETS, "--set", "embed.encoder=colour-logchroma", "--set", "segment.window=8"])
    _check(outcomes)


@pytest.mark.slow
def test_twenty_kills_with_the_default_encoder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    dataset = _render(capsys, tmp_path / "office", 60)
    _, outcomes = harness(dataset, tmp_path / "work", kills=20, seed=0,
                          extra_args=[*SETS, "--set", "embed.short_side_px=64"])
    _check(outcomes)
