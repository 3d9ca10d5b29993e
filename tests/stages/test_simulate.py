import dataclasses
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.support.shared_data import COLD_PART_A_WITH_FLOORPLAN
from tests.support.simdata import sim_config
from vtslam_cli.core.places import parse_place
from vtslam_cli.core.simulation.render import Condition
from vtslam_cli.errors import InputError
from vtslam_cli.io.datasets import parse_cold_name, read_dataset, read_odometry_tdf
from vtslam_cli.io.floorplan import read_floorplan
from vtslam_cli.stages import simulate


def image(path: str | None) -> np.ndarray:
    return cv2.imread(str(path), cv2.IMREAD_COLOR).astype(np.float32)


class TestOfficeSequence:
    def test_the_reader_reads_it(self, sim_office: Path) -> None:
        frames = read_dataset(sim_office)
        assert 400 <= len(frames) <= 800
        assert frames.has_images and frames.has_gt and frames.has_odometry and frames.has_labels
        assert frames.in_doorway is not None and frames.in_doorway.any() and not frames.in_doorway.all()
        assert frames.visible_objects is not None and any(frames.visible_objects)
        assert {parse_place(r)[1] for r in frames.room} >= {"CR", "1PO", "2PO", "KT", "TL", "PA"}
        assert cv2.imread(frames.image_path[0]).shape == (120, 160, 3)

    def test_names_odometry_and_floorplan_agree_with_the_ground_truth(self, sim_office: Path) -> None:
        gt = pq.read_table(sim_office / "groundtruth" / "frames.parquet").to_pylist()
        names = sorted(p.name for p in (sim_office / "std_cam").iterdir())
        assert [row["image_name"] for row in gt] == names
        parsed = np.array([parse_cold_name(n) for n in names])
        np.testing.assert_allclose(parsed[:, 1:3], [[r["x"], r["y"]] for r in gt], atol=1e-9)
        assert np.allclose(parsed[0, 1:], 0.0)  # the trajectory frame starts at the first pose
        plan = read_floorplan(sim_office / "floorplan")
        xy_map = plan.to_map(parsed[:, 1:3])
        np.testing.assert_allclose(xy_map, [[r["x_map"], r["y_map"]] for r in gt], atol=1e-5)
        places = json.loads((sim_office / "floorplan" / "place_names.json").read_text())
        rooms = [places.get(o) if o else None for o in plan.room_of(xy_map)]
        assert np.mean([a == r["room"] for a, r in zip(rooms, gt, strict=True)]) > 0.99
        t, odom = read_odometry_tdf(sim_office / "odom_scans" / "odom.tdf")
        assert len(t) == len(gt) and np.allclose(odom[0], 0.0)
        drift = np.linalg.norm(odom[:, :2] - parsed[:, 1:3], axis=1)
        assert drift[-1] > 0 and drift[: len(drift) // 10].mean() < drift[-len(drift) // 10:].mean()
        assert {r["condition"] for r in gt} == {"cloudy"}

    def test_visible_objects_carry_their_box_areas(self, sim_office: Path) -> None:
        gt = pq.read_table(sim_office / "groundtruth" / "frames.parquet").to_pylist()
        assert all(len(r["visible_object_areas"]) == len(r["visible_objects"]) for r in gt)
        areas = np.array([a for r in gt for a in r["visible_object_areas"]])
        assert areas.size and np.all((areas > 0) & (areas <= 1))

    def test_revisits_are_loop_closure_truth(self, sim_office: Path) -> None:
        gt = pq.read_table(sim_office / "groundtruth" / "frames.parquet").to_pylist()
        rev = pq.read_table(sim_office / "groundtruth" / "revisits.parquet").to_pylist()
        assert [r["frame"] for r in rev] == list(range(len(gt)))
        with_revisits = [r for r in rev if r["revisit_of"]]
        assert len(with_revisits) > 0.1 * len(rev)
        for r in with_revisits:
            i = r["frame"]
            for j in r["revisit_of"]:
                assert j < i and gt[j]["room"] == gt[i]["room"]
                assert np.hypot(gt[j]["x_map"] - gt[i]["x_map"], gt[j]["y_map"] - gt[i]["y_map"]) <= 1.5

    def test_rooms_differ_more_than_neighbouring_frames(self, sim_office: Path) -> None:
        frames = read_dataset(sim_office)
        rng = np.random.default_rng(0)
        n = len(frames)
        near, far = [], []
        for i in rng.choice(n - 1, 40, replace=False):
            near.append(np.abs(image(frames.image_path[i]) - image(frames.image_path[i + 1])).mean())
            others = [j for j in range(n) if frames.room[j] != frames.room[i]]
            j = int(rng.choice(others))
            far.append(np.abs(image(frames.image_path[i]) - image(frames.image_path[j])).mean())
        assert np.median(far) > 2.0 * np.median(near)

    def test_other_recording_of_the_same_office(self, sim_office: Path, sim_office_revisit: Path) -> None:
        a, b = read_dataset(sim_office), read_dataset(sim_office_revisit)
        assert set(a.room) == set(b.room)
        assert (sim_office / "floorplan" / "map.png").read_bytes() == (sim_office_revisit / "floorplan" /
                                                                      "map.png").read_bytes()
        assert not np.allclose(a.pose_gt[:50], b.pose_gt[:50])
        gt = pq.read_table(sim_office_revisit / "groundtruth" / "frames.parquet").column("condition").to_pylist()
        assert set(gt) == {"sunny"}


class TestRuns:
    def test_deterministic_and_skips_when_fresh(self, tmp_path: Path) -> None:
        conf = sim_config("simulate.frames=30")
        first = simulate.run(conf, tmp_path / "a")
        second = simulate.run(conf, tmp_path / "b")
        for p in (tmp_path / "a" / "std_cam").iterdir():
            assert p.read_bytes() == (tmp_path / "b" / "std_cam" / p.name).read_bytes()
        assert not first.skipped
        again = simulate.run(conf, tmp_path / "a")
        assert again.skipped and again.summary == first.summary == second.summary

    def test_a_sequence_of_an_older_schema_rerenders(self, tmp_path: Path) -> None:
        conf = sim_config("simulate.frames=20")
        simulate.run(conf, tmp_path / "a")
        manifest = tmp_path / "a" / "groundtruth" / "frames.manifest.json"
        manifest.write_text(manifest.read_text().replace('"schema_version": 2', '"schema_version": 1'))
        assert not simulate.run(conf, tmp_path / "a").skipped

    def test_parallel_workers_write_the_same_bytes(self, tmp_path: Path) -> None:
        serial = simulate.run(sim_config("simulate.frames=70", "simulate.workers=1"), tmp_path / "one")
        parallel = simulate.run(sim_config("simulate.frames=70", "simulate.workers=2"), tmp_path / "two")
        assert serial.summary == parallel.summary
        for p in (tmp_path / "one" / "std_cam").iterdir():
            assert p.read_bytes() == (tmp_path / "two" / "std_cam" / p.name).read_bytes()
        for name in ("groundtruth/frames.parquet", "groundtruth/revisits.parquet", "odom_scans/odom.tdf"):
            assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()

    def test_changed_config_rerenders_and_replaces(self, tmp_path: Path) -> None:
        simulate.run(sim_config("simulate.frames=30"), tmp_path / "a")
        result = simulate.run(sim_config("simulate.frames=20"), tmp_path / "a")
        assert not result.skipped and len(list((tmp_path / "a" / "std_cam").iterdir())) == 20
        assert not any(p.name.startswith(".") for p in tmp_path.iterdir())

    def test_conditions_differ_like_colds(self, tmp_path: Path) -> None:
        means = {}
        for condition in Condition:
            out = simulate.run(sim_config("simulate.frames=12", f"simulate.condition={condition.value}"),
                               tmp_path / condition.value).sequence_dir
            means[condition] = np.mean([image(p).mean() for p in (out / "std_cam").iterdir()])
        assert means[Condition.NIGHT] < 0.7 * means[Condition.CLOUDY]
        assert means[Condition.SUNNY] != means[Condition.CLOUDY]

    def test_refuses_to_replace_a_foreign_folder(self, tmp_path: Path) -> None:
        out = tmp_path / "mine"
        out.mkdir()
        (out / "notes.txt").write_text("keep me")
        with pytest.raises(InputError, match="not a sequence written by vtslam simulate"):
            simulate.run(sim_config("simulate.frames=5"), out)
        assert [p.name for p in out.iterdir()] == ["notes.txt"]

    def test_trajectory_needs_a_floorplan(self, tmp_path: Path) -> None:
        (tmp_path / "seq" / "localization").mkdir(parents=True)
        (tmp_path / "seq" / "localization" / "places.lst").write_text(
            "t1.000000_x0_y0_a0.jpeg CR-A\nt1.200000_x0.1_y0_a0.jpeg CR-A\n")
        with pytest.raises(InputError, match="floorplan"):
            simulate.run(sim_config(), tmp_path / "out", trajectory=tmp_path / "seq")
        assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("sequence", COLD_PART_A_WITH_FLOORPLAN[:1])
def test_renders_a_real_cold_trajectory(cold_dir: Path, tmp_path: Path, sequence: str) -> None:
    """The first 40 frames of a real part-A trajectory: COLD names and labels kept, map copied."""
    source = cold_dir / sequence
    trimmed = tmp_path / sequence
    (trimmed / "localization").mkdir(parents=True)
    lines = (source / "localization" / "places.lst").read_text().splitlines()[:40]
    (trimmed / "localization" / "places.lst").write_text("\n".join(lines) + "\n")
    (trimmed / "floorplan").symlink_to(source / "floorplan")
    conf = dataclasses.replace(sim_config(), workers=1)
    out = simulate.run(conf, tmp_path / "rendered", trajectory=trimmed).sequence_dir
    frames = read_dataset(out)
    assert frames.image_name == [line.split()[0] for line in lines]
    assert frames.room == [line.split()[1] for line in lines]
    assert frames.has_images and frames.has_odometry
    assert (out / "floorplan" / "traj_to_map.yaml").read_bytes() == (source / "floorplan" /
                                                                    "traj_to_map.yaml").read_bytes()
    shutil.rmtree(out)
