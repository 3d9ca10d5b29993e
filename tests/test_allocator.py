"""The allocator policy every vtslam command applies."""

from __future__ import annotations

import platform

import pytest

import vtslam_cli.cli.main as cli
from vtslam_cli.allocator import retain_freed_memory


def test_applies_on_glibc_and_declines_elsewhere() -> None:
    assert retain_freed_memory() is (platform.system() == "Linux" and platform.libc_ver()[0] == "glibc")


def test_every_command_applies_it(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[int] = []
    monkeypatch.setattr(cli, "retain_freed_memory", lambda: calls.append(1) or True)
    assert cli.main(["--help"]) == 0
    assert calls == [1]
