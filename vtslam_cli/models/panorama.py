"""A rotation-invariant descriptor of 360° panoramas: EfficientNet-Lite0 with circular width padding,
pooled over horizontal bands.

Turning a panoramic camera on the spot shifts its image's columns circularly. Two changes make
the network's descriptor ignore that shift:

* every padded convolution wraps around horizontally (the left edge continues the right one) and
  pads with zeros only vertically, so the feature map shifts with the image and has no seam;
* the feature map is pooled over horizontal bands (a pyramid of 1, 2, 3 … bands, full width), each
  band by its mean over the columns and the magnitudes of its first few circular harmonics along
  them (a Fourier signature, as for omnidirectional images in Menegatti et al., 2004): magnitudes
  do not change under a circular shift, and the harmonics keep some of the layout a mean loses.

A shift by a multiple of the network's stride (32 px) leaves the descriptor unchanged to float
rounding; other shifts change it slightly (the network is not exactly shift-equivariant between strides).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["BandPool", "CircularConv2d", "band_pool_dim", "circular_width"]


class CircularConv2d(nn.Module):
    """A convolution with "same" padding that wraps around in width and pads zeros in height.

    Takes over the weights of ``conv``. ``tf_same``: TensorFlow's "same" padding (the extra pixel of
    an even total on the bottom/right, as ``Conv2dDynamicSamePadding``); otherwise the symmetric
    ``conv.padding``.
    """

    def __init__(self, conv: nn.Conv2d, *, tf_same: bool) -> None:
        super().__init__()
        self.weight = conv.weight
        self.bias = conv.bias
        self.stride = (int(conv.stride[0]), int(conv.stride[1]))
        self.dilation = (int(conv.dilation[0]), int(conv.dilation[1]))
        self.groups = conv.groups
        self.tf_same = tf_same
        self.padding = (0, 0) if tf_same else (int(conv.padding[0]), int(conv.padding[1]))

    def _pads(self, ih: int, iw: int) -> tuple[int, int, int, int]:
        """(left, right, top, bottom) pixels of padding for an (ih, iw) input."""
        kh, kw = self.weight.shape[-2:]
        if not self.tf_same:
            ph, pw = self.padding
            return pw, pw, ph, ph
        sh, sw = self.stride
        pad_h = max((math.ceil(ih / sh) - 1) * sh + (kh - 1) * self.dilation[0] + 1 - ih, 0)
        pad_w = max((math.ceil(iw / sw) - 1) * sw + (kw - 1) * self.dilation[1] + 1 - iw, 0)
        return pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        left, right, top, bottom = self._pads(x.shape[-2], x.shape[-1])
        if top or bottom:
            x = F.pad(x, (0, 0, top, bottom))
        if left or right:
            x = torch.cat([x[..., x.shape[-1] - left :], x, x[..., :right]], dim=-1)
        return F.conv2d(x, self.weight, self.bias, self.stride, 0, self.dilation, self.groups)


def _needs_padding(conv: nn.Conv2d) -> bool:
    return any(k > 1 for k in conv.kernel_size) or any(s > 1 for s in conv.stride)


def circular_width(module: nn.Module) -> nn.Module:
    """A copy of ``module`` whose padded convolutions wrap around in width (:class:`CircularConv2d`).

    Convolutions whose class pads at run time (``…SamePadding``) keep TensorFlow's "same" rule;
    plain ``nn.Conv2d`` keep their symmetric padding. 1×1 stride-1 convolutions need none and stay.
    """
    out = copy.deepcopy(module).eval()
    for parent in list(out.modules()):
        for name, child in list(parent.named_children()):
            if isinstance(child, nn.Conv2d) and _needs_padding(child):
                tf_same = type(child) is not nn.Conv2d and "SamePadding" in type(child).__name__
                setattr(parent, name, CircularConv2d(child, tf_same=tf_same))
    return out


def band_pool_dim(channels: int, levels: Sequence[int], harmonics: int) -> int:
    """Length of a :class:`BandPool` vector: channels × bands × (1 + harmonics)."""
    return channels * sum(int(level) for level in levels) * (1 + int(harmonics))


class BandPool(nn.Module):
    """(B, C, H, W) → (B, D) rotation-invariant pooled features, D = :func:`band_pool_dim`.

    For every level L, the rows split into L bands (as ``adaptive_avg_pool2d`` splits them); each
    band's (C, W) row profile gives its column mean and the magnitudes of its harmonics 1 … K along
    the width (each divided by W). Every (band, harmonic) cell of C values is L2-normalised, so each
    carries the same weight; the whole vector is not (the encoder normalises it).
    """

    def __init__(self, levels: Sequence[int] = (1, 2, 3), harmonics: int = 0) -> None:
        super().__init__()
        self.levels = [int(level) for level in levels]
        self.harmonics = int(harmonics)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        width = x.shape[-1]
        parts = []
        for level in self.levels:
            bands = F.adaptive_avg_pool2d(x, (level, width))  # (B, C, L, W)
            spectrum = torch.fft.rfft(bands, dim=-1).abs() / width  # (B, C, L, W//2 + 1)
            keep = min(self.harmonics + 1, spectrum.shape[-1])
            # the mean keeps its sign (features are signed); harmonics 1 … K their magnitude
            cells = torch.cat([bands.mean(dim=-1, keepdim=True), spectrum[..., 1:keep]], dim=-1)
            if keep < self.harmonics + 1:  # a feature map narrower than the harmonics asked for
                cells = F.pad(cells, (0, self.harmonics + 1 - keep))
            cells = cells.permute(0, 2, 3, 1).flatten(1, 2)  # (B, L·(K+1), C)
            parts.append(F.normalize(cells, dim=2, eps=1e-12).flatten(1))
        return torch.cat(parts, dim=1)
