"""Run every ``tests/bench/bench_*.py`` module's ``run(report)`` and print one table of results.

Each benchmark calls ``report(benchmark, measured, target, ok)`` for each figure it measures; ``ok``
is None when the figure has no target. ``python -m tests.bench NAME`` runs only the modules whose
name contains NAME.

Each module runs in a process of its own, as asv and pyperf run benchmarks: what one leaves behind
must not move another's figures. (It did: after the embed benchmark the process held some 260 MB more
of torch's memory in small pages, a fork then cost 18 ms instead of 5, and the λ2 figure that forks a
worker fell by 7 %.) ``python -m tests.bench --in-process`` runs them all in this process instead.
"""

from __future__ import annotations

import importlib
import json
import pkgutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from rich.console import Console
from rich.table import Table

import tests.bench as bench_package
from vtslam_cli.allocator import retain_freed_memory

Row = tuple[str, str, str, bool | None]


def _run_module(name: str, report: Callable[..., None]) -> None:
    importlib.import_module(f"tests.bench.{name}").run(report)


def _in_child(name: str, out: Path) -> int:
    """``python -m tests.bench --child NAME OUT``: run one module here and write its rows to OUT (JSON)."""
    rows: list[Row] = []
    _run_module(name, _reporter(Console(), rows))
    out.write_text(json.dumps(rows), encoding="utf-8")
    return 0


def _verdict(ok: bool | None) -> str:
    return "" if ok is None else ("[green]ok[/]" if ok else "[red]MISSED[/]")


def _reporter(console: Console, rows: list[Row]) -> Callable[..., None]:
    """The ``report`` a benchmark calls: keeps the row and prints it as it comes."""

    def report(benchmark: str, measured: str, target: str = "", ok: bool | None = None) -> None:
        rows.append((benchmark, measured, target, ok))
        console.print(f"  {benchmark}: {measured}  {target}  {_verdict(ok)}")

    return report


def main(argv: list[str]) -> int:
    retain_freed_memory()  # as the vtslam command does
    if argv[:1] == ["--child"]:
        return _in_child(argv[1], Path(argv[2]))
    in_process = "--in-process" in argv
    args = [a for a in argv if a != "--in-process"]
    wanted = args[0] if args else ""
    console = Console()
    rows: list[Row] = []
    report = _reporter(console, rows)
    names = sorted(m.name for m in pkgutil.iter_modules(bench_package.__path__) if m.name.startswith("bench_"))
    for name in names:
        if wanted not in name:
            continue
        console.rule(name)
        start = time.perf_counter()
        if in_process:
            _run_module(name, report)
        else:
            with tempfile.TemporaryDirectory(prefix="vtslam-bench-") as tmp:
                out = Path(tmp) / "rows.json"
                code = subprocess.call([sys.executable, "-m", "tests.bench", "--child", name, str(out)])
                if code != 0 or not out.exists():
                    rows.append((name, f"the benchmark process failed (exit code {code})", "", False))
                else:
                    rows.extend(tuple(row) for row in json.loads(out.read_text(encoding="utf-8")))
        console.print(f"  ({time.perf_counter() - start:.1f} s)")
    table = Table(title="vtslam benchmarks (this machine)")
    for column in ("benchmark", "measured", "target", ""):
        table.add_column(column)
    for benchmark, measured, target, ok in rows:
        table.add_row(benchmark, measured, target, _verdict(ok))
    console.print(table)
    return 1 if any(ok is False for *_, ok in rows) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
