import pytest
import torch

from vtslam_cli.core.appearance.training import HeadKind
from vtslam_cli.errors import ShapeError
from vtslam_cli.models.heads import AutoEncoderHead, CnnHead, DescriptorNet, build_head, head_loss


def batch(b: int = 4, d: int = 16, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    features = torch.rand(b, d, generator=g)
    labels = torch.arange(b) % 3
    thumbs = torch.rand(b, 3, 16, 24, generator=g)
    return features, labels, thumbs


class TestShapes:
    @pytest.mark.parametrize("kind", list(HeadKind))
    def test_pooled_features(self, kind: HeadKind) -> None:
        head = build_head(kind, 16, 3, descriptor_dim=1024, recon_size=(16, 24))
        logits, latent = head(torch.rand(5, 16))
        assert logits.shape == (5, 3) and latent.shape == (5, 1024)
        assert bool((latent >= 0).all())  # the ReLU layer

    def test_feature_map_is_pooled(self) -> None:
        torch.manual_seed(0)
        head = CnnHead(8, 2, descriptor_dim=32).eval()
        fmap = torch.rand(2, 8, 3, 5)
        assert torch.allclose(head.descriptor(fmap), head.descriptor(fmap.mean(dim=(2, 3))))

    def test_cnn_layers(self) -> None:
        head = CnnHead(1280, 7)
        assert head.dropout.p == 0.5
        assert (head.embed.in_features, head.embed.out_features) == (1280, 1024)
        assert (head.classifier.in_features, head.classifier.out_features) == (1024, 7)

    def test_reconstruction_shape_and_range(self) -> None:
        head = AutoEncoderHead(16, 3, descriptor_dim=64, recon_size=(16, 24))
        recon = head.reconstruct(torch.rand(2, 64))
        assert recon.shape == (2, 3, 16, 24) and bool(((recon >= 0) & (recon <= 1)).all())
        kinds = {type(m) for m in head.decoder}
        assert torch.nn.ConvTranspose2d in kinds and torch.nn.BatchNorm2d in kinds

    def test_bad_sizes(self) -> None:
        with pytest.raises(ShapeError):
            AutoEncoderHead(16, 3, recon_size=(20, 24))
        with pytest.raises(ShapeError):
            CnnHead(16, 1)


class TestLoss:
    def test_autoencoder_gradient_reaches_the_decoder(self) -> None:
        torch.manual_seed(0)
        head = AutoEncoderHead(16, 3, descriptor_dim=32, recon_size=(16, 24))
        features, labels, thumbs = batch()
        loss = head_loss(head, features, labels, thumbs, recon_weight=1.0)
        loss.total.backward()
        assert loss.reconstruction > 0
        assert float(loss.total.detach()) == pytest.approx(loss.cross_entropy + loss.reconstruction, rel=1e-5)
        decoder_grads = [p.grad for p in [*head.project.parameters(), *head.decoder.parameters()]]
        assert all(g is not None and float(g.abs().sum()) > 0 for g in decoder_grads)

    def test_reconstruction_weight_scales_the_term(self) -> None:
        features, labels, thumbs = batch()
        torch.manual_seed(0)
        head = AutoEncoderHead(16, 3, descriptor_dim=32, recon_size=(16, 24)).eval()
        light = head_loss(head, features, labels, thumbs, recon_weight=0.5)
        heavy = head_loss(head, features, labels, thumbs, recon_weight=2.0)
        assert float((heavy.total - light.total).detach()) == pytest.approx(1.5 * light.reconstruction, rel=1e-4)

    def test_cnn_loss_is_cross_entropy_only(self) -> None:
        torch.manual_seed(0)
        head = CnnHead(16, 3, descriptor_dim=32)
        features, labels, _ = batch()
        loss = head_loss(head, features, labels)
        assert loss.reconstruction == 0.0 and float(loss.total.detach()) == pytest.approx(loss.cross_entropy)

    def test_autoencoder_needs_thumbnails(self) -> None:
        head = AutoEncoderHead(16, 3, descriptor_dim=32, recon_size=(16, 24))
        features, labels, thumbs = batch()
        with pytest.raises(ShapeError, match="thumbnails"):
            head_loss(head, features, labels, None)
        with pytest.raises(ShapeError, match=r"\(4, 3, 16, 24\)"):
            head_loss(head, features, labels, thumbs[:, :, :8])


def test_descriptor_net_unit_norm() -> None:
    torch.manual_seed(0)
    backbone = torch.nn.Sequential(torch.nn.Conv2d(3, 8, 3), torch.nn.AdaptiveAvgPool2d(1), torch.nn.Flatten())
    net = DescriptorNet(backbone, CnnHead(8, 3, descriptor_dim=1024)).eval()
    out = net(torch.rand(3, 3, 12, 16))
    assert out.shape == (3, 1024)
    assert torch.allclose(out.norm(dim=1), torch.ones(3), atol=1e-5)
