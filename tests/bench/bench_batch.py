"""``vtslam batch`` on 8 short rendered recordings: two local processes against one after another, and the Ray
executor against two local processes (a local Ray cluster of as many CPUs as local workers).

* Local speed-up: the batch with ``LocalExecutor(2)`` (each process one torch thread) against
  ``LocalExecutor(1)`` (one process, torch on every core). Torch already spreads the embed stage over the
  cores, so the gain comes from the single-threaded stages overlapping; the serial run's time per stage
  says how it splits. Target ≥ 1.25×.
* Ray overhead: ``RayExecutor(workers=2)`` on a cluster it starts (its start, ``ray.init``, is reported
  apart: a real cluster is already up) against ``LocalExecutor(2)``. Target: within 15 %.

Each run writes fresh run folders; the renders are made once. Every figure is wall time on this machine,
which other work may load: read them side by side, not alone.
"""

from __future__ import annotations

import collections
import tempfile
import time
from pathlib import Path

from vtslam_cli.core.simulation.simulation import SimulateConfig
from vtslam_cli.io.batch_spec import BatchSpec, RecordingSpec
from vtslam_cli.io.config import load_config, section
from vtslam_cli.stages import batch as batch_stage
from vtslam_cli.stages import simulate
from vtslam_cli.stages.executors import Executor, LocalExecutor

RECORDINGS = 8
FRAMES = 80
SIZE = ("simulate.width=160", "simulate.height=120")
WORKERS = 2
TARGET_SPEEDUP = 1.25
TARGET_RAY_OVERHEAD = 0.15
SETTINGS = ("label.detector=groundtruth",)


def _render(root: Path) -> BatchSpec:
    recordings = []
    for seed in range(RECORDINGS):
        out = root / f"office{seed}"
        conf = section(load_config((), (f"simulate.seed={seed}", f"simulate.frames={FRAMES}", *SIZE)), "simulate",
                       SimulateConfig)
        simulate.run(conf, out)
        recordings.append(RecordingSpec(out.name, out, (), SETTINGS))
    return BatchSpec(root / "batch.yaml", tuple(recordings), ())


def _timed(spec: BatchSpec, out: Path, executor: Executor) -> tuple[float, batch_stage.BatchOutputs]:
    plan = batch_stage.plan(spec, out)
    start = time.perf_counter()
    outputs = batch_stage.run(plan, executor)
    seconds = time.perf_counter() - start
    failed = [f"{r.name}: {r.error}" for r in outputs.recordings if not r.ok]
    if failed:
        raise RuntimeError(f"the batch failed: {failed[0]}")
    return seconds, outputs


def _split(outputs: batch_stage.BatchOutputs) -> str:
    steps: collections.Counter[str] = collections.Counter()
    for result in outputs.recordings:
        steps.update(result.step_seconds)
    total = sum(steps.values())
    return ", ".join(f"{step} {seconds / total:.0%}" for step, seconds in steps.most_common())


def run(report) -> None:
    with tempfile.TemporaryDirectory(prefix="vtslam-bench-batch-") as name:
        tmp = Path(name)
        spec = _render(tmp / "data")
        frames = RECORDINGS * FRAMES
        what = f"{RECORDINGS} recordings × {FRAMES} frames 160×120"
        serial_s, serial = _timed(spec, tmp / "serial", LocalExecutor(1))
        local_s, _ = _timed(spec, tmp / "local", LocalExecutor(WORKERS))
        speedup = serial_s / local_s
        report("batch, 2 local processes / serial", f"{speedup:.2f}× ({local_s:.1f} vs {serial_s:.1f} s, "
               f"{frames / local_s:.1f} vs {frames / serial_s:.1f} frames/s; {what}; serial time by stage: "
               f"{_split(serial)})", f"≥ {TARGET_SPEEDUP}×", speedup >= TARGET_SPEEDUP)
        try:
            import ray

            from vtslam_cli.stages.ray_executor import RayExecutor
        except ImportError:
            report("batch, Ray / 2 local processes", "not measured: ray is not installed (pip install 'vtslam[ray]')")
            return
        start = time.perf_counter()
        executor = RayExecutor(workers=WORKERS)
        executor.connect()
        start_s = time.perf_counter() - start
        try:
            ray_s, _ = _timed(spec, tmp / "ray", executor)
        finally:
            ray.shutdown()
        overhead = ray_s / local_s - 1.0
        report("batch, Ray (2 CPUs) / 2 local processes", f"{overhead:+.0%} ({ray_s:.1f} vs {local_s:.1f} s; "
               f"starting the local cluster took {start_s:.1f} s more; {what})",
               f"within {TARGET_RAY_OVERHEAD:.0%}", overhead <= TARGET_RAY_OVERHEAD)
