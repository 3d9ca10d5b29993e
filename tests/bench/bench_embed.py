"""``vtslam embed`` speed and memory, with the shipped default encoder (efficientnet-lite0-spp).

* Throughput: the embed stage end to end (JPEG decoding in worker threads, preprocessing, forward,
  chunk checkpoints, the streamed NPZ) on 128 synthetic 640×480 COLD frames, against the bare forward
  pass of the same encoder on the same batches preloaded in memory. Target ≥ 0.8.
* Allocator: ``vtslam embed`` on the same 128 frames in two fresh processes, one with glibc's default
  thresholds and one with :func:`vtslam_cli.allocator.retain_freed_memory` (which every ``vtslam``
  command applies). The bare forward pass alone barely shows the difference: it is the stage's
  interleaving of decoding and forward passes that makes glibc give memory back and fault it in again.
  Target ≥ 1.2× (it was 2.5× when it was introduced).
* Memory: peak RSS of ``vtslam embed`` on 1,000 and on 10,000 frames, each in its own subprocess
  (tiny 40×30 frames and a 32 px short side keep it quick: what grows with N is the pipeline, not the
  network). Target: grows less than 100 MB (the 10,000 descriptors alone are 107 MB).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from tests.support.datasets import cold_name
from tests.support.embed_data import textured_image
from vtslam_cli.allocator import retain_freed_memory
from vtslam_cli.core.appearance.embed import EmbedConfig
from vtslam_cli.io.images import read_image_bgr
from vtslam_cli.models.encoders import load_encoder
from vtslam_cli.stages import embed as embed_stage
from vtslam_cli.stages import frames as frames_stage

THROUGHPUT_FRAMES = 128
RSS_FRAMES = (1_000, 10_000)
TARGET_RATIO = 0.8
TARGET_GROWTH_MB = 100.0
TARGET_ALLOCATOR_SPEEDUP = 1.2

# ``vtslam embed --json`` on a run folder (argv[2]) in a fresh process: argv[1] "default" keeps glibc's
# allocator thresholds (the command's call of retain_freed_memory is replaced), "retain" runs it as shipped.
_STAGE_SNIPPET = """
import json, resource, sys
import vtslam_cli.cli.main as cli
if sys.argv[1] == "default":
    cli.retain_freed_memory = lambda: False
code = cli.main(["embed", sys.argv[2], "--overwrite", "--json"])
usage = resource.getrusage(resource.RUSAGE_SELF)
print(code, usage.ru_stime)
"""

# VmHWM (peak RSS of this process image), not getrusage: ru_maxrss also counts the parent's RSS at fork.
_RSS_SNIPPET = """
import sys
from vtslam_cli.cli.main import main
code = main(["embed", sys.argv[1], "--set", "embed.short_side_px=32", "--set", "embed.batch_size=32", "--json"])
try:
    peak_kb = next(line.split()[1] for line in open("/proc/self/status") if line.startswith("VmHWM:"))
except OSError:
    import resource
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(code, peak_kb)
"""


def _cold_folder(root: Path, n: int, size_hw: tuple[int, int], *, distinct: int) -> Path:
    """A COLD folder of ``n`` frames cycling through ``distinct`` textured JPEGs of ``size_hw``."""
    cam = root / "std_cam"
    cam.mkdir(parents=True)
    encoded = [cv2.imencode(".jpeg", textured_image(k, size_hw))[1].tobytes() for k in range(distinct)]
    for i in range(n):
        (cam / cold_name(1000.0 + 0.1 * i, 0.01 * i, 0.0, 0.0)).write_bytes(encoded[i % distinct])
    return root


def _throughput(report, tmp: Path) -> None:
    seq = _cold_folder(tmp / "seq", THROUGHPUT_FRAMES, (480, 640), distinct=16)
    run_dir = tmp / "run"
    frames_stage.run(seq, run_dir)
    conf = EmbedConfig()
    encoder = load_encoder(conf.encoder, short_side_px=conf.short_side_px)
    paths = sorted(str(p) for p in (seq / "std_cam").iterdir())
    batches = [np.stack([encoder.preprocess(read_image_bgr(p)) for p in paths[i : i + conf.batch_size]])
               for i in range(0, len(paths), conf.batch_size)]
    encoder.forward(batches[0])  # warm up both measurements alike
    start = time.perf_counter()
    for batch in batches:
        encoder.forward(batch)
    bare_fps = len(paths) / (time.perf_counter() - start)
    start = time.perf_counter()
    embed_stage.run(conf, run_dir, encoder=encoder, overwrite=True)
    stage_fps = len(paths) / (time.perf_counter() - start)
    ratio = stage_fps / bare_fps
    report("embed end to end / bare forward", f"{ratio:.2f} ({stage_fps:.1f} vs {bare_fps:.1f} frames/s, "
           f"{THROUGHPUT_FRAMES} frames 640×480, {conf.encoder} {conf.short_side_px} px, batch {conf.batch_size}, "
           f"{conf.workers} decode threads)", f"≥ {TARGET_RATIO}", ratio >= TARGET_RATIO)


def _stage_fps(run_dir: Path, policy: str) -> tuple[float, float]:
    """Frames per second and system CPU seconds of ``vtslam embed`` under ``policy``, in a fresh process."""
    done = subprocess.run([sys.executable, "-c", _STAGE_SNIPPET, policy, str(run_dir)], capture_output=True,
                          text=True, check=False, timeout=1800)
    lines = done.stdout.strip().splitlines()
    if done.returncode != 0 or not lines or lines[-1].split()[0] != "0":
        raise RuntimeError(f"vtslam embed failed ({policy}): {done.stderr.strip()[-300:]}")
    result = json.loads("\n".join(lines[:-1]))
    return float(result["frames_per_s"]), float(lines[-1].split()[1])


def _allocator(report, run_dir: Path) -> None:
    if not retain_freed_memory():
        report("embed, freed memory retained / glibc defaults", "not applicable (the C library is not glibc)")
        return
    default_fps, default_sys = _stage_fps(run_dir, "default")
    retained_fps, retained_sys = _stage_fps(run_dir, "retain")
    speedup = retained_fps / default_fps
    report("embed, freed memory retained / glibc defaults",
           f"{speedup:.2f}× ({retained_fps:.1f} vs {default_fps:.1f} frames/s; system CPU {retained_sys:.1f} vs "
           f"{default_sys:.1f} s; {THROUGHPUT_FRAMES} frames 640×480)",
           f"≥ {TARGET_ALLOCATOR_SPEEDUP}×", speedup >= TARGET_ALLOCATOR_SPEEDUP)


def _peak_rss_mb(tmp: Path, n: int) -> float:
    seq = _cold_folder(tmp / f"seq{n}", n, (30, 40), distinct=50)
    run_dir = tmp / f"run{n}"
    frames_stage.run(seq, run_dir)
    done = subprocess.run([sys.executable, "-c", _RSS_SNIPPET, str(run_dir)], capture_output=True, text=True,
                          check=False, timeout=1800)
    code, rss_kb = done.stdout.strip().splitlines()[-1].split()
    if code != "0":
        raise RuntimeError(f"vtslam embed failed on {n} frames: {done.stderr.strip()[-300:]}")
    return int(rss_kb) / 1024.0


def run(report) -> None:
    with tempfile.TemporaryDirectory(prefix="vtslam-bench-embed-") as name:
        tmp = Path(name)
        _throughput(report, tmp)
        _allocator(report, tmp / "run")
        small, large = (_peak_rss_mb(tmp, n) for n in RSS_FRAMES)
        growth = large - small
        report("embed peak RSS 1,000 → 10,000 frames", f"+{growth:.0f} MB ({small:.0f} → {large:.0f} MB)",
               f"< {TARGET_GROWTH_MB:.0f} MB", growth < TARGET_GROWTH_MB)
