"""Heads trained on a backbone's features to classify room category; their 1024-d layer is the descriptor.

Both heads accept pooled features (B, D) or a feature map (B, D, H, W), which they average-pool first.

* :class:`CnnHead` — the thesis's head: pool → dropout → Linear(→1024) → ReLU → Linear(→classes).
* :class:`AutoEncoderHead` — the same 1024-d latent, plus a decoder of transposed convolutions with
  batch norm that reconstructs the input image at low resolution (``recon_size``, RGB in [0, 1]); the
  loss is cross-entropy plus the reconstruction error. The thesis's "autoencoder" had no
  reconstruction term. We reconstruct the *image*, not the backbone's feature map: the frozen-backbone
  mode caches only pooled features (a thumbnail costs 2 KB a frame, a 7×10×1280 map 350 KB), and the
  image carries the layout and colours that tell two rooms of one category apart — what loop closure
  needs and what cross-entropy alone teaches the latent to forget.
"""

from __future__ import annotations

import dataclasses

import torch
import torch.nn.functional as F
from torch import nn

from vtslam_cli.core.appearance.training import HeadKind
from vtslam_cli.errors import ShapeError

__all__ = ["AutoEncoderHead", "CnnHead", "DescriptorNet", "HeadLoss", "build_head", "head_loss"]


def _pool(x: torch.Tensor) -> torch.Tensor:
    """(B, D) unchanged; (B, D, H, W) → (B, D) by global average pooling."""
    if x.dim() == 4:
        return x.mean(dim=(2, 3))
    return x


class CnnHead(nn.Module):
    """pool → dropout → Linear(in_dim → descriptor_dim) → ReLU → Linear(→ n_classes)."""

    def __init__(self, in_dim: int, n_classes: int, descriptor_dim: int = 1024, dropout: float = 0.5) -> None:
        super().__init__()
        if in_dim < 1 or n_classes < 2 or descriptor_dim < 1:
            raise ShapeError(f"head needs in_dim ≥ 1, n_classes ≥ 2, descriptor_dim ≥ 1; got "
                             f"{in_dim}, {n_classes}, {descriptor_dim}")
        self.dropout = nn.Dropout(dropout)
        self.embed = nn.Linear(in_dim, descriptor_dim)
        self.classifier = nn.Linear(descriptor_dim, n_classes)

    def descriptor(self, features: torch.Tensor) -> torch.Tensor:
        """(B, D) or (B, D, H, W) backbone features → (B, descriptor_dim), non-negative, not normalised."""
        return F.relu(self.embed(self.dropout(_pool(features))))

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns (logits (B, n_classes), descriptor (B, descriptor_dim))."""
        latent = self.descriptor(features)
        return self.classifier(latent), latent


class AutoEncoderHead(CnnHead):
    """The CNN head's latent, a classifier on it, and a decoder reconstructing the image from it.

    The decoder maps the latent to a (64, h/8, w/8) map, then three stride-2 transposed
    convolutions (batch norm and ReLU between them) up to (3, h, w); a sigmoid gives RGB in [0, 1].
    """

    def __init__(
        self,
        in_dim: int,
        n_classes: int,
        descriptor_dim: int = 1024,
        dropout: float = 0.5,
        recon_size: tuple[int, int] = (24, 32),
    ) -> None:
        super().__init__(in_dim, n_classes, descriptor_dim, dropout)
        height, width = recon_size
        if height % 8 or width % 8 or height < 8 or width < 8:
            raise ShapeError(f"recon_size must be two multiples of 8, got {recon_size}")
        self.recon_size = (height, width)
        self.seed_shape = (64, height // 8, width // 8)
        self.project = nn.Linear(descriptor_dim, 64 * (height // 8) * (width // 8))
        self.decoder = nn.Sequential(
            nn.BatchNorm2d(64),
            nn.ReLU(),
            nn.ConvTranspose2d(64, 32, kernel_size=4, stride=2, padding=1),
            nn.BatchNorm2d(32),
            nn.ReLU(),
            nn.ConvTranspose2d(32, 16, kernel_size=4, stride=2, padding=1),
            nn.BatchNorm2d(16),
            nn.ReLU(),
            nn.ConvTranspose2d(16, 3, kernel_size=4, stride=2, padding=1),
            nn.Sigmoid(),
        )

    def reconstruct(self, latent: torch.Tensor) -> torch.Tensor:
        """(B, descriptor_dim) latent → (B, 3, h, w) RGB in [0, 1]."""
        seed = self.project(latent).view(latent.shape[0], *self.seed_shape)
        return self.decoder(seed)


def build_head(
    kind: HeadKind,
    in_dim: int,
    n_classes: int,
    *,
    descriptor_dim: int = 1024,
    dropout: float = 0.5,
    recon_size: tuple[int, int] = (24, 32),
) -> CnnHead:
    """The head of ``kind`` for ``in_dim``-d backbone features and ``n_classes`` classes."""
    if kind is HeadKind.AUTOENCODER:
        return AutoEncoderHead(in_dim, n_classes, descriptor_dim, dropout, recon_size)
    return CnnHead(in_dim, n_classes, descriptor_dim, dropout)


@dataclasses.dataclass(frozen=True)
class HeadLoss:
    """The loss to minimise and its parts (detached floats for logging)."""

    total: torch.Tensor
    cross_entropy: float
    reconstruction: float
    correct: int


def head_loss(
    head: CnnHead,
    features: torch.Tensor,
    labels: torch.Tensor,
    thumbnails: torch.Tensor | None = None,
    recon_weight: float = 1.0,
) -> HeadLoss:
    """Cross-entropy of the head's logits, plus ``recon_weight`` × MSE of the reconstruction.

    Args:
        head: the head.
        features: (B, D) or (B, D, H, W) backbone features.
        labels: (B,) int64 class indices.
        thumbnails: (B, 3, h, w) float RGB in [0, 1], the reconstruction target; required by an
            :class:`AutoEncoderHead`, ignored by a :class:`CnnHead`.
        recon_weight: weight of the reconstruction term.
    """
    logits, latent = head(features)
    cross_entropy = F.cross_entropy(logits, labels)
    total = cross_entropy
    reconstruction = 0.0
    if isinstance(head, AutoEncoderHead):
        if thumbnails is None:
            raise ShapeError("an AutoEncoder head needs the thumbnails it reconstructs")
        recon = head.reconstruct(latent)
        if recon.shape != thumbnails.shape:
            raise ShapeError(f"thumbnails must be {tuple(recon.shape)}, got {tuple(thumbnails.shape)}")
        error = F.mse_loss(recon, thumbnails)
        total = total + recon_weight * error
        reconstruction = float(error.detach())
    correct = int((logits.detach().argmax(dim=1) == labels).sum())
    return HeadLoss(total, float(cross_entropy.detach()), reconstruction, correct)


class DescriptorNet(nn.Module):
    """Backbone + head descriptor, L2-normalised: what ``model.pt`` holds.

    Input: (B, 3, h, w) float32, RGB, normalised with the manifest's mean and std.
    Output: (B, descriptor_dim) float32, unit L2 norm.
    """

    def __init__(self, backbone: nn.Module, head: CnnHead) -> None:
        super().__init__()
        self.backbone = backbone
        self.head = head

    def forward(self, batch: torch.Tensor) -> torch.Tensor:
        return F.normalize(self.head.descriptor(self.backbone(batch)), dim=1, eps=1e-12)
