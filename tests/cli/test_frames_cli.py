import json
from pathlib import Path

import pytest

from tests.support.datasets import make_cold
from tests.support.helpers import run_cli


def test_frames_json_then_skip(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = make_cold(tmp_path / "seq")
    first = run_cli(capsys, ["frames", seq, "-o", tmp_path / "run", "--json"])
    assert first.code == 0, first.err
    payload = json.loads(first.out)
    assert payload["frames"] == 6 and payload["rooms_visited"] == ["CR-A", "1PO-A"]
    assert payload["skipped"] is False
    second = run_cli(capsys, ["frames", seq, "-o", tmp_path / "run", "--json"])
    assert json.loads(second.out)["skipped"] is True
    third = run_cli(capsys, ["frames", seq, "-o", tmp_path / "run", "--json", "--overwrite"])
    assert json.loads(third.out)["skipped"] is False


def test_frames_table_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = make_cold(tmp_path / "seq")
    result = run_cli(capsys, ["frames", seq, "-o", tmp_path / "run"])
    assert result.code == 0 and "CR-A" in result.out


@pytest.mark.parametrize("case", ["missing", "empty", "malformed", "file"])
def test_bad_input_one_line_exit_2_nothing_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    seq = tmp_path / "seq"
    if case == "empty":
        (seq / "std_cam").mkdir(parents=True)
    elif case == "malformed":
        make_cold(seq)
        (seq / "std_cam" / "IMG_0001.jpeg").write_bytes(b"x")
    elif case == "file":
        seq.write_text("not a folder")
    run = tmp_path / "run"
    result = run_cli(capsys, ["frames", seq, "-o", run])
    assert result.code == 2
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("vtslam: error:"), result.err
    assert "Traceback" not in result.err
    assert not run.exists() or list(run.iterdir()) == []


def test_truncated_frames_table_is_refused_by_rerun(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = make_cold(tmp_path / "seq")
    run = tmp_path / "run"
    assert run_cli(capsys, ["frames", seq, "-o", run]).code == 0
    table = run / "frames.parquet"
    table.write_bytes(table.read_bytes()[:100])
    result = run_cli(capsys, ["frames", seq, "-o", run, "--json"])
    assert result.code == 0 and json.loads(result.out)["skipped"] is False


def test_debug_shows_traceback(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, ["--debug", "frames", str(tmp_path / "absent"), "-o", str(tmp_path / "run")])
    assert result.code == 2 and "Traceback" in result.err and "InputError" in result.err


def test_help_lists_commands(capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, ["--help"])
    assert result.code == 0 and "frames" in result.out


def test_typer_exit_code_is_returned(capsys: pytest.CaptureFixture[str]) -> None:
    import typer

    from vtslam_cli.cli.app import app

    @app.command("test-exit-code", hidden=True)
    def _exit_three() -> None:
        raise typer.Exit(3)

    try:
        assert run_cli(capsys, ["test-exit-code"]).code == 3
    finally:
        app.registered_commands[:] = [c for c in app.registered_commands if c.name != "test-exit-code"]
