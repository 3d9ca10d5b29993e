"""``vtslam simulate`` speed and memory.

Rendering speed: frames rendered, JPEG-encoded and written per second at 160×120 (target ≥ 100/s)
and 320×240 (target ≥ 30/s) through the stage's frame pipeline on this machine's cores (two
worker processes on the 2-core target machine, their start-up included), with the single-process
rate and its CPU-time rate beside them (the CPU rate is what a loaded machine cannot distort).

Memory: peak resident memory of a process simulating a 20,000-frame sequence (streamed to disk)
against a 300-frame one, each in its own subprocess; flat means the long one needs at most 15 %
more. The 20,000-frame run takes a few minutes.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2

from tests.support.simdata import sim_config
from vtslam_cli.core.simulation.office import generate_office
from vtslam_cli.core.simulation.render import Renderer
from vtslam_cli.core.simulation.scene import scene_from_office
from vtslam_cli.core.simulation.trajectory import generate_route
from vtslam_cli.stages.simulate import render_frames

SPEED_TARGETS = {(160, 120): 100.0, (320, 240): 30.0}
LONG_FRAMES, SHORT_FRAMES = 20_000, 300
RSS_SCRIPT = """
import resource, sys
from pathlib import Path
from tests.support.simdata import sim_config
from vtslam_cli.stages import simulate
frames, out = int(sys.argv[1]), Path(sys.argv[2])
simulate.run(sim_config(f"simulate.frames={frames}", "simulate.width=160", "simulate.height=120"), out)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def _speed(report, width: int, height: int, frames: int) -> None:
    conf = sim_config("simulate.seed=0", "simulate.rooms_max=8", f"simulate.width={width}",
                      f"simulate.height={height}")
    office = generate_office(conf.seed, rooms_min=conf.rooms_min, rooms_max=conf.rooms_max)
    route = generate_route(office, seed=conf.seed, frames=frames)
    renderer = Renderer(scene_from_office(office, style_seed=0), conf.camera, conf.condition)
    with tempfile.TemporaryDirectory() as tmp:
        # single process: render, encode, write
        start, cpu = time.perf_counter(), time.process_time()
        for i, pose in enumerate(route.pose_map):
            frame = renderer.render(pose, i)
            _, data = cv2.imencode(".jpg", frame.image[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90])
            (Path(tmp) / f"{i}.jpeg").write_bytes(data.tobytes())
        single = frames / (time.perf_counter() - start)
        single_cpu = frames / (time.process_time() - cpu)
        # the stage's pipeline on every core (worker start-up included)
        workers = min(2, os.cpu_count() or 1)
        start = time.perf_counter()
        for i, (data, _, _) in enumerate(render_frames(renderer, route.pose_map, 90, workers)):
            (Path(tmp) / f"{i}.jpeg").write_bytes(data)
        parallel = frames / (time.perf_counter() - start)
    target = SPEED_TARGETS[(width, height)]
    report(f"render {width}×{height}, {workers} workers", f"{parallel:.0f} frames/s "
           f"(1 process: {single:.0f}/s wall, {single_cpu:.0f}/s CPU)", f">= {target:.0f}/s", parallel >= target)


def _peak_rss_mb(frames: int, out: Path) -> tuple[float, float]:
    start = time.perf_counter()
    result = subprocess.run([sys.executable, "-c", RSS_SCRIPT, str(frames), str(out)], check=True,
                            capture_output=True, text=True, cwd=Path(__file__).resolve().parents[2])
    return int(result.stdout.strip().splitlines()[-1]) / 1024.0, time.perf_counter() - start


def run(report) -> None:
    _speed(report, 160, 120, 600)
    _speed(report, 320, 240, 300)
    with tempfile.TemporaryDirectory() as tmp:
        short, _ = _peak_rss_mb(SHORT_FRAMES, Path(tmp) / "short")
        long, seconds = _peak_rss_mb(LONG_FRAMES, Path(tmp) / "long")
        written = len(os.listdir(Path(tmp) / "long" / "std_cam"))
        shutil.rmtree(Path(tmp) / "long")
    report("peak RSS, 20,000 vs 300 frames (160×120)",
           f"{long:.0f} MB vs {short:.0f} MB (×{long / short:.2f}; {written} frames in {seconds:.0f} s)",
           "<= ×1.15", long <= 1.15 * short and written == LONG_FRAMES)
