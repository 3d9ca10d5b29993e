import json
from pathlib import Path

import pytest

from tests.support.helpers import run_cli
from tests.support.synthetic_rooms import make_labelled_sequence, tiny_backbone


@pytest.fixture(scope="module")
def rooms(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("train-cli")
    paths = {f"seq{i}": make_labelled_sequence(root / f"seq{i}", seed=i) for i in range(1, 4)}
    paths["backbone"] = tiny_backbone(root / "tiny.pt")
    return paths


def args(rooms: dict[str, Path], out: Path, *extra: str) -> list[str]:
    return ["train", rooms["seq1"], "--val", rooms["seq2"], "--test", rooms["seq3"], "-o", out,
            "--backbone", f"torchscript:{rooms['backbone']}", "--frozen-backbone", "--epochs", "10",
            "--set", "train.input_short_side_px=12", "--set", "train.batch_size=8", "--set", "train.lr_head=0.01",
            "--set", "train.descriptor_dim=64", *extra]


def test_train_json_then_skip(tmp_path: Path, capsys: pytest.CaptureFixture[str], rooms: dict[str, Path]) -> None:
    out = tmp_path / "model"
    first = run_cli(capsys, args(rooms, out, "--head", "autoencoder", "--json"))
    assert first.code == 0, first.err
    payload = json.loads(first.out)
    assert payload["skipped"] is False and payload["head"] == "autoencoder" and payload["frozen_backbone"]
    assert payload["classes"] == ["1PO", "CR", "KT"] and payload["dim"] == 64
    assert payload["test_accuracy"] >= 0.9
    assert payload["encoder"] == f"trained:{out}"
    for name in ("model.pt", "model.manifest.json", "epochs.parquet", "confusion.parquet", "predictions.parquet",
                 "learning_curve.png", "confusion.png"):
        assert (out / name).is_file(), name
    second = run_cli(capsys, args(rooms, out, "--head", "autoencoder", "--json"))
    assert json.loads(second.out)["skipped"] is True
    (out / "confusion.png").unlink()
    third = run_cli(capsys, args(rooms, out, "--head", "autoencoder"))
    assert third.code == 0 and "up to date" in third.out and "test recall per category" in third.out
    assert (out / "confusion.png").is_file()


@pytest.mark.parametrize("case", ["leak", "no-test", "missing", "bad-head", "bad-key", "bad-backbone"])
def test_bad_input_one_line_exit_2_nothing_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], rooms: dict[str, Path], case: str
) -> None:
    out = tmp_path / "model"
    argv = args(rooms, out)
    if case == "leak":
        argv += ["--test", str(rooms["seq1"])]
    elif case == "no-test":
        argv = [a for a in argv if a != str(rooms["seq3"]) and a != "--test"]
    elif case == "missing":
        argv[1] = tmp_path / "absent"
    elif case == "bad-head":
        argv += ["--head", "transformer"]
    elif case == "bad-key":
        argv += ["--set", "train.learning_rate=0.1"]
    elif case == "bad-backbone":
        argv += ["--backbone", f"torchscript:{tmp_path / 'absent.pt'}"]
    result = run_cli(capsys, argv)
    assert result.code == 2, result.err
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("vtslam: error:"), result.err
    assert not out.exists() or list(out.iterdir()) == []


def test_help(capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, ["train", "--help"])
    assert result.code == 0 and "--frozen-backbone" in result.out and "--val" in result.out


@pytest.mark.parametrize(("flag", "frozen"), [(None, True), ("--fine-tune", False)])
def test_the_backbone_is_frozen_unless_fine_tuning_is_asked_for(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], rooms: dict[str, Path], flag: str | None, frozen: bool
) -> None:
    given = [a for a in args(rooms, tmp_path / "model", "--json", "--epochs", "2") if a != "--frozen-backbone"]
    result = run_cli(capsys, [*given, *([flag] if flag else [])])
    assert result.code == 0, result.err
    assert json.loads(result.out)["frozen_backbone"] is frozen


def test_a_flag_beats_set_as_in_every_other_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--epochs 3 --set train.epochs=7`` trains 3 epochs: flags are applied after ``--set``, as embed, vpr,
    build-graph and label apply theirs."""
    from vtslam_cli.errors import InputError
    from vtslam_cli.stages import train as train_stage

    seen = {}

    def capture(conf: object, *args: object, **kwargs: object) -> None:
        seen["conf"] = conf
        raise InputError("stopped after the configuration")

    monkeypatch.setattr(train_stage, "run", capture)
    result = run_cli(capsys, ["train", tmp_path, "-o", tmp_path / "model", "--epochs", "3",
                              "--set", "train.epochs=7", "--head", "cnn", "--set", "train.head=autoencoder"])
    assert result.code == 2 and "stopped after the configuration" in result.err
    assert seen["conf"].epochs == 3 and seen["conf"].head.value == "cnn"
