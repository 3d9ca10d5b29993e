"""The few fields vtslam needs of a bag's ``CompressedImage`` and ``nav_msgs/Odometry``, read from the raw bytes.

``rosbags`` deserialises a message into Python objects field by field (about 0.3 ms each here); a bag of
15 Hz images and 50 Hz odometry spends most of its reading time there. Both messages start with fields of
fixed layout (a header, strings, doubles), so their stamp, payload, pose and covariance are a handful of
``struct`` reads: little-endian CDR for ROS 2 (alignment counted from the end of the 4-byte encapsulation
header) and the unaligned ROS 1 serialisation. Anything else (big-endian CDR, a truncated message)
answers None and the caller falls back to ``rosbags``; the tests check both give the same values.
"""

from __future__ import annotations

import dataclasses
import struct

__all__ = ["OdometryFields", "compressed_image_fields", "odometry_fields"]

_U32 = struct.Struct("<I")
_STAMP2 = struct.Struct("<iI")
_STAMP1 = struct.Struct("<II")
_POSE_COV = struct.Struct("<43d")  # position (3), orientation (4), covariance (36)
_CDR_LE = (b"\x00\x01", b"\x00\x03")  # CDR_LE, PL_CDR_LE


@dataclasses.dataclass(frozen=True)
class OdometryFields:
    """What the reader keeps of a ``nav_msgs/Odometry``: stamp, planar pose, quaternion and pose covariance."""

    sec: int
    nanosec: int
    x: float
    y: float
    quaternion: tuple[float, float, float, float]  # x, y, z, w
    covariance: tuple[float, ...]  # 36, row-major (x, y, z, roll, pitch, yaw)


def _string_end(raw: bytes | memoryview, pos: int, base: int | None) -> int:
    """Offset just past the string (uint32 length, then its bytes) at ``pos``, aligned first when CDR."""
    if base is not None:
        pos += -(pos - base) % 4
    (length,) = _U32.unpack_from(raw, pos)
    return pos + 4 + length


def _after_header(raw: bytes | memoryview, ros2: bool) -> tuple[int, int, int, int | None] | None:
    """(sec, nanosec, offset past the header, CDR alignment base) of a message that starts with a Header."""
    if ros2:
        if bytes(raw[:2]) not in _CDR_LE:
            return None
        sec, nanosec = _STAMP2.unpack_from(raw, 4)
        return sec, nanosec, _string_end(raw, 12, 4), 4
    sec, nanosec = _STAMP1.unpack_from(raw, 4)  # after seq
    return sec, nanosec, _string_end(raw, 12, None), None


def compressed_image_fields(raw: bytes | memoryview, ros2: bool) -> tuple[int, int, memoryview] | None:
    """(stamp sec, stamp nanosec, image bytes) of a serialised ``sensor_msgs/CompressedImage``; None: use rosbags."""
    try:
        head = _after_header(raw, ros2)
        if head is None:
            return None
        sec, nanosec, pos, base = head
        pos = _string_end(raw, pos, base)  # format
        if base is not None:
            pos += -(pos - base) % 4
        (length,) = _U32.unpack_from(raw, pos)
    except struct.error:
        return None
    if pos + 4 + length > len(raw):
        return None
    return int(sec), int(nanosec), memoryview(raw)[pos + 4 : pos + 4 + length]


def odometry_fields(raw: bytes | memoryview, ros2: bool) -> OdometryFields | None:
    """Stamp, pose and covariance of a serialised ``nav_msgs/Odometry``; None: use rosbags."""
    try:
        head = _after_header(raw, ros2)
        if head is None:
            return None
        sec, nanosec, pos, base = head
        pos = _string_end(raw, pos, base)  # child_frame_id
        if base is not None:
            pos += -(pos - base) % 8
        values = _POSE_COV.unpack_from(raw, pos)
    except struct.error:
        return None
    return OdometryFields(int(sec), int(nanosec), values[0], values[1], values[3:7], values[7:])
