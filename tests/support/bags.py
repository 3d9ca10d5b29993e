"""Small bags written with rosbags' own writers (ROS 1, ROS 2 sqlite3, ROS 2 MCAP), for the bag readers' tests."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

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

STORAGES = [(BagStorage.ROS1, "rec.bag"), (BagStorage.SQLITE3, "rec_sqlite"), (BagStorage.MCAP, "rec_mcap")]
Write = Callable[[str, str, int, Any], None]


def jpeg(value: int) -> bytes:
    """A small JPEG whose colours depend on ``value``."""
    image = np.full((24, 32, 3), value, np.uint8)
    image[4:10, 5:20] = (255 - value, value // 2, 30)
    return cv2.imencode(".jpg", image)[1].tobytes()


def write_simple(path: Path, storage: BagStorage, *, images: int = 20, image_rate_hz: float = 10.0,
                  odom_rate_hz: float = 30.0, t0: float = 100.0, odom_offset_s: float = 0.0,
                  extra: Callable[[Write, Any], None] | None = None, image_topics: tuple[str, ...] = ("/cam",),
                  odom_topics: tuple[str, ...] = ("/odom",), skip_images: range = range(0),
                  skip_odom: range = range(0), payload: Callable[[int], bytes] | None = None) -> Path:
    """A bag of ``images`` JPEG frames and odometry moving along x at 0.5 m/s, turning at 0.1 rad/s."""
    ts = bag_typestore(storage)
    ros1 = storage is BagStorage.ROS1
    duration = images / image_rate_hz
    with bag_writer(path, storage) as write:
        events: list[tuple[float, str, int]] = []
        events += [(t0 + i / image_rate_hz, "image", i) for i in range(images) if i not in skip_images]
        events += [(t0 + odom_offset_s + k / odom_rate_hz, "odom", k)
                   for k in range(int(duration * odom_rate_hz) + 2) if k not in skip_odom]
        for t, kind, k in sorted(events):
            if kind == "image":
                for topic in image_topics:
                    write(topic, "sensor_msgs/msg/CompressedImage", round(t * 1e9),
                          compressed_image_message(ts, t, (payload or jpeg)(10 * k % 250), seq=k, ros1=ros1))
            else:
                s = t - t0 - odom_offset_s
                for topic in odom_topics:
                    write(topic, ODOMETRY_TYPE, round(t * 1e9),
                          odometry_message(ts, t, np.array([0.5 * s, 0.0, 0.1 * s]), seq=k, ros1=ros1,
                                           covariance=np.eye(6).ravel() * 0.01))
        if extra is not None:
            extra(write, ts)
    return path
