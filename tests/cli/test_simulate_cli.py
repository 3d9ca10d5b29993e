import json
from pathlib import Path

import cv2
import pytest

from tests.support.helpers import run_cli
from tests.support.simdata import SIM_OFFICE_SETTINGS

SMALL = [arg for setting in SIM_OFFICE_SETTINGS for arg in ("--set", setting)]


def test_simulate_json_then_skip_then_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["simulate", "-o", tmp_path / "seq", "--layout", "office", "--seed", "3", "--frames", "25",
            "--size", "80x60", "--json", *SMALL]
    first = run_cli(capsys, args)
    assert first.code == 0, first.err
    payload = json.loads(first.out)
    assert payload["frames"] == 25 and payload["size"] == "80x60" and payload["condition"] == "cloudy"
    assert payload["skipped"] is False and payload["rooms"][0].startswith("CR")
    assert set(payload) >= {"duration_s", "path_length_m", "room_visits", "revisit_frames", "objects", "source"}
    assert cv2.imread(str(next((tmp_path / "seq" / "std_cam").iterdir()))).shape == (60, 80, 3)
    second = run_cli(capsys, args)
    assert json.loads(second.out)["skipped"] is True
    third = run_cli(capsys, [*args, "--overwrite"])
    assert json.loads(third.out)["skipped"] is False


def test_simulate_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, ["simulate", "-o", tmp_path / "seq", "--frames", "10", "--size", "64x48",
                              "--condition", "night", *SMALL])
    assert result.code == 0, result.err
    assert "night" in result.out and "office seed 3" in result.out


@pytest.mark.parametrize(("extra", "message"), [
    (["--size", "big"], "--size expects WIDTHxHEIGHT"),
    (["--condition", "foggy"], "must be one of cloudy, sunny, night"),
    (["--layout", "castle"], "must be one of office"),
    (["--frames", "-3"], "frames must be 0 (the whole route) or >= 2"),
    (["--frames", "1"], "frames must be 0 (the whole route) or >= 2"),
    (["--trajectory", "somewhere", "--frames", "10"], "takes neither --layout nor --frames"),
    (["--trajectory", "does-not-exist"], "trajectory folder not found"),
    (["--set", "simulate.nonsense=1"], "unknown config key"),
    (["--projection", "fisheye"], "must be one of perspective, panoramic"),
    (["--projection", "panoramic", "--set", "simulate.panorama_vfov_deg=179"], "panorama_vfov_deg must be within"),
])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                   extra: list[str], message: str) -> None:
    result = run_cli(capsys, ["simulate", "-o", tmp_path / "seq", *extra])
    assert result.code == 2
    assert message in result.err and len(result.err.strip().splitlines()) == 1
    assert not (tmp_path / "seq").exists()


def test_refuses_a_foreign_output_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "seq").mkdir()
    (tmp_path / "seq" / "mine.txt").write_text("x")
    result = run_cli(capsys, ["simulate", "-o", tmp_path / "seq", "--frames", "5", *SMALL])
    assert result.code == 2 and "not a sequence written by vtslam simulate" in result.err
    assert [p.name for p in (tmp_path / "seq").iterdir()] == ["mine.txt"]


def test_plot_frames_and_floorplan(sim_office: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sheet = run_cli(capsys, ["plot", "frames", sim_office, "-o", tmp_path / "sheet.png", "--every", "20"])
    assert sheet.code == 0, sheet.err
    image = cv2.imread(str(tmp_path / "sheet.png"))
    assert image is not None and image.shape[0] > 200 and image.shape[1] > 600
    plan = run_cli(capsys, ["plot", "floorplan", sim_office, "--trajectory", sim_office, "-o", tmp_path / "fp.png"])
    assert plan.code == 0, plan.err
    assert cv2.imread(str(tmp_path / "fp.png")) is not None


def test_plot_floorplan_needs_a_floorplan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, ["plot", "floorplan", tmp_path, "-o", tmp_path / "fp.png"])
    assert result.code == 2 and "neither a floor-plan folder" in result.err
    assert not (tmp_path / "fp.png").exists()


def test_demo_runs_the_pipeline_on_the_office(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["demo", "-o", tmp_path / "demo", *SMALL, "--set", "simulate.frames=20", "--set", "simulate.width=64",
            "--set", "simulate.height=48", "--set", "label.detector=groundtruth", "--set", "segment.window=10"]
    result = run_cli(capsys, args)
    assert result.code == 0, result.err
    for name in ("office/groundtruth/frames.parquet", "run/frames.parquet", "run/descriptors.npz",
                 "run/segments.parquet", "run/nodes.parquet", "run/labels.parquet", "frames.png", "floorplan.png"):
        assert (tmp_path / "demo" / name).is_file(), name
    again = run_cli(capsys, args)
    assert again.code == 0 and "up to date" in again.out


def test_panoramic_projection_then_skip(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["simulate", "-o", tmp_path / "pano", "--frames", "8", "--projection", "panoramic", "--size", "96x32",
            "--json", *SMALL]
    first = run_cli(capsys, args)
    assert first.code == 0, first.err
    assert json.loads(first.out)["size"] == "96x32"
    assert cv2.imread(str(next((tmp_path / "pano" / "std_cam").iterdir()))).shape == (32, 96, 3)
    config = json.loads((tmp_path / "pano" / "groundtruth" / "frames.manifest.json").read_text())["config"]
    assert config["projection"] == "panoramic" and config["panorama_width"] == 96
    assert json.loads(run_cli(capsys, args).out)["skipped"] is True


def test_perspective_manifest_keeps_its_keys(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A perspective sequence's manifest holds no panorama key, so sequences rendered before them stay fresh."""
    result = run_cli(capsys, ["simulate", "-o", tmp_path / "seq", "--frames", "3", "--size", "32x24", *SMALL])
    assert result.code == 0, result.err
    config = json.loads((tmp_path / "seq" / "groundtruth" / "frames.manifest.json").read_text())["config"]
    assert not {"projection", "panorama_width", "panorama_height", "panorama_vfov_deg"} & set(config)
    assert config["width"] == 32
