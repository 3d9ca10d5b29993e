"""The memory this process may still use, read from the kernel, and the one-line refusal when a stage needs more.

A stage estimates its peak (a pure function of its inputs' sizes and its configuration, in
:mod:`vtslam_cli.core.memory`) and calls :func:`check_memory` before any work or write, so a run that
cannot fit says so at once instead of driving the machine into swap. This is the one place that reads
how much memory is free (tests replace :func:`available_memory_bytes` to force a refusal).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable
from pathlib import Path

from vtslam_cli.errors import InputError

__all__ = ["available_memory_bytes", "check_memory", "files_bytes"]

GB = 1024**3


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def available_memory_bytes() -> int | None:
    """Bytes this process may still take: ``MemAvailable``, or less under a cgroup limit (None: unknown)."""
    available = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                available = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        available = None
    limit = _read_int(Path("/sys/fs/cgroup/memory.max"))
    used = _read_int(Path("/sys/fs/cgroup/memory.current"))
    if limit is not None and used is not None:
        room = max(0, limit - used)
        available = room if available is None else min(available, room)
    return available


def files_bytes(folders: Iterable[Path], pattern: str) -> int:
    """Bytes on disk of the files matching ``pattern`` in ``folders`` (what an estimate scales a table by)."""
    total = 0
    for folder in folders:
        for path in Path(folder).glob(pattern):
            with contextlib.suppress(OSError):
                total += path.stat().st_size
    return total


def check_memory(needed_bytes: int, what: str, hint: str) -> None:
    """Refuse in one line when ``needed_bytes`` exceed what the machine has free (unknown: no check).

    ``what`` names the stage and what sizes it (``vtslam embed (batches of 16, 256x341 px)``), ``hint``
    the keys that lower the need.
    """
    available = available_memory_bytes()
    if available is not None and needed_bytes > available:
        raise InputError(f"{what} needs about {needed_bytes / GB:.1f} GB of memory and this machine has "
                         f"{available / GB:.1f} GB free; {hint}")
