"""ROS 1 and ROS 2 bags (sqlite3 or MCAP) as datasets, read with ``rosbags`` (pure Python, no ROS install).

A bag gives the frames of one camera topic (``sensor_msgs/Image`` or ``CompressedImage``) and the robot's
odometry, from a ``nav_msgs/Odometry`` topic or from ``tf`` (``odom`` → ``base_link``/``base_footprint``),
interpolated to each image's header stamp. Reading streams the bag once: each image is written as it
comes to an images folder (compressed images keep their bytes, raw ones become lossless PNG), so memory
stays flat in the bag's length; only the odometry samples (a few numbers each) are kept.

A ROS 2 bag folder may also hold the simulator's sidecars (``floorplan/``, ``groundtruth/frames.parquet``
keyed by the image names this reader gives), as ``vtslam simulate --format rosbag2`` writes them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import hashlib
import math
import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from vtslam_cli.core.frames import Frames
from vtslam_cli.core.geometry import unwrap_interp, wrap_angle
from vtslam_cli.errors import InputError
from vtslam_cli.io.bag_messages import OdometryFields, compressed_image_fields, odometry_fields
from vtslam_cli.io.datasets import read_groundtruth
from vtslam_cli.io.simulated import GROUNDTRUTH

__all__ = [
    "BAG_FILE_SUFFIXES",
    "IMAGE_TYPES",
    "ODOMETRY_TYPE",
    "TF_TYPE",
    "WRITTEN_IMAGE_TOPIC",
    "WRITTEN_ODOM_TOPIC",
    "BagStorage",
    "BagTopics",
    "bag_checksum",
    "bag_from_sequence",
    "bag_image_names",
    "bag_typestore",
    "bag_writer",
    "compressed_image_message",
    "decode_raw_image",
    "is_bag",
    "odometry_message",
    "read_bag",
    "write_bag",
    "yaw_of_quaternion",
]

#: Files that are bags on their own: ROS 1 ``.bag``, a ROS 2 MCAP or sqlite3 storage file.
BAG_FILE_SUFFIXES = {".bag", ".mcap", ".db3"}
IMAGE_TYPES = {"sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"}
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
TF_TYPE = "tf2_msgs/msg/TFMessage"
#: The topic name that selects tf as the odometry source.
TF_TOPIC = "/tf"
ODOM_FRAMES = ("odom",)
BASE_FRAMES = ("base_link", "base_footprint")
#: A gap in the camera or the odometry longer than max(MIN_GAP_S, GAP_PERIODS × its median period) is refused.
MIN_GAP_S = 1.0
GAP_PERIODS = 10.0
#: Images up to this long before the first or after the last odometry sample take the nearest one.
EDGE_TOLERANCE_S = 0.5
_PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 1]


@dataclasses.dataclass(frozen=True)
class BagTopics:
    """Topics chosen by the user (None: found automatically when unambiguous). ``odom`` may be ``/tf``."""

    image: str | None = None
    odom: str | None = None


def is_bag(path: str | Path) -> bool:
    """True for a bag file (``.bag``, ``.mcap``, ``.db3``) or a ROS 2 bag folder (``metadata.yaml``)."""
    path = Path(path)
    if path.is_file():
        return path.suffix.lower() in BAG_FILE_SUFFIXES
    return path.is_dir() and (path / "metadata.yaml").is_file()


def bag_checksum(path: Path, *, edge_bytes: int = 1 << 20) -> str:
    """A cheap checksum of a bag's storage files: names, sizes and the first and last MiB of each.

    Like the COLD fingerprint (image names and sizes), it notices a different or rewritten recording
    without reading gigabytes; the index and summary at a bag's end change with any message.
    """
    files = [path] if path.is_file() else sorted(
        p for p in path.iterdir() if p.is_file() and (p.suffix.lower() in BAG_FILE_SUFFIXES or p.name ==
                                                       "metadata.yaml"))
    digest = hashlib.sha256()
    for file in files:
        size = file.stat().st_size
        digest.update(f"{file.name}:{size}".encode())
        with open(file, "rb") as handle:
            digest.update(handle.read(edge_bytes))
            if size > edge_bytes:
                handle.seek(max(edge_bytes, size - edge_bytes))
                digest.update(handle.read(edge_bytes))
    return digest.hexdigest()


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Heading (rad) of a rotation quaternion: its rotation about z."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _stamp_ns(sec: int, nsec: int, log_time_ns: int) -> int:
    """A header's stamp (sec, nanosec) in nanoseconds; the bag's receive time when the driver left it zero."""
    return log_time_ns if sec == 0 and nsec == 0 else sec * 1_000_000_000 + nsec


def _header_ns(header: Any, log_time_ns: int) -> int:
    return _stamp_ns(int(header.stamp.sec), int(header.stamp.nanosec), log_time_ns)


def decode_raw_image(msg: Any) -> np.ndarray:
    """(H, W) or (H, W, 3) uint8 image (BGR order) of a ``sensor_msgs/Image``.

    Encodings: mono8/8UC1, mono16/16UC1 (scaled to 8 bits), bgr8/rgb8/8UC3, bgra8/rgba8. Rows may be
    padded (``step``); 16-bit data honours ``is_bigendian``.
    """
    encoding = str(msg.encoding).lower()
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    channels = {"mono8": 1, "8uc1": 1, "mono16": 1, "16uc1": 1, "bgr8": 3, "rgb8": 3, "8uc3": 3,
                "bgra8": 4, "rgba8": 4, "8uc4": 4}.get(encoding)
    if channels is None:
        raise InputError(f"image encoding {msg.encoding!r} is not supported "
                         "(mono8, mono16, bgr8, rgb8, bgra8, rgba8)")
    wide = encoding in ("mono16", "16uc1")
    itemsize = 2 if wide else 1
    data = np.asarray(msg.data, dtype=np.uint8)
    if height <= 0 or width <= 0 or step < width * channels * itemsize or data.size < step * height:
        raise InputError(f"image message of {data.size} bytes does not hold {height}×{width} {msg.encoding} "
                         f"with row step {step}")
    rows = data[: step * height].reshape(height, step)[:, : width * channels * itemsize]
    if wide:
        dtype = np.dtype(">u2" if msg.is_bigendian else "<u2")
        image = (rows.copy().view(dtype).reshape(height, width) >> 8).astype(np.uint8)
    else:
        image = rows.reshape(height, width, channels) if channels > 1 else rows.reshape(height, width)
    if encoding == "rgb8":
        image = image[:, :, ::-1]
    elif encoding == "rgba8":
        image = image[:, :, [2, 1, 0]]
    elif channels == 4:
        image = image[:, :, :3]
    return np.ascontiguousarray(image)


def _compressed_image(reader: Any, connection: Any, raw: bytes, log_time_ns: int) -> tuple[int, bytes, str]:
    """Stamp (ns), bytes and file suffix of a ``CompressedImage``: read from the raw message when it has
    the usual layout (:mod:`vtslam_cli.io.bag_messages`), else through rosbags."""
    fields = compressed_image_fields(raw, reader.is2)
    if fields is not None:
        sec, nsec, view = fields
        ns, data, fmt = _stamp_ns(sec, nsec, log_time_ns), bytes(view), None
    else:
        msg = reader.deserialize(raw, connection.msgtype)
        ns, data, fmt = _header_ns(msg.header, log_time_ns), np.asarray(msg.data, dtype=np.uint8).tobytes(), msg.format
    if data.startswith(b"\xff\xd8"):
        return ns, data, ".jpg"
    if data.startswith(b"\x89PNG"):
        return ns, data, ".png"
    if fmt is None:
        fmt = reader.deserialize(raw, connection.msgtype).format
    raise InputError(f"compressed image format {fmt!r} is neither JPEG nor PNG")


def _describe(connections: list[Any]) -> str:
    return ", ".join(f"{c.topic} ({c.msgtype.rsplit('/', 1)[-1]}, {c.msgcount} msgs)" for c in connections)


def _choose_image(connections: list[Any], wanted: str | None, where: Path) -> Any:
    images = [c for c in connections if c.msgtype in IMAGE_TYPES]
    if wanted is not None:
        chosen = [c for c in images if c.topic == wanted]
        if not chosen:
            listed = _describe(images) or "none"
            raise InputError(f"{where}: no image topic {wanted!r}; image topics: {listed}")
        return chosen[0]
    topics = {c.topic for c in images if c.msgcount}
    if not topics:
        raise InputError(f"{where}: no image topic (sensor_msgs/Image or CompressedImage) in the bag")
    if len(topics) > 1:
        raise InputError(f"{where}: several image topics: {_describe([c for c in images if c.msgcount])}; "
                         "choose one with --image-topic")
    return next(c for c in images if c.msgcount)


def _choose_odometry(connections: list[Any], wanted: str | None, where: Path) -> list[Any]:
    odoms = [c for c in connections if c.msgtype == ODOMETRY_TYPE]
    tfs = [c for c in connections if c.msgtype == TF_TYPE and c.topic == TF_TOPIC]
    if wanted is not None:
        chosen = [c for c in [*odoms, *tfs] if c.topic == wanted]
        if not chosen:
            listed = _describe(odoms + tfs) or "none"
            raise InputError(f"{where}: no odometry topic {wanted!r}; nav_msgs/Odometry and tf topics: {listed}")
        return chosen
    with_data = [c for c in odoms if c.msgcount]
    if len({c.topic for c in with_data}) > 1:
        raise InputError(f"{where}: several odometry topics: {_describe(with_data)}; choose one with --odom-topic")
    if with_data:
        return with_data
    if any(c.msgcount for c in tfs):
        return tfs
    raise InputError(f"{where}: no odometry: neither a nav_msgs/Odometry topic nor tf ({TF_TOPIC}) in the bag")


def _frame(name: str) -> str:
    return str(name).lstrip("/")


@dataclasses.dataclass
class _Odometry:
    """Odometry samples gathered while streaming: stamps (s), poses (x, y, yaw) and planar covariance."""

    stamps: list[float] = dataclasses.field(default_factory=list)
    poses: list[tuple[float, float, float]] = dataclasses.field(default_factory=list)
    covariance: list[tuple[float, float, float]] = dataclasses.field(default_factory=list)

    def add_odometry(self, reader: Any, connection: Any, raw: bytes, log_time_ns: int) -> None:
        fields = odometry_fields(raw, reader.is2)
        if fields is None:
            msg = reader.deserialize(raw, connection.msgtype)
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            fields = OdometryFields(int(msg.header.stamp.sec), int(msg.header.stamp.nanosec), float(p.x),
                                    float(p.y), (float(q.x), float(q.y), float(q.z), float(q.w)),
                                    tuple(float(c) for c in msg.pose.covariance))
        cov = fields.covariance
        self.stamps.append(_stamp_ns(fields.sec, fields.nanosec, log_time_ns) * 1e-9)
        self.poses.append((fields.x, fields.y, yaw_of_quaternion(*fields.quaternion)))
        self.covariance.append((cov[0], cov[7], cov[35]) if len(cov) == 36 else (math.nan, math.nan, math.nan))

    def add_tf(self, msg: Any, log_time_ns: int) -> None:
        for transform in msg.transforms:
            if _frame(transform.header.frame_id) in ODOM_FRAMES and _frame(transform.child_frame_id) in BASE_FRAMES:
                t, q = transform.transform.translation, transform.transform.rotation
                self.stamps.append(_header_ns(transform.header, log_time_ns) * 1e-9)
                self.poses.append((float(t.x), float(t.y), yaw_of_quaternion(q.x, q.y, q.z, q.w)))
                self.covariance.append((math.nan, math.nan, math.nan))


def _check_gaps(stamps: np.ndarray, what: str, where: Path) -> None:
    if stamps.size < 2:
        return
    steps = np.diff(stamps)
    limit = max(MIN_GAP_S, GAP_PERIODS * float(np.median(steps)))
    worst = int(np.argmax(steps))
    if steps[worst] > limit:
        raise InputError(f"{where}: gap in the {what}: nothing between {stamps[worst]:.3f} s and "
                         f"{stamps[worst + 1]:.3f} s ({steps[worst]:.1f} s, more than {limit:.1f} s)")


@dataclasses.dataclass
class _Images:
    """The camera stream gathered while reading: names and stamps, each image written to ``folder`` (None: not)."""

    where: Path
    topic: str
    folder: Path | None
    names: list[str] = dataclasses.field(default_factory=list)
    stamps_ns: list[int] = dataclasses.field(default_factory=list)
    seen: set[int] = dataclasses.field(default_factory=set)

    def add(self, reader: Any, connection: Any, raw: bytes, log_time_ns: int) -> None:
        msg = None
        if connection.msgtype.endswith("CompressedImage"):
            ns, payload, suffix = _compressed_image(reader, connection, raw, log_time_ns)
        else:
            msg = reader.deserialize(raw, connection.msgtype)
            ns, payload, suffix = _header_ns(msg.header, log_time_ns), b"", ".png"
        if ns in self.seen:
            raise InputError(f"{self.where}: two images on {self.topic} share stamp {ns * 1e-9:.9f} s")
        self.seen.add(ns)
        name = f"{ns:019d}{suffix}"
        if self.folder is not None:
            if msg is not None:
                payload = cv2.imencode(".png", decode_raw_image(msg), _PNG_PARAMS)[1].tobytes()
            with open(os.path.join(self.folder, name), "wb") as handle:
                handle.write(payload)
        self.names.append(name)
        self.stamps_ns.append(ns)


def _stream(reader: Any, images: _Images, image_conn: Any, odom_conns: list[Any],
            progress: Callable[[int, int | None], None] | None) -> _Odometry:
    """Read the chosen topics once, in log-time order: images into ``images``, odometry samples returned."""
    odometry = _Odometry()
    total = int(image_conn.msgcount) or None
    for connection, log_time_ns, raw in reader.messages(connections=[image_conn, *odom_conns]):
        if connection.msgtype == ODOMETRY_TYPE:
            odometry.add_odometry(reader, connection, raw, log_time_ns)
        elif connection.msgtype == TF_TYPE:
            odometry.add_tf(reader.deserialize(raw, connection.msgtype), log_time_ns)
        else:
            images.add(reader, connection, raw, log_time_ns)
            if progress is not None and len(images.names) % 50 == 0:
                progress(len(images.names), total)
    return odometry


def _replace_folder(staged: Path, target: Path) -> None:
    """Move ``staged`` into place as ``target``, the old ``target`` (if any) out of the way first."""
    old = target.with_name(f".{target.name}.old-{os.getpid()}")
    if target.exists():
        os.replace(target, old)
    os.replace(staged, target)
    shutil.rmtree(old, ignore_errors=True)


def read_bag(
    path: str | Path,
    images_dir: Path | None,
    *,
    topics: BagTopics = BagTopics(),
    progress: Callable[[int, int | None], None] | None = None,
) -> Frames:
    """Read a bag into :class:`Frames`, writing its images into ``images_dir`` (None: read no images).

    ``images_dir`` is replaced atomically: images go to a temporary sibling first, which is renamed into
    place once the whole bag has been read and checked. Refused with a one-line :class:`InputError`: no
    image topic, no odometry, an ambiguous topic (the line lists the candidates and the option), image
    and odometry stamps that do not overlap (unsynchronised clocks), a gap in either stream.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    tmp_dir = None if images_dir is None else images_dir.with_name(f".{images_dir.name}.tmp-{os.getpid()}")
    try:
        try:
            with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
                connections = list(reader.connections)
                image_conn = _choose_image(connections, topics.image, path)
                odom_conns = _choose_odometry(connections, topics.odom, path)
                if tmp_dir is not None:
                    shutil.rmtree(tmp_dir, ignore_errors=True)
                    tmp_dir.mkdir(parents=True)
                images = _Images(path, image_conn.topic, tmp_dir)
                odometry = _stream(reader, images, image_conn, odom_conns, progress)
        except AnyReaderError as exc:
            raise InputError(f"{path}: not a readable bag ({exc})") from None
        frames = _frames_of(path, images_dir, images.names, np.asarray(images.stamps_ns) * 1e-9, odometry,
                            image_conn.topic, odom_conns[0].topic)
    except BaseException:
        if tmp_dir is not None:
            shutil.rmtree(tmp_dir, ignore_errors=True)
        raise
    if tmp_dir is not None and images_dir is not None:
        _replace_folder(tmp_dir, images_dir)
    if progress is not None:
        progress(len(frames), len(frames))
    return frames


def _frames_of(path: Path, images_dir: Path | None, names: list[str], stamps: np.ndarray, odometry: _Odometry,
               image_topic: str, odom_topic: str) -> Frames:
    """Frames in stamp order with odometry interpolated to each image; the checks of :func:`read_bag`."""
    if not names:
        raise InputError(f"{path}: no image messages on {image_topic}")
    if len(odometry.stamps) < 2:
        source = "tf odom → base_link transforms" if odom_topic == TF_TOPIC else "messages"
        raise InputError(f"{path}: no odometry: {len(odometry.stamps)} {source} on {odom_topic}")
    order = np.argsort(stamps, kind="stable")
    stamps = stamps[order]
    names = [names[i] for i in order]
    t_odom = np.asarray(odometry.stamps)
    odom_order = np.argsort(t_odom, kind="stable")
    t_odom = t_odom[odom_order]
    poses = np.asarray(odometry.poses)[odom_order]
    variances = np.asarray(odometry.covariance, dtype=float).reshape(-1, 3)[odom_order]
    keep = np.concatenate([[True], np.diff(t_odom) > 0])
    t_odom, poses, variances = t_odom[keep], poses[keep], variances[keep]
    inside = (stamps >= t_odom[0] - EDGE_TOLERANCE_S) & (stamps <= t_odom[-1] + EDGE_TOLERANCE_S)
    if not inside.all():
        raise InputError(
            f"{path}: unsynchronised clocks: {int((~inside).sum())} of {len(stamps)} images on {image_topic} "
            f"(stamps {stamps[0]:.3f}–{stamps[-1]:.3f} s) lie outside the odometry on {odom_topic} "
            f"({t_odom[0]:.3f}–{t_odom[-1]:.3f} s)")
    _check_gaps(stamps, f"images on {image_topic}", path)
    _check_gaps(t_odom, f"odometry on {odom_topic}", path)
    pose_odom = unwrap_interp(np.clip(stamps, t_odom[0], t_odom[-1]), t_odom, poses)
    pose_odom = np.column_stack([pose_odom[:, :2], wrap_angle(pose_odom[:, 2])])
    odom_variance = _reported_variance(np.clip(stamps, t_odom[0], t_odom[-1]), t_odom, variances)
    n = len(names)
    images_root = None if images_dir is None else str(images_dir.resolve())
    gt_pose, doorway, objects, rooms = _sidecar(path, names)
    categories: list[str | None] = [None] * n
    if rooms is not None:
        from vtslam_cli.core.places import parse_place

        categories = [None if r is None else parse_place(r)[1] for r in rooms]
    return Frames(
        sequence=path.stem if path.is_file() else path.name,
        timestamp_s=stamps,
        image_name=names,
        image_path=[None] * n if images_dir is None else [os.path.join(images_root, name) for name in names],
        pose_gt=gt_pose if gt_pose is not None else np.full((n, 3), np.nan),
        pose_odom=pose_odom,
        room=list(rooms) if rooms is not None else [None] * n,
        category=categories,
        in_doorway=doorway,
        visible_objects=objects,
        odom_variance=odom_variance,
    )


def _reported_variance(stamps: np.ndarray, t_odom: np.ndarray, variances: np.ndarray) -> np.ndarray | None:
    """The odometry's x, y and heading variances (N, 3) at each image stamp, linearly interpolated; None
    when it reported none: tf, or a covariance left all zero ("unknown", REP 105's drivers) or negative."""
    if not np.isfinite(variances).all() or not (variances > 0).any() or (variances < 0).any():
        return None
    return np.column_stack([np.interp(stamps, t_odom, variances[:, k]) for k in range(3)])


def _sidecar(path: Path, names: list[str]) -> tuple[np.ndarray | None, np.ndarray | None,
                                                      list[list[str]] | None, list[str | None] | None]:
    """Ground truth a ROS 2 bag folder carries beside its storage (``groundtruth/frames.parquet``, keyed by the
    image names of this reader): poses (x, y, theta in the trajectory frame), doorways, objects, rooms."""
    if not path.is_dir() or not (path / GROUNDTRUTH).exists():
        return None, None, None, None
    doorway, objects, rooms = read_groundtruth(path, names)
    table = pq.read_table(path / GROUNDTRUTH, columns=["image_name", "x", "y", "theta"])
    index = {name: i for i, name in enumerate(table.column("image_name").to_pylist())}
    rows = [index[n] for n in names]
    poses = np.column_stack([table.column(c).to_numpy(zero_copy_only=False).astype(float)[rows]
                             for c in ("x", "y", "theta")])
    return np.column_stack([poses[:, :2], wrap_angle(poses[:, 2])]), doorway, objects, rooms


class BagStorage(str, enum.Enum):
    """What :func:`write_bag` writes: a ROS 1 ``.bag`` file, or a ROS 2 bag folder on MCAP or sqlite3."""

    ROS1 = "ros1"
    MCAP = "mcap"
    SQLITE3 = "sqlite3"


#: The topics :func:`write_bag` writes (those of a typical robot's camera and wheel odometry).
WRITTEN_IMAGE_TOPIC = "/camera/image_raw/compressed"
WRITTEN_ODOM_TOPIC = "/odom"


def _time(typestore: Any, seconds: float) -> Any:
    ns = round(seconds * 1e9)
    return typestore.types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(typestore: Any, seconds: float, frame_id: str, seq: int, ros1: bool) -> Any:
    header = typestore.types["std_msgs/msg/Header"]
    stamp = _time(typestore, seconds)
    return header(seq=seq, stamp=stamp, frame_id=frame_id) if ros1 else header(stamp=stamp, frame_id=frame_id)


def odometry_message(typestore: Any, seconds: float, pose: np.ndarray, *, seq: int = 0, ros1: bool = False,
                     covariance: np.ndarray | None = None) -> Any:
    """A ``nav_msgs/Odometry`` of planar pose (x_m, y_m, theta_rad) in frame ``odom`` at ``seconds``."""
    t = typestore.types
    x, y, theta = (float(v) for v in pose)
    pose_msg = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2)))
    zero = t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    return t["nav_msgs/msg/Odometry"](
        header=_header(typestore, seconds, "odom", seq, ros1),
        child_frame_id="base_link",
        pose=t["geometry_msgs/msg/PoseWithCovariance"](
            pose=pose_msg, covariance=np.zeros(36) if covariance is None else np.asarray(covariance, float)),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=np.zeros(36)))


def compressed_image_message(typestore: Any, seconds: float, payload: bytes, *, seq: int = 0,
                             ros1: bool = False) -> Any:
    """A ``sensor_msgs/CompressedImage`` holding ``payload`` (JPEG or PNG bytes) at ``seconds``."""
    fmt = "png" if payload.startswith(b"\x89PNG") else "jpeg"
    return typestore.types["sensor_msgs/msg/CompressedImage"](
        header=_header(typestore, seconds, "camera", seq, ros1), format=fmt,
        data=np.frombuffer(payload, dtype=np.uint8))


def bag_typestore(storage: BagStorage) -> Any:
    """The message definitions a bag of ``storage`` is written with (Noetic for ROS 1, Humble for ROS 2)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if storage is BagStorage.ROS1 else Stores.ROS2_HUMBLE)


@contextlib.contextmanager
def bag_writer(path: Path, storage: BagStorage) -> Iterator[Callable[[str, str, int, Any], None]]:
    """Open a bag for writing; yields ``write(topic, msgtype, log_time_ns, message)``.

    The bag is written to a temporary sibling and renamed into place when the block ends without error.
    """
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    typestore = bag_typestore(storage)
    path = Path(path)
    staging = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    target = staging / path.name  # the storage file takes the bag's name
    ros1 = storage is BagStorage.ROS1
    writer = Writer1(target) if ros1 else Writer2(target, version=9, storage_plugin=(
        StoragePlugin.MCAP if storage is BagStorage.MCAP else StoragePlugin.SQLITE3))
    connections: dict[str, Any] = {}
    serialize = typestore.serialize_ros1 if ros1 else typestore.serialize_cdr

    def write(topic: str, msgtype: str, log_time_ns: int, message: Any) -> None:
        if topic not in connections:
            connections[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
        writer.write(connections[topic], log_time_ns, serialize(message, msgtype))

    try:
        writer.open()
        try:
            yield write
        finally:
            writer.close()
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
        os.replace(target, path)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def write_bag(
    frames: Frames,
    odometry: tuple[np.ndarray, np.ndarray],
    path: Path,
    storage: BagStorage = BagStorage.MCAP,
    *,
    odometry_variance: np.ndarray | None = None,
    progress: Callable[[int, int | None], None] | None = None,
) -> Path:
    """Write a recording as a bag: each frame's image file as a ``CompressedImage`` (its bytes unchanged) on
    :data:`WRITTEN_IMAGE_TOPIC`, each odometry sample (stamps (M,) s, poses (M, 3)) as a ``nav_msgs/Odometry``
    on :data:`WRITTEN_ODOM_TOPIC`, interleaved in time; the bag's image names are returned by
    :func:`bag_image_names`. Messages stream from disk one at a time.

    ``odometry_variance`` (M, 3): each sample's x, y and heading variances, written into the pose covariance
    as a wheel-odometry driver reports them; None leaves the covariance all zero (ROS's "unknown")."""
    if not frames.has_images:
        raise InputError(f"{frames.sequence}: the recording has no images to write into a bag")
    typestore = bag_typestore(storage)
    ros1 = storage is BagStorage.ROS1
    t_odom, poses = (np.asarray(a, dtype=float) for a in odometry)
    covariances = np.zeros((len(t_odom), 36))
    if odometry_variance is not None:
        covariances[:, [0, 7, 35]] = np.asarray(odometry_variance, dtype=float).reshape(len(t_odom), 3)
    n = len(frames)
    with bag_writer(path, storage) as write:
        j = 0
        for i in range(n):
            t_image = float(frames.timestamp_s[i])
            while j < len(t_odom) and t_odom[j] <= t_image:
                write(WRITTEN_ODOM_TOPIC, ODOMETRY_TYPE, round(t_odom[j] * 1e9),
                      odometry_message(typestore, float(t_odom[j]), poses[j], seq=j, ros1=ros1,
                                       covariance=covariances[j]))
                j += 1
            payload = Path(str(frames.image_path[i])).read_bytes()
            write(WRITTEN_IMAGE_TOPIC, "sensor_msgs/msg/CompressedImage", round(t_image * 1e9),
                  compressed_image_message(typestore, t_image, payload, seq=i, ros1=ros1))
            if progress is not None and (i % 50 == 49 or i == n - 1):
                progress(i + 1, n)
        for k in range(j, len(t_odom)):
            write(WRITTEN_ODOM_TOPIC, ODOMETRY_TYPE, round(t_odom[k] * 1e9),
                  odometry_message(typestore, float(t_odom[k]), poses[k], seq=k, ros1=ros1,
                                   covariance=covariances[k]))
    return path


def bag_image_names(frames: Frames) -> list[str]:
    """The names :func:`read_bag` gives the images of ``frames`` once :func:`write_bag` has written them."""
    names = []
    for t, p in zip(frames.timestamp_s, frames.image_path, strict=True):
        suffix = ".png" if str(p).lower().endswith(".png") else ".jpg"
        names.append(f"{round(float(t) * 1e9):019d}{suffix}")
    return names


def bag_from_sequence(sequence_dir: Path, path: Path, storage: BagStorage = BagStorage.MCAP, *,
                      progress: Callable[[int, int | None], None] | None = None) -> Path:
    """Write a COLD sequence folder (``vtslam simulate``'s) as a bag with the same images and odometry.

    A ROS 2 bag is a folder: the simulator's floor plan and ground truth go inside it too, keyed by the
    bag's image names, so that a map built from the bag is evaluated as one built from the folder.
    A ROS 1 bag is one file and carries images and odometry only.
    """
    from vtslam_cli.io.artefacts import read_manifest, write_manifest
    from vtslam_cli.io.datasets import read_dataset, read_odometry_tdf
    from vtslam_cli.io.simulated import GROUNDTRUTH, REVISITS

    sequence_dir = Path(sequence_dir)
    odom_file = sequence_dir / "odom_scans" / "odom.tdf"
    if not odom_file.is_file():
        raise InputError(f"{sequence_dir}: no odometry (odom_scans/odom.tdf) to write into a bag")
    frames = read_dataset(sequence_dir)
    write_bag(frames, read_odometry_tdf(odom_file), path, storage, progress=progress)
    if storage is BagStorage.ROS1:
        return path
    renamed = dict(zip(frames.image_name, bag_image_names(frames), strict=True))
    for rel in (GROUNDTRUTH, REVISITS):
        source = sequence_dir / rel
        if not source.is_file():
            continue
        table = pq.read_table(source)
        names = [renamed.get(n, n) for n in table.column("image_name").to_pylist()]
        index = table.schema.get_field_index("image_name")
        table = table.set_column(index, table.schema.field(index), pa.array(names, pa.string()))
        (path / rel).parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, path / rel)
        if rel == GROUNDTRUTH:
            made = read_manifest(source)
            write_manifest(path / rel, artefact=made.artefact, schema_version=made.schema_version, stage=made.stage,
                           config=made.config, inputs=made.inputs, extra=made.extra)
    if (sequence_dir / "floorplan").is_dir():
        shutil.copytree(sequence_dir / "floorplan", path / "floorplan")
    return path
