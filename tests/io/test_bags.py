"""ROS 1 / ROS 2 bags as datasets: written with rosbags' own writers, read back by io/bags.py."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from tests.support.bags import STORAGES, Write, jpeg, write_simple
from tests.support.helpers import run_cli
from vtslam_cli.errors import InputError
from vtslam_cli.io.bags import (
    ODOMETRY_TYPE,
    TF_TYPE,
    BagStorage,
    BagTopics,
    bag_from_sequence,
    bag_typestore,
    bag_writer,
    decode_raw_image,
    is_bag,
    odometry_message,
    read_bag,
)
from vtslam_cli.io.datasets import dataset_fingerprint, read_dataset
from vtslam_cli.io.frames_table import read_frames
from vtslam_cli.io.images import read_image_bgr
from vtslam_cli.stages import frames as frames_stage


def _expected_odom(stamps: np.ndarray, t0: float = 100.0) -> np.ndarray:
    s = stamps - t0
    return np.column_stack([0.5 * s, np.zeros_like(s), 0.1 * s])


@pytest.mark.parametrize(("storage", "name"), STORAGES)
def test_compressed_images_and_odometry_round_trip(tmp_path: Path, storage: BagStorage, name: str) -> None:
    bag = write_simple(tmp_path / name, storage)
    assert is_bag(bag)
    frames = read_bag(bag, tmp_path / "images")
    assert len(frames) == 20
    np.testing.assert_allclose(frames.timestamp_s, 100.0 + np.arange(20) / 10.0, atol=1e-9)
    np.testing.assert_allclose(frames.pose_odom, _expected_odom(frames.timestamp_s), atol=1e-9)
    assert frames.has_images and not frames.has_gt
    assert Path(frames.image_path[3]).read_bytes() == jpeg(30)
    np.testing.assert_allclose(frames.odom_variance, 0.01)  # the Odometry's covariance diagonal (x, y, yaw)
    assert not list(tmp_path.glob(".images.tmp-*"))


def _raw_image_bag(path: Path, storage: BagStorage, encoding: str, pixels: np.ndarray) -> Path:
    ts = bag_typestore(storage)
    ros1 = storage is BagStorage.ROS1
    height, width = pixels.shape[:2]
    data = np.ascontiguousarray(pixels)
    row = data.reshape(height, -1).view(np.uint8)
    step = row.shape[1] + 4  # padded rows
    padded = np.zeros((height, step), np.uint8)
    padded[:, : row.shape[1]] = row
    with bag_writer(path, storage) as write:
        for k in range(3):
            t = 10.0 + k * 0.1
            header = ts.types["std_msgs/msg/Header"]
            stamp = ts.types["builtin_interfaces/msg/Time"](sec=10, nanosec=k * 100_000_000)
            hdr = header(seq=k, stamp=stamp, frame_id="cam") if ros1 else header(stamp=stamp, frame_id="cam")
            msg = ts.types["sensor_msgs/msg/Image"](header=hdr, height=height, width=width, encoding=encoding,
                                                   is_bigendian=0, step=step, data=padded.ravel())
            write("/cam/image_raw", "sensor_msgs/msg/Image", round(t * 1e9), msg)
        for k in range(5):
            t = 9.9 + k * 0.1
            write("/odom", ODOMETRY_TYPE, round(t * 1e9),
                  odometry_message(ts, t, np.array([k * 0.1, 0.0, 0.0]), seq=k, ros1=ros1))
    return path


@pytest.mark.parametrize("encoding", ["mono8", "mono16", "rgb8", "bgr8", "bgra8"])
def test_raw_image_encodings(tmp_path: Path, encoding: str) -> None:
    rng = np.random.default_rng(3)
    if encoding == "mono16":
        pixels = rng.integers(0, 65535, (6, 8), dtype=np.uint16)
        expected = np.repeat((pixels >> 8).astype(np.uint8)[:, :, None], 3, axis=2)
    elif encoding == "mono8":
        pixels = rng.integers(0, 255, (6, 8), dtype=np.uint8)
        expected = np.repeat(pixels[:, :, None], 3, axis=2)
    elif encoding == "bgra8":
        pixels = rng.integers(0, 255, (6, 8, 4), dtype=np.uint8)
        expected = pixels[:, :, :3]
    else:
        pixels = rng.integers(0, 255, (6, 8, 3), dtype=np.uint8)
        expected = pixels[:, :, ::-1] if encoding == "rgb8" else pixels
    bag = _raw_image_bag(tmp_path / "raw", BagStorage.MCAP, encoding, pixels)
    frames = read_bag(bag, tmp_path / "images")
    assert len(frames) == 3 and frames.image_name[0].endswith(".png")
    decoded = cv2.imread(str(frames.image_path[1]), cv2.IMREAD_COLOR)
    np.testing.assert_array_equal(decoded, expected)


@pytest.mark.parametrize("kind", ["mono8 jpeg", "mono16 png"])
def test_grayscale_compressed_images(tmp_path: Path, kind: str) -> None:
    """A grayscale camera's CompressedImage (a one-channel JPEG, or a 16-bit PNG) keeps its bytes and
    decodes to the grey image in all three channels."""

    def grey(value: int) -> np.ndarray:
        image = np.full((24, 32), value, np.uint16 if kind == "mono16 png" else np.uint8)
        image[4:10, 5:20] = 3 * value
        return image

    def encode(value: int) -> bytes:
        return cv2.imencode(".png" if kind == "mono16 png" else ".jpg", grey(value))[1].tobytes()

    bag = write_simple(tmp_path / "grey", BagStorage.SQLITE3, images=5, payload=lambda v: encode(257 * v
                        if kind == "mono16 png" else v))
    frames = read_bag(bag, tmp_path / "images")
    assert len(frames) == 5 and frames.image_name[0].endswith(".png" if kind == "mono16 png" else ".jpg")
    assert Path(frames.image_path[2]).read_bytes() == encode(257 * 20 if kind == "mono16 png" else 20)
    image = read_image_bgr(frames.image_path[2])
    assert image.shape == (24, 32, 3) and (image[..., 0] == image[..., 2]).all()
    assert abs(int(image[5, 6, 0]) - 60) <= 2 and abs(int(image[20, 25, 0]) - 20) <= 2


def test_unsupported_encoding_is_one_line() -> None:
    class Msg:
        encoding, height, width, step, is_bigendian, data = "yuv422", 2, 2, 4, 0, np.zeros(8, np.uint8)

    with pytest.raises(InputError, match="yuv422"):
        decode_raw_image(Msg())


def test_odometry_from_tf_interpolated_to_image_stamps(tmp_path: Path) -> None:
    def tf_stream(write: Write, ts: Any) -> None:
        t = ts.types
        for k in range(40):
            stamp_s = 100.0 + k * 0.05
            theta = 0.2 * k * 0.05
            ns = round(stamp_s * 1e9)
            transform = t["geometry_msgs/msg/TransformStamped"](
                header=t["std_msgs/msg/Header"](
                    stamp=t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), frame_id="odom"),
                child_frame_id="base_link",
                transform=t["geometry_msgs/msg/Transform"](
                    translation=t["geometry_msgs/msg/Vector3"](x=k * 0.05, y=1.0, z=0.0),
                    rotation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(theta / 2),
                                                              w=math.cos(theta / 2))))
            other = t["geometry_msgs/msg/TransformStamped"](
                header=transform.header, child_frame_id="camera", transform=transform.transform)
            write("/tf", TF_TYPE, ns, t["tf2_msgs/msg/TFMessage"](transforms=[other, transform]))

    bag = write_simple(tmp_path / "tf", BagStorage.MCAP, images=15, odom_topics=(), extra=tf_stream)
    frames = read_bag(bag, tmp_path / "images")
    s = frames.timestamp_s - 100.0
    np.testing.assert_allclose(frames.pose_odom, np.column_stack([s, np.ones_like(s), 0.2 * s]), atol=1e-9)
    assert frames.odom_variance is None  # tf carries no covariance


def test_ambiguous_topics_list_candidates_and_option(tmp_path: Path) -> None:
    bag = write_simple(tmp_path / "two", BagStorage.MCAP, image_topics=("/front", "/rear"),
                        odom_topics=("/odom", "/wheel_odom"))
    with pytest.raises(InputError, match=r"several image topics: /front .*/rear .*--image-topic"):
        read_bag(bag, None)
    with pytest.raises(InputError, match=r"several odometry topics: /odom .*/wheel_odom .*--odom-topic"):
        read_bag(bag, None, topics=BagTopics(image="/rear"))
    frames = read_bag(bag, None, topics=BagTopics(image="/rear", odom="/wheel_odom"))
    assert len(frames) == 20 and not frames.has_images
    with pytest.raises(InputError, match=r"no image topic '/side'; image topics: /front"):
        read_bag(bag, None, topics=BagTopics(image="/side", odom="/odom"))


@pytest.mark.parametrize(("case", "message"), [
    ("no_images", "no image topic"),
    ("no_odometry", "no odometry"),
    ("clocks", "unsynchronised clocks"),
    ("image_gap", "gap in the images"),
    ("odometry_gap", "gap in the odometry"),
    ("not_a_bag", "not a readable bag"),
])
def test_refused_bags_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str,
                                      message: str) -> None:
    path = tmp_path / "bag"
    if case == "no_images":
        write_simple(path, BagStorage.MCAP, image_topics=())
    elif case == "no_odometry":
        write_simple(path, BagStorage.MCAP, odom_topics=())
    elif case == "clocks":
        write_simple(path, BagStorage.MCAP, odom_offset_s=1.7e9)
    elif case == "image_gap":
        write_simple(path, BagStorage.MCAP, images=60, skip_images=range(20, 40))
    elif case == "odometry_gap":
        path = write_simple(tmp_path / "rec.bag", BagStorage.ROS1, images=60, skip_odom=range(60, 120))
    else:
        path = tmp_path / "bag.mcap"
        path.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 64)
    run = tmp_path / "run"
    result = run_cli(capsys, ["frames", path, "-o", run])
    assert result.code == 2
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0], result.err
    assert not run.exists() or list(run.iterdir()) == []


def test_frames_stage_on_a_bag_skips_then_reextracts_missing_images(tmp_path: Path) -> None:
    bag = write_simple(tmp_path / "rec", BagStorage.MCAP)
    run = tmp_path / "run"
    first = frames_stage.run(bag, run)
    assert not first.skipped and len(list((run / "images").iterdir())) == 20
    assert frames_stage.run(bag, run).skipped
    next((run / "images").iterdir()).unlink()
    assert not frames_stage.run(bag, run).skipped
    frames, manifest = read_frames(run)
    assert frames.has_images and all(Path(p).is_file() for p in frames.image_path)
    np.testing.assert_allclose(frames.odom_variance, 0.01)  # kept in the frames table
    assert manifest.config["image_topic"] is None
    fingerprint = dataset_fingerprint(bag)
    write_simple(tmp_path / "rec", BagStorage.MCAP, images=21)
    assert dataset_fingerprint(bag) != fingerprint
    assert not frames_stage.run(bag, run).skipped


def test_topic_options_refused_for_a_folder_dataset(tmp_path: Path) -> None:
    from tests.support.datasets import make_cold

    seq = make_cold(tmp_path / "seq")
    with pytest.raises(InputError, match="not a bag"):
        read_dataset(seq, topics=BagTopics(image="/cam"))


@pytest.mark.parametrize(("storage", "name"), STORAGES)
def test_bag_of_a_sequence_gives_the_folders_frames_table(sim_office: Path, tmp_path: Path, storage: BagStorage,
                                                          name: str) -> None:
    cold = read_dataset(sim_office)
    bag = bag_from_sequence(sim_office, tmp_path / name, storage)
    frames_stage.run(bag, tmp_path / "run")
    got, _ = read_frames(tmp_path / "run")
    np.testing.assert_allclose(got.timestamp_s, cold.timestamp_s, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.pose_odom, cold.pose_odom, rtol=0, atol=1e-9)
    for i in (0, len(cold) // 2, len(cold) - 1):
        assert Path(got.image_path[i]).read_bytes() == Path(cold.image_path[i]).read_bytes()
    if storage is BagStorage.ROS1:  # one file: images and odometry only
        assert not got.has_gt
        return
    np.testing.assert_allclose(got.pose_gt, cold.pose_gt, rtol=0, atol=1e-9)
    assert got.room == cold.room and got.category == cold.category
    np.testing.assert_array_equal(got.in_doorway, cold.in_doorway)
    assert got.visible_objects == cold.visible_objects
