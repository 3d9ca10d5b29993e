"""Fault injection: ``vtslam run`` killed with SIGKILL at seeded random moments, each followed by a rerun.

Every rerun must exit 0 and leave a run folder equal to an uninterrupted run's: the same artefact
files, byte for byte, and the same manifests but for their ``created`` time; no temporary, lock or
partial state left behind. ``python -m tests.support.kill_harness DATASET WORK --kills 20 --seed 0
[--set key=value …]`` prints one line per kill and exits 1 if any run differs; the tests call
:func:`harness`.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["KillOutcome", "folder_digest", "harness", "vtslam_command", "without_created"]

#: What a finished run folder must not hold.
LEFTOVERS = (".vtslam.lock", ".embed-partial")


def vtslam_command() -> list[str]:
    """The ``vtslam`` console script of this interpreter's environment."""
    script = Path(sys.executable).with_name("vtslam")
    if script.exists():
        return [str(script)]
    return [sys.executable, "-c", "from vtslam_cli.cli.main import entry; entry()"]


def without_created(value: Any) -> Any:
    """``value`` without any ``created`` key, at any depth (a manifest quotes its inputs' manifests)."""
    if isinstance(value, dict):
        return {k: without_created(v) for k, v in value.items() if k != "created"}
    if isinstance(value, list):
        return [without_created(v) for v in value]
    return value


def folder_digest(run_dir: Path) -> dict[str, str]:
    """Name → SHA-256 of every file in ``run_dir``; manifests are hashed without their ``created`` times
    and with the folder's own path written ``RUN`` (the graph's manifests name the folder they read).

    Leftovers (temporaries ``.NAME.tmp-PID``, the lock, ``.embed-partial/``) appear under their own
    names, so that a folder holding one never equals a clean one.
    """
    run_dir = Path(run_dir).resolve()
    digest: dict[str, str] = {}
    for path in sorted(run_dir.rglob("*")):
        if path.is_dir():
            continue
        name = str(path.relative_to(run_dir))
        data = path.read_bytes()
        if name.endswith(".manifest.json"):
            manifest = without_created(json.loads(data.decode("utf-8").replace(str(run_dir), "RUN")))
            data = json.dumps(manifest, sort_keys=True).encode()
        digest[name] = hashlib.sha256(data).hexdigest()
    return digest


@dataclasses.dataclass(frozen=True)
class KillOutcome:
    """One kill: when, what the killed run had written, how the rerun ended, whether the folder matches."""

    index: int
    moment_s: float
    killed_files: int  # files in the folder when it was killed
    killed_running: bool  # False: the run had already finished when the kill came
    rerun_exit_code: int
    identical: bool
    differences: tuple[str, ...]


def _run(command: list[str], log: Path) -> int:
    with open(log, "ab") as out:
        return subprocess.call(command, stdout=out, stderr=subprocess.STDOUT)


def harness(
    dataset: Path,
    work: Path,
    *,
    kills: int = 20,
    seed: int = 0,
    extra_args: Sequence[str] = (),
    report: Callable[[KillOutcome], None] = lambda outcome: None,
) -> tuple[float, list[KillOutcome]]:
    """Run once uninterrupted into ``work/ref``, then ``kills`` times killed and rerun into ``work/kill-K``.

    The kill moments are drawn uniformly over the reference run's wall time (seeded), so they fall in
    start-up, in every stage and in the final writes in proportion to their length.

    Returns:
        (the reference run's wall time in seconds, one outcome per kill).
    """
    work = Path(work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    base = [*vtslam_command(), "run", str(dataset), *extra_args, "-o"]
    ref = work / "ref"
    started = time.perf_counter()
    code = _run([*base, str(ref)], work / "ref.log")
    wall = time.perf_counter() - started
    if code != 0:
        raise RuntimeError(f"the uninterrupted run failed (exit code {code}); see {work / 'ref.log'}")
    expected = folder_digest(ref)
    moments = np.random.default_rng(seed).uniform(0.0, wall, kills)
    outcomes = []
    for index, moment in enumerate(moments):
        folder = work / f"kill-{index:02d}"
        log = work / f"kill-{index:02d}.log"
        with open(log, "wb") as out:
            victim = subprocess.Popen([*base, str(folder)], stdout=out, stderr=subprocess.STDOUT)
            time.sleep(float(moment))
            running = victim.poll() is None
            if running:
                victim.send_signal(signal.SIGKILL)
            victim.wait()
        written = sum(1 for p in folder.rglob("*") if p.is_file()) if folder.exists() else 0
        code = _run([*base, str(folder)], log)
        got = folder_digest(folder) if folder.exists() else {}
        differences = tuple(sorted(name for name in set(got) | set(expected) if got.get(name) != expected.get(name)))
        outcome = KillOutcome(index, float(moment), written, running, code, code == 0 and not differences,
                              differences)
        outcomes.append(outcome)
        report(outcome)
    return wall, outcomes


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.support.kill_harness", description=__doc__)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("work", type=Path, help="folder for the reference run and the killed runs (made fresh)")
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", dest="sets", action="append", default=[], help="passed on to vtslam run")
    args = parser.parse_args(argv)
    extra = [item for value in args.sets for item in ("--set", value)]

    def show(o: KillOutcome) -> None:
        state = "killed" if o.killed_running else "already done"
        verdict = "identical" if o.identical else f"DIFFERS in {', '.join(o.differences) or '-'}"
        print(f"kill {o.index:2d} at {o.moment_s:6.2f} s ({state}, {o.killed_files} files): "
              f"rerun exit {o.rerun_exit_code}, {verdict}", flush=True)

    wall, outcomes = harness(args.dataset, args.work, kills=args.kills, seed=args.seed, extra_args=extra,
                             report=show)
    same = sum(o.identical for o in outcomes)
    print(f"{same}/{len(outcomes)} identical to the uninterrupted run ({wall:.1f} s); "
          f"{sum(o.killed_running for o in outcomes)} kills hit a running process; pid {os.getpid()}")
    return 0 if same == len(outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
