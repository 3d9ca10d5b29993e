"""A mistyped command line is bad input: typer's usage message, exit 2, no traceback (typer 0.29+ raises its own
exceptions even where click is installed beside it)."""

from __future__ import annotations

import pytest

from tests.support.helpers import run_cli


@pytest.mark.parametrize(("args", "message"), [
    (["nosuch"], "No such command 'nosuch'"),
    (["frames", "--nope"], "No such option: --nope"),
    (["frames"], "Missing argument"),
])
def test_a_usage_error_is_exit_2_without_a_traceback(args: list[str], message: str,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, args)
    assert result.code == 2
    assert message in result.err and "Traceback" not in result.err


def test_help_exits_0(capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, ["--help"])
    assert result.code == 0 and "Usage" in result.out
