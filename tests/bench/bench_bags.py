"""Reading a ROS 2 MCAP bag into frames: memory flat in the bag's length, speed beside a COLD folder.

A synthetic recording of 640×480 JPEG frames at 15 Hz with 50 Hz wheel odometry is written twice, in a
temporary folder: as a ROS 2 MCAP bag (``CompressedImage`` + ``nav_msgs/Odometry``) and as the COLD
folder holding the same JPEG bytes and odometry. The frames are smooth random colour fields with a
little noise (about 55 KB, the size of a real camera's JPEGs at this resolution); 120 distinct frames
are cycled, which changes nothing for a reader.

Memory: peak resident memory of a process running the ``frames`` stage on a 1-minute and a 10-minute
bag (each in its own subprocess); target growth < 100 MB.

Speed (10 minutes, 9,000 frames), alternating the two sources, best of three each:
- the ``frames`` stage alone: the bag's is its whole reading (every message, images written into
  ``RUN/images``), a COLD folder's only lists file names (it reads no image byte);
- the ``frames`` stage followed by decoding every frame's image (``read_image_bgr``), i.e. the
  frames in memory as the pipeline consumes them: the target ≥ 0.9× is judged on this figure (best of
  three; the mean and worst of the three run-by-run ratios are printed beside it).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from vtslam_cli.io.bags import (
    ODOMETRY_TYPE,
    BagStorage,
    bag_typestore,
    bag_writer,
    compressed_image_message,
    odometry_message,
)

RATE_HZ, ODOM_HZ = 15.0, 50.0
WIDTH, HEIGHT = 640, 480
DISTINCT = 120
RSS_GROWTH_TARGET_MB = 100.0
SPEED_TARGET = 0.9
RSS_SCRIPT = """
import resource, sys
from pathlib import Path
from vtslam_cli.stages import frames
frames.run(Path(sys.argv[1]), Path(sys.argv[2]))
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def _payloads() -> list[bytes]:
    rng = np.random.default_rng(0)
    out = []
    for k in range(DISTINCT):
        coarse = rng.integers(0, 255, (HEIGHT // 16, WIDTH // 16, 3), dtype=np.uint8)
        image = cv2.resize(coarse, (WIDTH, HEIGHT), interpolation=cv2.INTER_CUBIC)
        image = cv2.add(image, rng.integers(0, 4, (HEIGHT, WIDTH, 3), dtype=np.uint8))
        cv2.putText(image, str(k), (40, 200), cv2.FONT_HERSHEY_SIMPLEX, 4, (255, 255, 255), 8)
        out.append(cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 85])[1].tobytes())
    return out


def _pose(t: float) -> tuple[float, float, float]:
    return 2.0 * np.sin(0.05 * t), 0.3 * t % 7.0, float((0.2 * t + np.pi) % (2 * np.pi) - np.pi)


def _write_recording(root: Path, minutes: float, payloads: list[bytes]) -> tuple[Path, Path]:
    """The bag folder and the COLD folder of ``minutes`` of recording."""
    frames = int(minutes * 60 * RATE_HZ)
    t_image = 1000.0 + np.arange(frames) / RATE_HZ
    t_odom = 1000.0 + np.arange(int(minutes * 60 * ODOM_HZ) + 2) / ODOM_HZ
    bag, cold = root / f"bag_{minutes:g}min", root / f"cold_{minutes:g}min"
    ts = bag_typestore(BagStorage.MCAP)
    (cold / "std_cam").mkdir(parents=True)
    (cold / "odom_scans").mkdir()
    with bag_writer(bag, BagStorage.MCAP) as write, open(cold / "odom_scans" / "odom.tdf", "w") as tdf:
        j = 0
        for i, t in enumerate(t_image):
            while j < len(t_odom) and t_odom[j] <= t:
                pose = _pose(t_odom[j])
                write("/odom", ODOMETRY_TYPE, round(t_odom[j] * 1e9),
                      odometry_message(ts, float(t_odom[j]), np.array(pose), seq=j))
                tdf.write(f"{t_odom[j]:.6f} {pose[0]:.6f} {pose[1]:.6f} {pose[2]:.6f}\n")
                j += 1
            payload = payloads[i % len(payloads)]
            write("/camera/image_raw/compressed", "sensor_msgs/msg/CompressedImage", round(t * 1e9),
                  compressed_image_message(ts, float(t), payload, seq=i))
            x, y, a = _pose(t)
            (cold / "std_cam" / f"t{t:.6f}_x{x:.6f}_y{y:.6f}_a{a:.6f}.jpeg").write_bytes(payload)
        for k in range(j, len(t_odom)):
            pose = _pose(t_odom[k])
            write("/odom", ODOMETRY_TYPE, round(t_odom[k] * 1e9),
                  odometry_message(ts, float(t_odom[k]), np.array(pose), seq=k))
            tdf.write(f"{t_odom[k]:.6f} {pose[0]:.6f} {pose[1]:.6f} {pose[2]:.6f}\n")
    return bag, cold


def _peak_rss_mb(dataset: Path, run: Path) -> float:
    out = subprocess.run([sys.executable, "-c", RSS_SCRIPT, str(dataset), str(run)], check=True,
                         capture_output=True, text=True)
    return int(out.stdout.strip().splitlines()[-1]) / 1024


def _read(dataset: Path, run: Path, *, decode: bool) -> tuple[float, int]:
    from vtslam_cli.io.frames_table import read_frames
    from vtslam_cli.io.images import read_image_bgr
    from vtslam_cli.stages import frames as frames_stage

    shutil.rmtree(run, ignore_errors=True)
    start = time.perf_counter()
    frames_stage.run(dataset, run)
    count = 0
    if decode:
        table, _ = read_frames(run)
        for path in table.image_path:
            count += read_image_bgr(str(path)).shape[0] > 0
    return time.perf_counter() - start, count


def run(report) -> None:
    with tempfile.TemporaryDirectory(prefix="vtslam-bench-bags-") as tmp:
        root = Path(tmp)
        payloads = _payloads()
        mean_kb = np.mean([len(p) for p in payloads]) / 1024
        short_bag, _ = _write_recording(root, 1, payloads)
        long_bag, long_cold = _write_recording(root, 10, payloads)
        size_mb = sum(p.stat().st_size for p in long_bag.iterdir()) / 2**20
        report("bags: the 10-minute bag", f"{int(600 * RATE_HZ)} frames {WIDTH}×{HEIGHT} JPEG ({mean_kb:.0f} KB "
               f"each), {size_mb:.0f} MB MCAP")
        rss_short = _peak_rss_mb(short_bag, root / "rss_short")
        rss_long = _peak_rss_mb(long_bag, root / "rss_long")
        shutil.rmtree(root / "rss_short")
        shutil.rmtree(root / "rss_long")
        growth = rss_long - rss_short
        report("bags: peak RSS of frames, 1 → 10 min bag", f"{rss_short:.0f} → {rss_long:.0f} MB "
               f"(+{growth:.0f} MB)", f"growth < {RSS_GROWTH_TARGET_MB:.0f} MB", growth < RSS_GROWTH_TARGET_MB)
        for decode in (False, True):
            bag_s, cold_s = [], []
            for _ in range(3):
                bag_s.append(_read(long_bag, root / "run_bag", decode=decode)[0])
                cold_s.append(_read(long_cold, root / "run_cold", decode=decode)[0])
            ratio = min(cold_s) / min(bag_s)
            pairs = [c / b for c, b in zip(cold_s, bag_s, strict=True)]  # each bag run beside the COLD run after it
            what = "frames + decode every image" if decode else "frames stage alone"
            frames = 600 * RATE_HZ
            report(f"bags: {what}, bag vs COLD (speed ratio)",
                   f"bag {frames / min(bag_s):.0f} frames/s, COLD {frames / min(cold_s):.0f} frames/s: {ratio:.2f}× "
                   f"(best of 3; run by run mean {np.mean(pairs):.2f}×, worst {min(pairs):.2f}×)",
                   f"≥ {SPEED_TARGET}×" if decode else "", ratio >= SPEED_TARGET if decode else None)
