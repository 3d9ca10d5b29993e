"""Readers refuse what would otherwise give a silently wrong recording (issue #27's probes)."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.support.datasets import cold_name, make_cold
from vtslam_cli.errors import InputError
from vtslam_cli.io.datasets import read_dataset


def _write_images(folder: Path, names: list[str]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    image = np.zeros((8, 8, 3), np.uint8)
    for name in names:
        cv2.imwrite(str(folder / name), image)


def _tum_dataset(root: Path, frames: int, poses: int, *, quaternion: str = "0 0 0 1") -> Path:
    """Images at t = 1, 2, … ``frames``; TUM poses at t = 1 … ``poses``."""
    _write_images(root / "images", [f"{t:.6f}.png" for t in range(1, frames + 1)])
    lines = [f"{t} {t} 0 0 {quaternion}" for t in range(1, poses + 1)]
    (root / "poses.txt").write_text("\n".join(lines) + "\n")
    return root


def _csv_dataset(root: Path, rows: list[str]) -> Path:
    _write_images(root, [f"f{i}.png" for i in range(len(rows))])
    (root / "poses.csv").write_text("image,timestamp,x,y,theta\n" + "\n".join(rows) + "\n")
    return root


class TestNonFinite:
    @pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e400"])
    def test_odometry(self, tmp_path: Path, value: str) -> None:
        root = make_cold(tmp_path / "seq")
        odom = root / "odom_scans" / "odom.tdf"
        lines = odom.read_text().splitlines()
        lines[3] = f"1000.200000 {value} 0.0 0.0"
        odom.write_text("\n".join(lines) + "\n")
        with pytest.raises(InputError, match=r"odom\.tdf:4: .*finite"):
            read_dataset(root)

    @pytest.mark.parametrize("column", [1, 2, 4])
    def test_csv(self, tmp_path: Path, column: int) -> None:
        rows = [f"f{i}.png,{i},{i},0,0" for i in range(3)]
        fields = rows[1].split(",")
        fields[column] = "inf" if column == 1 else "nan"
        rows[1] = ",".join(fields)
        with pytest.raises(InputError, match=r"poses\.csv:3: .*finite"):
            read_dataset(_csv_dataset(tmp_path, rows))

    def test_tum_quaternion(self, tmp_path: Path) -> None:
        root = _tum_dataset(tmp_path, 3, 3)
        lines = (root / "poses.txt").read_text().splitlines()
        lines[1] = "2 2 0 0 0 0 nan 1"
        (root / "poses.txt").write_text("\n".join(lines) + "\n")
        with pytest.raises(InputError, match=r"poses\.txt:2: .*finite"):
            read_dataset(root)

    def test_tum_zero_quaternion(self, tmp_path: Path) -> None:
        with pytest.raises(InputError, match="quaternion is zero"):
            read_dataset(_tum_dataset(tmp_path, 3, 3, quaternion="0 0 0 0"))

    @pytest.mark.parametrize("stem", ["nan", "inf"])
    def test_tum_image_timestamp(self, tmp_path: Path, stem: str) -> None:
        root = _tum_dataset(tmp_path, 3, 3)
        _write_images(root / "images", [f"{stem}.png"])
        with pytest.raises(InputError, match="not timestamps"):
            read_dataset(root)

    def test_cold_name_overflow(self, tmp_path: Path) -> None:
        root = make_cold(tmp_path / "seq", odometry=False)
        _write_images(root / "std_cam", ["t1002.000000_x1e400_y0_a0.jpeg"])
        with pytest.raises(InputError, match=r"x1e400.*finite"):
            read_dataset(root)


class TestCoverage:
    def test_tum_poses_ending_early(self, tmp_path: Path) -> None:
        with pytest.raises(InputError, match=r"poses\.txt: poses cover .* 39 of 60 frames lie outside"):
            read_dataset(_tum_dataset(tmp_path, 60, 20))

    def test_tum_one_interval_short_is_kept(self, tmp_path: Path) -> None:
        frames = read_dataset(_tum_dataset(tmp_path, 21, 20))
        assert len(frames) == 21

    def test_odometry_ending_early(self, tmp_path: Path) -> None:
        root = make_cold(tmp_path / "seq", n=20)
        rows = [f"{1000.0 + 0.1 * k:.6f} {0.05 * k:.4f} 0.0 0.0" for k in range(10)]
        (root / "odom_scans" / "odom.tdf").write_text("\n".join(rows) + "\n")
        with pytest.raises(InputError, match=r"odom\.tdf: poses cover"):
            read_dataset(root)


class TestPlacesList:
    def test_one_image_two_places(self, tmp_path: Path) -> None:
        root = make_cold(tmp_path / "seq")
        places = root / "localization" / "places.lst"
        first = places.read_text().splitlines()[0].split()[0]
        places.write_text(places.read_text() + f"{first} KT-A\n")
        with pytest.raises(InputError, match=rf"places\.lst:7: {first} is listed twice, as CR-A and as KT-A"):
            read_dataset(root)

    def test_one_image_twice_same_place(self, tmp_path: Path) -> None:
        root = make_cold(tmp_path / "seq")
        places = root / "localization" / "places.lst"
        places.write_text(places.read_text() + places.read_text().splitlines()[0] + "\n")
        assert len(read_dataset(root)) == 6


class TestUnreadableText:
    def test_places_not_utf8(self, tmp_path: Path) -> None:
        root = make_cold(tmp_path / "seq")
        (root / "localization" / "places.lst").write_bytes(b"\xff\xfe" + cold_name(1, 0, 0, 0).encode())
        with pytest.raises(InputError, match="not UTF-8"):
            read_dataset(root)

    def test_csv_with_nul_byte(self, tmp_path: Path) -> None:
        root = _csv_dataset(tmp_path, ["f0.png,0,0,0,0", "f1.png,1,1,0,0"])
        (root / "poses.csv").write_text("image,timestamp,x,y,theta\nf0.png,0,0\x00,0,0\n")
        with pytest.raises(InputError, match=r"poses\.csv"):
            read_dataset(root)
