"""Query speed: a warm query on a 500-node map (< 50 ms) and a cold ``vtslam query`` process (< 2 s, #26)."""

from __future__ import annotations

import dataclasses
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tests.support.semantic_maps import write_world
from vtslam_cli.core.semantics.config import LabelConfig, QueryConfig
from vtslam_cli.io.config import load_config, section
from vtslam_cli.stages import label as label_stage
from vtslam_cli.stages.query import QueryEngine, load_semantic_map

ROOMS = ("1PO", "KT", "TL", "2PO", "CNR", "PA", "ST")


def run(report) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        rooms = ROOMS * 36  # 252 rooms + 252 corridor nodes = 504 nodes
        world = write_world(Path(tmp) / "run", rooms=rooms, keyframes=3)
        conf = dataclasses.replace(section(load_config(), "label", LabelConfig), detector="groundtruth")
        start = time.perf_counter()
        result = label_stage.run(conf, world)
        report("label 500-node map (groundtruth)", f"{time.perf_counter() - start:.2f} s, {result.nodes} nodes")
        engine = QueryEngine(load_semantic_map(world), section(load_config(), "query", QueryConfig))
        texts = ["go to the kitchen", "llévame al baño", "take me to the meeting room", "ve a la oficina"]
        engine.answer(texts[0])
        times = []
        for i in range(40):
            t0 = time.perf_counter()
            engine.answer(texts[i % len(texts)])
            times.append(time.perf_counter() - t0)
        times.sort()
        median_ms = 1000 * times[len(times) // 2]
        report("warm query, 500-node map (median of 40)", f"{median_ms:.1f} ms", "< 50 ms", median_ms < 50)
        env = dict(os.environ, OMP_NUM_THREADS="1")
        cold, cpu = [], []
        for _ in range(3):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            out = subprocess.run([sys.executable, "-c", "from vtslam_cli.cli.main import entry; entry()", "query",
                                  str(world), "go to the kitchen", "--json"],
                                 capture_output=True, text=True, env=env, check=False)
            cold.append(time.perf_counter() - t0)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
            if out.returncode != 0:
                report("cold vtslam query", f"failed: {out.stderr.strip()[:80]}", "< 2 s", False)
                return
        best = min(cold)
        report("cold vtslam query process (best of 3)", f"{best:.2f} s wall, {min(cpu):.2f} s CPU", "< 2 s",
               best < 2.0)
