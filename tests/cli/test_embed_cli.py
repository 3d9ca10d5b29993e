import json
from pathlib import Path

import pytest

from tests.support.datasets import make_cold
from tests.support.embed_data import make_image_cold
from tests.support.helpers import run_cli

FAST = ["--set", "embed.short_side_px=48", "--set", "embed.checkpoint_frames=2"]


def one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip() and "embed" not in line.split(":")[0].strip()]
    errors = [line for line in lines if line.startswith("vtslam: error:")]
    assert len(errors) == 1 and "Traceback" not in err, err
    return errors[0]


def test_embed_twice_second_skips(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = make_image_cold(tmp_path / "seq", n=5)
    run = tmp_path / "run"
    assert run_cli(capsys, ["frames", seq, "-o", run]).code == 0
    first = run_cli(capsys, ["embed", run, *FAST, "--batch-size", "2", "--workers", "1", "--json"])
    assert first.code == 0, first.err
    payload = json.loads(first.out)
    assert payload["frames"] == 5 and payload["dim"] == 2688 and payload["skipped"] is False
    assert payload["encoder"].startswith("efficientnet-lite0-spp@") and payload["frames_per_s"] > 0
    assert (run / "descriptors.npz").is_file() and (run / "descriptors.manifest.json").is_file()
    second = run_cli(capsys, ["embed", run, *FAST, "--json"])
    assert json.loads(second.out)["skipped"] is True
    table = run_cli(capsys, ["embed", run, *FAST])
    assert table.code == 0 and "up to date" in table.out


def test_corrupt_image_exit_2_one_line_nothing_written(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = make_image_cold(tmp_path / "seq", n=5)
    run = tmp_path / "run"
    assert run_cli(capsys, ["frames", seq, "-o", run]).code == 0
    bad = sorted((seq / "std_cam").iterdir())[2]
    bad.write_bytes(b"\xff\xd8\xff\xe0 truncated")
    result = run_cli(capsys, ["embed", run, *FAST])
    assert result.code == 2
    assert bad.name in one_error_line(result.err)
    assert not (run / "descriptors.npz").exists() and not (run / "descriptors.manifest.json").exists()


@pytest.mark.parametrize("case", ["no-images", "no-run", "no-frames", "unknown-encoder", "bad-batch"])
def test_bad_input_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str) -> None:
    run = tmp_path / "run"
    seq = make_cold(tmp_path / "seq")
    if case == "no-images":
        for p in (seq / "std_cam").iterdir():
            p.unlink()
        (seq / "std_cam").rmdir()
    if case == "no-frames":
        run.mkdir()
    elif case != "no-run":
        assert run_cli(capsys, ["frames", seq, "-o", run]).code == 0
    extra = {"unknown-encoder": ["--encoder", "resnet-9000"], "bad-batch": ["--batch-size", "0"]}.get(case, [])
    result = run_cli(capsys, ["embed", run, *FAST, *extra])
    assert result.code == 2
    line = one_error_line(result.err)
    expected = {"no-images": "no images", "no-run": "no such run folder", "no-frames": "frames.parquet",
                "unknown-encoder": "resnet-9000", "bad-batch": "batch_size"}[case]
    assert expected in line
    assert not (run / "descriptors.npz").exists()
