import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.support.synthetic_rooms import make_labelled_sequence, tiny_backbone
from vtslam_cli.core.appearance.training import HeadKind, TrainConfig
from vtslam_cli.errors import InputError
from vtslam_cli.io.artefacts import read_manifest, read_table
from vtslam_cli.io.schemas import TRAIN_CONFUSION, TRAIN_EPOCHS, TRAIN_PREDICTIONS, TRAINED_MODEL
from vtslam_cli.stages import train as train_stage


@pytest.fixture(scope="module")
def rooms(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("train-stage")
    paths = {f"seq{i}": make_labelled_sequence(root / f"seq{i}", seed=i) for i in range(1, 4)}
    paths["dim"] = make_labelled_sequence(root / "dim", seed=9, gain=0.8)  # another lighting condition
    paths["backbone"] = tiny_backbone(root / "tiny.pt")
    return paths


def conf_for(rooms: dict[str, Path], **changes: object) -> TrainConfig:
    base = TrainConfig(backbone=f"torchscript:{rooms['backbone']}", frozen_backbone=True, input_short_side_px=12,
                       epochs=15, batch_size=8, lr_head=1e-2, descriptor_dim=32, recon_size=(8, 8))
    return dataclasses.replace(base, **changes)


def test_frozen_autoencoder_end_to_end(tmp_path: Path, rooms: dict[str, Path]) -> None:
    conf = conf_for(rooms, head=HeadKind.AUTOENCODER)
    out = tmp_path / "model"
    result = train_stage.run(conf, [rooms["seq1"], rooms["seq2"]], out, val=[rooms["seq3"]], test=[rooms["dim"]])
    assert not result.skipped
    summary = result.summary
    assert summary.classes == ["1PO", "CR", "KT"] and summary.input_size == [12, 16]
    assert summary.sequences == {"train": ["seq1", "seq2"], "val": ["seq3"], "test": ["dim"]}
    assert summary.frames == {"train": 60, "val": 30, "test": 30}
    assert summary.test_accuracy >= 0.9, summary
    assert summary.test_accuracy_by_sequence == {"dim": summary.test_accuracy}

    manifest = read_manifest(TRAINED_MODEL.path(out), TRAINED_MODEL.name, TRAINED_MODEL.schema_version)
    extra = manifest.extra
    assert extra["encoder"] == "trained" and extra["backbone"] == conf.backbone
    assert extra["input_size"] == [12, 16] and extra["dim"] == 32 and extra["classes"] == ["1PO", "CR", "KT"]
    assert len(extra["mean"]) == 3 and len(extra["std"]) == 3
    assert extra["metrics"]["test_accuracy"] == summary.test_accuracy

    epochs, _ = read_table(out / "epochs.parquet", TRAIN_EPOCHS.name, TRAIN_EPOCHS.schema_version)
    assert epochs.num_rows == 15 and sum(epochs.column("kept").to_pylist()) == 1
    assert min(epochs.column("train_reconstruction").to_pylist()) > 0
    predictions, _ = read_table(out / "predictions.parquet", TRAIN_PREDICTIONS.name, TRAIN_PREDICTIONS.schema_version)
    assert predictions.num_rows == 30 and set(predictions.column("sequence").to_pylist()) == {"dim"}
    assert np.mean(predictions.column("correct").to_pylist()) == pytest.approx(summary.test_accuracy)
    confusion, _ = read_table(out / "confusion.parquet", TRAIN_CONFUSION.name, TRAIN_CONFUSION.schema_version)
    assert confusion.num_rows == 9 and sum(confusion.column("count").to_pylist()) == 30

    model = torch.jit.load(str(out / "model.pt"))
    descriptors = model(torch.randn(4, 3, 12, 16))
    assert descriptors.shape == (4, 32) and torch.allclose(descriptors.norm(dim=1), torch.ones(4), atol=1e-5)

    (cache,) = (out / "features").glob("seq1-*.npz")
    stamp = cache.stat().st_mtime_ns
    again = train_stage.run(conf, [rooms["seq1"], rooms["seq2"]], out, val=[rooms["seq3"]], test=[rooms["dim"]])
    assert again.skipped and again.summary == summary
    changed = train_stage.run(dataclasses.replace(conf, epochs=3), [rooms["seq1"], rooms["seq2"]], out,
                              val=[rooms["seq3"]], test=[rooms["dim"]])
    assert not changed.skipped and changed.summary.epochs == 3
    assert cache.stat().st_mtime_ns == stamp  # the backbone features were reused


def test_shared_feature_cache(tmp_path: Path, rooms: dict[str, Path]) -> None:
    conf = conf_for(rooms, epochs=2, feature_cache_dir=str(tmp_path / "cache"))
    sets = {"val": [rooms["seq2"]], "test": [rooms["seq3"]]}
    train_stage.run(conf, [rooms["seq1"]], tmp_path / "cnn", **sets)
    stamps = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "cache").glob("*.npz")}
    assert len(stamps) == 3 and not (tmp_path / "cnn" / "features").exists()
    train_stage.run(dataclasses.replace(conf, head=HeadKind.AUTOENCODER), [rooms["seq1"]], tmp_path / "ae", **sets)
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "cache").glob("*.npz")} == stamps
    train_stage.run(dataclasses.replace(conf, input_short_side_px=8), [rooms["seq1"]], tmp_path / "small", **sets)
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 6  # another input size, other features


def test_seeded_runs_are_identical(tmp_path: Path, rooms: dict[str, Path]) -> None:
    conf = conf_for(rooms, epochs=4)
    outs = [train_stage.run(conf, [rooms["seq1"]], tmp_path / f"m{k}", val=[rooms["seq2"]], test=[rooms["seq3"]])
            for k in range(2)]
    batch = torch.randn(3, 3, 12, 16, generator=torch.Generator().manual_seed(1))
    a, b = (torch.jit.load(str(o.model_path))(batch) for o in outs)
    assert torch.equal(a, b)
    assert outs[0].summary.test_accuracy == outs[1].summary.test_accuracy


def test_another_backbone_file_retrains(tmp_path: Path, rooms: dict[str, Path]) -> None:
    backbone = shutil.copy(rooms["backbone"], tmp_path / "backbone.pt")
    conf = conf_for(rooms, epochs=2, backbone=f"torchscript:{backbone}")
    sets = {"val": [rooms["seq2"]], "test": [rooms["seq3"]]}
    assert not train_stage.run(conf, [rooms["seq1"]], tmp_path / "m", **sets).skipped
    assert train_stage.run(conf, [rooms["seq1"]], tmp_path / "m", **sets).skipped
    torch.manual_seed(7)
    torch.jit.script(torch.nn.Sequential(torch.nn.Conv2d(3, 4, 3), torch.nn.AdaptiveAvgPool2d(1),
                                         torch.nn.Flatten())).save(str(backbone))
    assert not train_stage.run(conf, [rooms["seq1"]], tmp_path / "m", **sets).skipped


def test_fine_tuned_cnn(tmp_path: Path, rooms: dict[str, Path]) -> None:
    conf = conf_for(rooms, frozen_backbone=False, epochs=3)
    result = train_stage.run(conf, [rooms["seq1"]], tmp_path / "m", val=[rooms["seq2"]], test=[rooms["seq3"]])
    assert not (tmp_path / "m" / "features").exists()
    assert result.summary.head == "cnn" and not result.summary.frozen_backbone
    assert result.model_path.is_file()


def test_split_from_config_names(tmp_path: Path, rooms: dict[str, Path]) -> None:
    conf = conf_for(rooms, epochs=2, val_sequences=("seq2",), test_sequences=("seq3",))
    result = train_stage.run(conf, [rooms["seq1"], rooms["seq2"], rooms["seq3"]], tmp_path / "m", test=[rooms["dim"]])
    summary = result.summary
    assert summary.sequences == {"train": ["seq1"], "val": ["seq2"], "test": ["seq3", "dim"]}
    assert set(summary.test_accuracy_by_sequence) == {"seq3", "dim"}
    assert np.mean(list(summary.test_accuracy_by_sequence.values())) == pytest.approx(summary.test_accuracy)


class TestRefused:
    def run(self, conf: TrainConfig, out: Path, train: list[Path], val: list[Path], test: list[Path]) -> None:
        with pytest.raises(InputError) as info:
            train_stage.run(conf, train, out, val=val, test=test)
        assert not out.exists(), "nothing may be written"
        self.message = str(info.value)

    def test_one_sequence_in_two_sets(self, tmp_path: Path, rooms: dict[str, Path]) -> None:
        self.run(conf_for(rooms), tmp_path / "m", [rooms["seq1"]], [rooms["seq2"]], [rooms["seq1"]])
        assert "both the train and the test set" in self.message

    def test_a_copy_under_another_name(self, tmp_path: Path, rooms: dict[str, Path]) -> None:
        copy = shutil.copytree(rooms["seq1"], tmp_path / "seq1-copy")
        self.run(conf_for(rooms), tmp_path / "m", [rooms["seq1"]], [copy], [rooms["seq3"]])
        assert "same content" in self.message

    def test_flag_contradicts_config(self, tmp_path: Path, rooms: dict[str, Path]) -> None:
        conf = conf_for(rooms, test_sequences=("seq2",))
        self.run(conf, tmp_path / "m", [rooms["seq1"]], [rooms["seq2"]], [rooms["seq3"]])
        assert "--val" in self.message

    def test_config_names_an_absent_folder(self, tmp_path: Path, rooms: dict[str, Path]) -> None:
        conf = conf_for(rooms, val_sequences=("nowhere",))
        self.run(conf, tmp_path / "m", [rooms["seq1"]], [rooms["seq2"]], [rooms["seq3"]])
        assert "nowhere" in self.message

    def test_no_test_sequence(self, tmp_path: Path, rooms: dict[str, Path]) -> None:
        self.run(conf_for(rooms), tmp_path / "m", [rooms["seq1"]], [rooms["seq2"]], [])
        assert "no test sequence" in self.message

    def test_one_class(self, tmp_path: Path, rooms: dict[str, Path]) -> None:
        single = make_labelled_sequence(tmp_path / "single", seed=5, categories=("CR",))
        self.run(conf_for(rooms), tmp_path / "m", [single], [rooms["seq2"]], [rooms["seq3"]])
        assert "at least two" in self.message

    def test_missing_folder(self, tmp_path: Path, rooms: dict[str, Path]) -> None:
        self.run(conf_for(rooms), tmp_path / "m", [tmp_path / "absent"], [rooms["seq2"]], [rooms["seq3"]])
        assert "not found" in self.message


def test_trained_dir_is_an_encoder(tmp_path: Path, rooms: dict[str, Path]) -> None:
    from vtslam_cli.io.encoder_files import load_encoder

    conf = conf_for(rooms, epochs=2, descriptor_dim=1024)
    result = train_stage.run(conf, [rooms["seq1"]], tmp_path / "m", val=[rooms["seq2"]], test=[rooms["seq3"]])
    encoder = load_encoder(f"trained:{result.model_dir}")
    assert encoder.dim == 1024
    import cv2

    from vtslam_cli.io.datasets import read_dataset

    frames = read_dataset(rooms["seq3"])
    batch = np.stack([encoder.preprocess(cv2.imread(str(p))) for p in frames.image_path[:5]])
    descriptors = encoder.forward(batch)
    assert descriptors.shape == (5, 1024)
    assert np.allclose(np.linalg.norm(descriptors, axis=1), 1.0, atol=1e-5)


def test_a_training_the_memory_cannot_hold_is_refused_before_it_starts(
    tmp_path: Path, rooms: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    from vtslam_cli.io import resources

    monkeypatch.setattr(resources, "available_memory_bytes", lambda: 512 * 1024**2)
    conf = conf_for(rooms, frozen_backbone=False, micro_batch_size=4)
    with pytest.raises(InputError, match=r"vtslam train \(fine-tuning, micro-batches of 4, 16x12 px\) needs about "
                                         r"1\.0 GB of memory and this machine has 0\.5 GB free; lower"):
        train_stage.run(conf, [rooms["seq1"]], tmp_path / "m", val=[rooms["seq2"]], test=[rooms["seq3"]])
    assert not (tmp_path / "m").exists()


def test_memory_estimate_is_bounded_by_the_micro_batch_not_the_batch() -> None:
    from vtslam_cli.core.appearance.training import peak_memory_bytes

    fine = TrainConfig(frozen_backbone=False)
    estimate = peak_memory_bytes(fine, (224, 299), 900)
    assert estimate == peak_memory_bytes(dataclasses.replace(fine, batch_size=4096), (224, 299), 900)
    assert 2.0 < estimate / 1024**3 < 4.0  # bench: 2.69 GB measured
    assert peak_memory_bytes(dataclasses.replace(fine, micro_batch_size=128), (224, 299), 900) > 12 * 1024**3
    assert peak_memory_bytes(TrainConfig(), (224, 299), 900) < estimate
