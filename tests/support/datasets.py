"""Tiny COLD-layout sequence folders written on the fly."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def cold_name(t: float, x: float, y: float, a: float) -> str:
    return f"t{t:.6f}_x{x:g}_y{y:g}_a{a:g}.jpeg"


def make_cold(root: Path, n: int = 6, *, odometry: bool = True) -> Path:
    cam = root / "std_cam"
    cam.mkdir(parents=True)
    image = np.full((12, 16, 3), 128, np.uint8)
    lines = []
    for i in range(n):
        name = cold_name(1000.0 + 0.2 * i, 0.1 * i, -0.05 * i, -1.375319 + 0.01 * i)
        cv2.imwrite(str(cam / name), image)
        lines.append(f"{name} {'CR-A' if i < n // 2 else '1PO-A'}")
    (root / "localization").mkdir()
    (root / "localization" / "places.lst").write_text("\n".join(lines) + "\n")
    if odometry:
        (root / "odom_scans").mkdir()
        rows = [f"{1000.0 + 0.1 * k:.6f} {0.05 * k:.4f} 0.0 0.0" for k in range(2 * n + 2)]
        (root / "odom_scans" / "odom.tdf").write_text("# t x y theta\n" + "\n".join(rows) + "\n")
    return root
