"""Tiny labelled COLD sequences and a tiny TorchScript backbone, for the train stage's tests.

Each room category has its own colour; frames add noise, and a sequence's ``gain`` scales the
brightness like a lighting condition. The backbone is a seeded 3→8 convolution with global pooling,
so training runs in a second without EfficientNet.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

COLOURS_BGR: dict[str, tuple[int, int, int]] = {"CR": (200, 70, 60), "1PO": (60, 190, 70), "KT": (60, 80, 200)}


def make_labelled_sequence(
    root: Path,
    seed: int,
    *,
    gain: float = 1.0,
    frames_per_room: int = 10,
    categories: tuple[str, ...] = ("CR", "1PO", "KT"),
    size_hw: tuple[int, int] = (12, 16),
) -> Path:
    """A COLD folder visiting one room of each category in turn: std_cam/ + localization/places.lst."""
    rng = np.random.default_rng(seed)
    (root / "std_cam").mkdir(parents=True)
    (root / "localization").mkdir()
    lines = []
    t = 1000.0 + seed
    for k, category in enumerate(categories):
        colour = np.array(COLOURS_BGR[category], float) * gain
        for i in range(frames_per_room):
            noise = rng.normal(0, 20, (*size_hw, 3))
            image = np.clip(colour + noise, 0, 255).astype(np.uint8)
            name = f"t{t:.6f}_x{0.1 * i:.6f}_y{float(k):.6f}_a0.000000.jpeg"
            t += 0.2
            cv2.imwrite(str(root / "std_cam" / name), image)
            lines.append(f"{name} {category}-A")
    (root / "localization" / "places.lst").write_text("\n".join(lines) + "\n")
    return root


class _TinyBackbone(torch.nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.conv = torch.nn.Conv2d(3, 8, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.conv(x)).mean(dim=(2, 3))


def tiny_backbone(path: Path) -> Path:
    """Save a seeded (B, 3, h, w) → (B, 8) TorchScript backbone at ``path``."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        torch.jit.script(_TinyBackbone()).save(str(path))
    return path
