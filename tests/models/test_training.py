import dataclasses
import itertools
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from tests.support.synthetic_rooms import make_labelled_sequence, tiny_backbone
from vtslam_cli.core.appearance.training import HeadKind, TrainConfig
from vtslam_cli.errors import InputError, ModelUnavailableError
from vtslam_cli.io.datasets import read_dataset
from vtslam_cli.models.heads import build_head
from vtslam_cli.models.training import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    EpochRecord,
    FeatureData,
    ImageData,
    export_descriptor_net,
    extract_features,
    fit,
    input_size_for,
    load_backbone,
    predict,
    preprocess,
    read_image,
    thumbnail,
)


class TestImages:
    @pytest.mark.parametrize(("hw", "short", "expected"), [((480, 640), 224, (224, 299)), ((120, 160), 12, (12, 16)),
                                                           ((640, 480), 224, (299, 224))])
    def test_input_size_keeps_aspect(self, hw: tuple[int, int], short: int, expected: tuple[int, int]) -> None:
        assert input_size_for(hw, short) == expected

    def test_preprocess_normalises_rgb(self) -> None:
        image = np.zeros((24, 32, 3), np.uint8)
        image[..., 2] = 255  # red in BGR
        out = preprocess(image, (12, 16))
        assert out.shape == (3, 12, 16) and out.dtype == np.float32
        assert out[0].mean() == pytest.approx((1 - IMAGENET_MEAN[0]) / IMAGENET_STD[0], rel=1e-5)
        assert out[2].mean() == pytest.approx(-IMAGENET_MEAN[2] / IMAGENET_STD[2], rel=1e-5)

    def test_thumbnail_is_rgb_uint8(self) -> None:
        image = np.zeros((24, 32, 3), np.uint8)
        image[..., 0] = 200  # blue in BGR
        thumb = thumbnail(image, (8, 16))
        assert thumb.shape == (3, 8, 16) and thumb.dtype == np.uint8 and thumb[2].min() == 200

    def test_unreadable_image_names_the_file(self, tmp_path: Path) -> None:
        bad = tmp_path / "broken.jpeg"
        bad.write_bytes(b"not a jpeg")
        with pytest.raises(InputError, match=r"broken\.jpeg"):
            read_image(bad)


class TestBackbone:
    def test_torchscript_backbone(self, tmp_path: Path) -> None:
        backbone = load_backbone(f"torchscript:{tiny_backbone(tmp_path / 'tiny.pt')}", (12, 16))
        assert backbone.dim == 8 and backbone.identity.startswith("torchscript:")

    def test_missing_file(self, tmp_path: Path) -> None:
        with pytest.raises(InputError, match="no TorchScript file"):
            load_backbone(f"torchscript:{tmp_path / 'absent.pt'}", (12, 16))

    def test_not_torchscript(self, tmp_path: Path) -> None:
        (tmp_path / "junk.pt").write_bytes(b"junk")
        with pytest.raises(InputError, match="not a TorchScript module"):
            load_backbone(f"torchscript:{tmp_path / 'junk.pt'}", (12, 16))

    def test_backbone_must_pool(self, tmp_path: Path) -> None:
        torch.jit.script(torch.nn.Conv2d(3, 4, 3)).save(str(tmp_path / "map.pt"))
        with pytest.raises(ModelUnavailableError, match="pooled"):
            load_backbone(f"torchscript:{tmp_path / 'map.pt'}", (12, 16))


@pytest.fixture(scope="module")
def sequences(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    root = tmp_path_factory.mktemp("rooms")
    backbone = load_backbone(f"torchscript:{tiny_backbone(root / 'tiny.pt')}", (12, 16))
    data = {}
    for name, seed in (("train", 1), ("val", 2)):
        frames = read_dataset(make_labelled_sequence(root / name, seed))
        labels = np.array([{"CR": 0, "1PO": 1, "KT": 2}[c] for c in frames.category])
        data[name] = (frames, labels)
    return {"backbone": backbone, "data": data}


def test_extract_features_matches_one_by_one(sequences: dict) -> None:
    backbone = sequences["backbone"]
    frames, _ = sequences["data"]["train"]
    paths = [str(p) for p in frames.image_path]
    features, thumbs = extract_features(backbone, paths, (12, 16), (8, 8), batch_size=7, workers=2)
    assert features.shape == (len(paths), 8) and thumbs.shape == (len(paths), 3, 8, 8)
    with torch.no_grad():
        one = backbone.module(torch.from_numpy(preprocess(cv2.imread(paths[9]), (12, 16))[None]))
    assert np.allclose(features[9], one.numpy()[0], atol=1e-5)


def _fit(sequences: dict, seed: int, kind: HeadKind) -> tuple[torch.nn.Module, object, FeatureData]:
    backbone = sequences["backbone"]
    conf = TrainConfig(head=kind, epochs=12, batch_size=8, lr_head=1e-2, descriptor_dim=32, recon_size=(8, 8),
                       seed=seed)
    sets = {}
    for name, (frames, labels) in sequences["data"].items():
        feats, thumbs = extract_features(backbone, [str(p) for p in frames.image_path], (12, 16), (8, 8))
        sets[name] = FeatureData(feats, thumbs, labels)
    torch.manual_seed(seed)
    head = build_head(kind, 8, 3, descriptor_dim=32, recon_size=(8, 8))
    return head, fit(head, sets["train"], sets["val"], conf), sets["val"]


def test_fit_learns_and_is_deterministic(sequences: dict) -> None:
    head_a, result_a, val = _fit(sequences, 3, HeadKind.AUTOENCODER)
    head_b, result_b, _ = _fit(sequences, 3, HeadKind.AUTOENCODER)
    assert len(result_a.history) == 12 and 1 <= result_a.kept_epoch <= 12
    assert result_a.history[-1].train_loss < result_a.history[0].train_loss
    assert all(r.train_reconstruction > 0 for r in result_a.history)
    assert max(r.val_accuracy for r in result_a.history) >= 0.9
    assert [_untimed(r) for r in result_a.history] == [_untimed(r) for r in result_b.history]
    for (name, p), q in zip(head_a.state_dict().items(), head_b.state_dict().values(), strict=True):
        assert torch.equal(p, q), name
    probabilities = predict(head_a, val)
    assert probabilities.shape == (len(val), 3) and np.allclose(probabilities.sum(axis=1), 1, atol=1e-5)


def _untimed(record: EpochRecord) -> EpochRecord:
    return dataclasses.replace(record, seconds=0.0)


def test_learning_rate_steps(sequences: dict) -> None:
    backbone = sequences["backbone"]
    frames, labels = sequences["data"]["train"]
    data = ImageData([str(p) for p in frames.image_path], labels, (12, 16), (8, 8), workers=1)
    conf = TrainConfig(epochs=5, batch_size=16, lr_head=1e-2, lr_step_epochs=2, lr_gamma=0.5, descriptor_dim=16)
    head = build_head(HeadKind.CNN, 8, 3, descriptor_dim=16)
    before = [p.detach().clone() for p in backbone.module.parameters()]
    result = fit(head, data, data, conf, backbone=backbone.module)
    assert [r.lr_head for r in result.history] == pytest.approx([1e-2, 1e-2, 5e-3, 5e-3, 2.5e-3])
    after = list(backbone.module.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(before, after, strict=True))  # fine-tuned


def test_export_traces_any_batch_size(tmp_path: Path, sequences: dict) -> None:
    backbone = sequences["backbone"]
    head = build_head(HeadKind.AUTOENCODER, 8, 3, descriptor_dim=32, recon_size=(8, 8)).eval()
    path = tmp_path / "model.pt"
    export_descriptor_net(backbone.module, head, (12, 16), lambda m: torch.jit.save(m, str(path)))
    loaded = torch.jit.load(str(path))
    for b in (1, 5):
        out = loaded(torch.randn(b, 3, 12, 16))
        assert out.shape == (b, 32)
        assert torch.allclose(out.norm(dim=1), torch.ones(b), atol=1e-5)


class TestMicroBatches:
    def test_steps_split_into_micro_batches(self) -> None:
        from vtslam_cli.models.training import micro_batches

        pieces = micro_batches(np.arange(21), batch_size=8, micro_batch_size=3)
        assert [len(p) for p, _, _ in pieces] == [3, 3, 2, 3, 3, 2, 3, 2]
        assert [last for _, _, last in pieces] == [False, False, True, False, False, True, False, True]
        assert np.array_equal(np.concatenate([p for p, _, _ in pieces]), np.arange(21))
        shares = [share for _, share, _ in pieces]
        assert sum(shares[:3]) == pytest.approx(1) and sum(shares[6:]) == pytest.approx(1)

    def test_accumulated_steps_train_as_one_full_batch(self, sequences: dict) -> None:
        backbone = sequences["backbone"]
        frames, labels = sequences["data"]["train"]
        feats, thumbs = extract_features(backbone, [str(p) for p in frames.image_path], (12, 16), (8, 8))
        data = FeatureData(feats, thumbs, labels)
        heads = []
        for micro in (16, 5):
            conf = TrainConfig(epochs=3, batch_size=16, micro_batch_size=micro, lr_head=1e-2, descriptor_dim=16,
                               dropout=0.0, seed=1)
            torch.manual_seed(1)
            head = build_head(HeadKind.CNN, 8, 3, descriptor_dim=16, dropout=0.0)
            fit(head, data, data, conf)
            heads.append(head.state_dict())
        for name, p in heads[0].items():
            assert torch.allclose(p, heads[1][name], atol=1e-5), name

    def test_progress_names_the_epoch_and_the_loss(self, sequences: dict) -> None:
        backbone = sequences["backbone"]
        frames, labels = sequences["data"]["train"]
        feats, thumbs = extract_features(backbone, [str(p) for p in frames.image_path], (12, 16), (8, 8))
        data = FeatureData(feats, thumbs, labels)
        notes: list[tuple[int, int | None, str]] = []
        conf = TrainConfig(epochs=2, batch_size=8, micro_batch_size=4, descriptor_dim=16)
        fit(build_head(HeadKind.CNN, 8, 3, descriptor_dim=16), data, data, conf,
            progress=lambda done, total, note="": notes.append((done, total, note)))
        assert notes[-1][:2] == (2 * 2 * len(data), 2 * 2 * len(data))  # frames of both passes of both epochs
        assert notes[0][2].startswith("epoch 1/2") and "epoch 2/2" in notes[-1][2] and "loss" in notes[-1][2]
        assert all(a[0] <= b[0] for a, b in itertools.pairwise(notes))
