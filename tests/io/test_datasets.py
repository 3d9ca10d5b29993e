import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.support.datasets import make_cold
from tests.support.shared_data import COLD_SEQUENCES
from vtslam_cli.core.places import parse_place
from vtslam_cli.errors import InputError
from vtslam_cli.io.datasets import parse_cold_name, read_dataset

KNOWN_CATEGORIES = {"CR", "PA", "KT", "TL", "ST", "1PO", "2PO", "LO", "CNR", "LAB", "TR", "RL"}


class TestParseColdName:
    def test_negative_heading_full_precision(self) -> None:
        t, x, y, a = parse_cold_name("t1152886489.631946_x0.200554_y-0.000158_a-1.375319.jpeg")
        assert (t, x, y, a) == (1152886489.631946, 0.200554, -0.000158, -1.375319)

    def test_exponent(self) -> None:
        assert parse_cold_name("t1.5_x1e-05_y2_a0.jpeg")[1] == 1e-05

    @pytest.mark.parametrize("name", ["img001.jpeg", "t1_x1_y2.jpeg", "t1_x1_y2_aZ.jpeg"])
    def test_malformed(self, name: str) -> None:
        with pytest.raises(ValueError):
            parse_cold_name(name)

    @given(st.floats(0, 2e9), st.floats(-500, 500), st.floats(-500, 500), st.floats(-3.14, 3.14))
    def test_round_trip(self, t: float, x: float, y: float, a: float) -> None:
        name = f"t{t:.6f}_x{x!r}_y{y!r}_a{a!r}.jpeg"
        pt, px, py, pa_ = parse_cold_name(name)
        assert (px, py) == (x, y) and np.isclose(pt, round(t, 6)) and np.isclose(pa_, a)


class TestPlaces:
    @pytest.mark.parametrize(
        ("name", "category"),
        [("1PO-A", "1PO"), ("2PO1-A", "2PO"), ("CR", "CR"), ("PT-1", "PA"), ("BA-A", "TL"), ("CF", "CNR")],
    )
    def test_category(self, name: str, category: str) -> None:
        assert parse_place(name)[1] == category


class TestColdReader:
    def test_images_labels_odometry(self, tmp_path: Path) -> None:
        frames = read_dataset(make_cold(tmp_path / "seq"))
        assert len(frames) == 6 and frames.has_images and frames.has_odometry and frames.has_labels
        assert frames.room[0] == "CR-A" and frames.category[-1] == "1PO"
        assert np.isclose(frames.pose_gt[0, 2], -1.375319)
        assert np.allclose(frames.pose_odom[:, 0], 0.5 * 0.2 * np.arange(6))

    def test_places_only(self, tmp_path: Path) -> None:
        root = make_cold(tmp_path / "seq", odometry=False)
        for p in (root / "std_cam").iterdir():
            p.unlink()
        (root / "std_cam").rmdir()
        frames = read_dataset(root)
        assert len(frames) == 6 and not frames.has_images and frames.has_labels

    def test_malformed_names_listed(self, tmp_path: Path) -> None:
        root = make_cold(tmp_path / "seq")
        for i in range(4):
            (root / "std_cam" / f"bad{i}.jpeg").write_bytes(b"x")
        with pytest.raises(InputError, match=r"4 file name\(s\).*bad0.jpeg, bad1.jpeg, bad2.jpeg and 1 more"):
            read_dataset(root)

    def test_heading_beyond_a_float_is_refused_quietly(self, tmp_path: Path) -> None:
        """A heading of 1e400 reads as infinity: refused by name, without a numpy warning on the way."""
        root = make_cold(tmp_path / "seq")
        (root / "std_cam" / "t1.0_x0_y0_a1e400.jpeg").write_bytes(b"x")
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with pytest.raises(InputError, match="must be finite"):
                read_dataset(root)

    def test_empty_image_folder(self, tmp_path: Path) -> None:
        (tmp_path / "seq" / "std_cam").mkdir(parents=True)
        with pytest.raises(InputError, match="no images"):
            read_dataset(tmp_path / "seq")

    def test_missing_folder(self, tmp_path: Path) -> None:
        with pytest.raises(InputError, match="not found"):
            read_dataset(tmp_path / "absent")

    def test_bad_odometry_line(self, tmp_path: Path) -> None:
        root = make_cold(tmp_path / "seq")
        (root / "odom_scans" / "odom.tdf").write_text("1 2 3\n")
        with pytest.raises(InputError, match=r"odom\.tdf:1"):
            read_dataset(root)


class TestGenericReader:
    def test_csv(self, tmp_path: Path) -> None:
        image = np.zeros((8, 8, 3), np.uint8)
        rows = ["image,timestamp,x,y,theta"]
        for i in range(4):
            cv2.imwrite(str(tmp_path / f"f{i}.png"), image)
            rows.append(f"f{i}.png,{i * 0.2},{i},0,{4.0 * i}")
        (tmp_path / "poses.csv").write_text("\n".join(rows))
        frames = read_dataset(tmp_path)
        assert len(frames) == 4 and frames.has_gt and not frames.has_labels
        assert np.all(frames.pose_gt[:, 2] <= np.pi) and np.all(frames.pose_gt[:, 2] > -np.pi)

    def test_tum(self, tmp_path: Path) -> None:
        (tmp_path / "images").mkdir()
        image = np.zeros((8, 8, 3), np.uint8)
        for t in (1.0, 1.5, 2.0):
            cv2.imwrite(str(tmp_path / "images" / f"{t:.6f}.png"), image)
        yaw = np.pi / 2
        (tmp_path / "poses.txt").write_text(
            "# timestamp tx ty tz qx qy qz qw\n"
            f"0.9 0 0 0 0 0 {np.sin(yaw / 2)} {np.cos(yaw / 2)}\n"
            f"2.1 2 0 0 0 0 {np.sin(yaw / 2)} {np.cos(yaw / 2)}\n"
        )
        frames = read_dataset(tmp_path)
        assert len(frames) == 3
        assert np.allclose(frames.pose_gt[:, 2], yaw)
        assert np.isclose(frames.pose_gt[1, 0], (1.5 - 0.9) / 1.2 * 2)

    def test_not_a_dataset(self, tmp_path: Path) -> None:
        with pytest.raises(InputError, match="not a dataset"):
            read_dataset(tmp_path)


EXPECTED_COLD = {
    # sequence: (frames, first pose, last pose), read off places.lst
    "cold-freiburg_part_a_seq1_cloudy1": 1459,
    "cold-freiburg_part_a_seq2_cloudy1": 2146,
    "cold-ljubljana_part_a_seq1_cloudy1": 2112,
    "cold-ljubljana_part_a_seq2_cloudy1": 2267,
    "cold-saarbruecken_part_a_seq1_cloudy1": 997,
    "cold-saarbruecken_part_a_seq2_cloudy1": 2815,
}


@pytest.mark.parametrize("sequence", sorted(EXPECTED_COLD))
def test_real_cold_sequences(cold_dir: Path, sequence: str) -> None:
    root = cold_dir / sequence
    frames = read_dataset(root)
    assert len(frames) == EXPECTED_COLD[sequence]
    assert np.all(np.diff(frames.timestamp_s) > 0)
    assert np.all(frames.pose_gt[:, 2] > -np.pi) and np.all(frames.pose_gt[:, 2] <= np.pi)
    assert frames.has_labels and set(frames.category) <= KNOWN_CATEGORIES
    lines = (root / "localization" / "places.lst").read_text().split()
    names = lines[0::2]
    first = parse_cold_name(min(names, key=lambda n: parse_cold_name(n)[0]))
    last = parse_cold_name(max(names, key=lambda n: parse_cold_name(n)[0]))
    assert np.allclose(frames.pose_gt[0], first[1:]) and np.allclose(frames.pose_gt[-1], last[1:])


def test_all_shared_sequences_are_covered() -> None:
    if not COLD_SEQUENCES:
        pytest.skip("../shared/data/cold is not present")
    assert set(COLD_SEQUENCES) == set(EXPECTED_COLD)


def test_room_visits_orders_rooms_and_counts_runs() -> None:
    from vtslam_cli.core.places import room_visits

    assert room_visits(["CR-A", "CR-A", None, "KT-A", "CR-A", "KT-A"]) == (["CR-A", "KT-A"], 4)


def test_fingerprint_ignores_another_writers_temporary_files(tmp_path: Path) -> None:
    from vtslam_cli.io.datasets import dataset_fingerprint

    root = make_cold(tmp_path / "seq")
    before = dataset_fingerprint(root)
    temporary = root / ".odom-4242" / "odom_scans"  # what a concurrent odometry redraw writes beside the data
    temporary.mkdir(parents=True)
    (temporary / "odom.tdf").write_text("half written")
    (root / ".frames.parquet.tmp-4242").write_bytes(b"partial")
    assert dataset_fingerprint(root) == before
    (root / "odom_scans" / "odom.tdf").write_text((root / "odom_scans" / "odom.tdf").read_text() + "\n")
    assert dataset_fingerprint(root) != before
