"""The raw-bytes readers of CompressedImage and Odometry agree with rosbags' deserialiser."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.support.bags import STORAGES, write_simple
from vtslam_cli.io.bag_messages import compressed_image_fields, odometry_fields
from vtslam_cli.io.bags import ODOMETRY_TYPE, BagStorage


@pytest.mark.parametrize(("storage", "name"), STORAGES)
def test_fields_equal_rosbags_deserialised_messages(tmp_path: Path, storage: BagStorage, name: str) -> None:
    from rosbags.highlevel import AnyReader

    bag = write_simple(tmp_path / name, storage, images=6)
    seen = {"image": 0, "odom": 0}
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            if connection.msgtype == ODOMETRY_TYPE:
                fields = odometry_fields(raw, reader.is2)
                assert fields is not None
                p, q = msg.pose.pose.position, msg.pose.pose.orientation
                assert (fields.sec, fields.nanosec) == (msg.header.stamp.sec, msg.header.stamp.nanosec)
                assert (fields.x, fields.y) == (p.x, p.y)
                assert fields.quaternion == (q.x, q.y, q.z, q.w)
                np.testing.assert_array_equal(fields.covariance, msg.pose.covariance)
                seen["odom"] += 1
            else:
                image = compressed_image_fields(raw, reader.is2)
                assert image is not None
                assert image[:2] == (msg.header.stamp.sec, msg.header.stamp.nanosec)
                assert bytes(image[2]) == msg.data.tobytes()
                seen["image"] += 1
    assert seen["image"] == 6 and seen["odom"] > 6


def test_other_encodings_and_truncated_messages_fall_back() -> None:
    big_endian = b"\x00\x00\x00\x00" + bytes(200)
    assert odometry_fields(big_endian, True) is None
    assert compressed_image_fields(big_endian, True) is None
    truncated = b"\x00\x01\x00\x00" + bytes(12) + b"\xff\x00\x00\x00"
    assert odometry_fields(truncated, True) is None
    assert compressed_image_fields(truncated, True) is None
