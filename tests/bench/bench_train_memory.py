"""``vtslam train`` peak memory: the defaults (frozen backbone) and ``--fine-tune``, each as its own process.

The issue: the old default (fine-tuning at batch 128 in one pass) held 20 GB resident on three 300-frame
recordings. A step now accumulates the gradients of ``train.micro_batch_size`` frames at a time, so
memory is bounded by the micro-batch. Measured: the peak resident set (``wait4``'s ``ru_maxrss``) of
``vtslam train`` on three labelled 240x320 sequences of 150 frames (one full 128-frame step per
epoch), one epoch each, efficientnet-lite0 at 224 px. Target: below 4 GB for both.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from tests.support.synthetic_rooms import make_labelled_sequence

TARGET_GB = 4.0
FRAMES_PER_ROOM = 50  # 3 rooms: 150 frames, more than one 128-frame batch
SIZE_HW = (240, 320)


def peak_rss_gb(args: list[str]) -> tuple[float, float, int]:
    """(peak resident GB, wall seconds, exit code) of ``vtslam ARGS`` run as a child process."""
    start = time.perf_counter()
    child = subprocess.Popen([str(Path(sys.executable).with_name("vtslam")), *args], stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE)
    _, status, usage = os.wait4(child.pid, 0)
    child.returncode = os.waitstatus_to_exitcode(status)
    return usage.ru_maxrss / 1024**2, time.perf_counter() - start, child.returncode


def run(report: Callable[..., None]) -> None:
    with tempfile.TemporaryDirectory(prefix="vtslam-train-mem-") as tmp:
        root = Path(tmp)
        seqs = [make_labelled_sequence(root / f"s{i}", seed=i, frames_per_room=FRAMES_PER_ROOM, size_hw=SIZE_HW)
                for i in range(3)]
        common = [str(seqs[0]), "--val", str(seqs[1]), "--test", str(seqs[2]), "--epochs", "1", "--json"]
        for label, extra in (("defaults (frozen backbone)", []), ("--fine-tune", ["--fine-tune"])):
            gb, wall, code = peak_rss_gb(["train", *common, "-o", str(root / label[:6]), *extra])
            report(f"train {label}, peak RSS (3x{3 * FRAMES_PER_ROOM} frames, batch 128, 1 epoch)",
                   f"{gb:.2f} GB in {wall:.0f} s" + ("" if code == 0 else f" (exit code {code})"),
                   f"< {TARGET_GB:.0f} GB", code == 0 and gb < TARGET_GB)
