"""Helpers for tests: run the CLI in-process and capture what a person would see; count process pools."""

from __future__ import annotations

import concurrent.futures
import dataclasses
from collections.abc import Sequence

import pytest

from vtslam_cli.cli.main import main


@dataclasses.dataclass
class CliResult:
    code: int
    out: str
    err: str


def run_cli(capsys: pytest.CaptureFixture[str], args: Sequence[str]) -> CliResult:
    """Run ``vtslam ARGS`` in this process; returns its exit code, stdout and stderr."""
    capsys.readouterr()
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return CliResult(code, captured.out, captured.err)


def count_process_pools(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """From now on in this test, every ``concurrent.futures.ProcessPoolExecutor`` started appends its worker
    count to the returned list."""
    pools: list[int] = []

    class CountedPool(concurrent.futures.ProcessPoolExecutor):
        def __init__(self, workers: int, **kwargs: object) -> None:
            pools.append(workers)
            super().__init__(workers, **kwargs)

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", CountedPool)
    return pools
