"""Small image datasets for the encoder, embed and VPR tests: textured synthetic images, tiny TorchScript nets."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from tests.support.datasets import cold_name
from vtslam_cli.io.artefacts import file_sha256


def textured_image(seed: int, size_hw: tuple[int, int] = (48, 64)) -> np.ndarray:
    """(H, W, 3) uint8 BGR: smooth random colour blobs, distinct per seed, deterministic."""
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, size=(4, 5, 3), dtype=np.uint8)
    return cv2.resize(small, (size_hw[1], size_hw[0]), interpolation=cv2.INTER_CUBIC)


def make_image_cold(root: Path, n: int = 7, *, size_hw: tuple[int, int] = (48, 64), sizes: dict[int, tuple[int, int]]
                    | None = None) -> Path:
    """A COLD folder of ``n`` textured frames (``sizes`` overrides the size of some frames) with places.lst."""
    cam = root / "std_cam"
    cam.mkdir(parents=True)
    lines = []
    for i in range(n):
        name = cold_name(1000.0 + 0.2 * i, 0.1 * i, 0.0, 0.0)
        cv2.imwrite(str(cam / name), textured_image(i, (sizes or {}).get(i, size_hw)))
        lines.append(f"{name} {'CR-A' if i < n // 2 else '1PO-A'}")
    (root / "localization").mkdir()
    (root / "localization" / "places.lst").write_text("\n".join(lines) + "\n")
    return root


def make_vpr_dataset(root: Path, n: int = 6) -> Path:
    """A VPR-Bench-style folder: query i is reference i with a little noise; truth ±1 frame."""
    rng = np.random.default_rng(0)
    for split in ("ref", "query"):
        (root / split).mkdir(parents=True)
    for i in range(n):
        image = textured_image(100 + i)
        noisy = np.clip(image.astype(np.int16) + rng.integers(-6, 7, image.shape), 0, 255).astype(np.uint8)
        cv2.imwrite(str(root / "ref" / f"{i:07d}.jpg"), image)
        cv2.imwrite(str(root / "query" / f"{i:07d}.jpg"), noisy)
    truth = {str(i): [j for j in (i - 1, i, i + 1) if 0 <= j < n] for i in range(n)}
    (root / "ground_truth.json").write_text(json.dumps({"query_to_ref_matches": truth}))
    return root


def save_tiny_torchscript(path: Path, dim: int = 8) -> Path:
    """A scripted conv net mapping (B, 3, h, w) to (B, dim) and saved at ``path``."""
    import torch
    from torch import nn

    class Tiny(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.conv = nn.Conv2d(3, dim, 3, stride=2)

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return torch.relu(self.conv(x)).mean(dim=(2, 3)) + 0.01

    torch.manual_seed(0)
    torch.jit.save(torch.jit.script(Tiny().eval()), str(path))
    return path


def make_trained_dir(folder: Path, *, dim: int = 8, input_size: tuple[int, int] = (30, 40)) -> Path:
    """A model folder as vtslam train writes it: model.pt and model.manifest.json."""
    folder.mkdir(parents=True)
    model = save_tiny_torchscript(folder / "model.pt", dim=dim)
    manifest = {
        "artefact": "trained_model", "schema_version": 1, "stage": "train", "config": {}, "inputs": {},
        "sha256": file_sha256(model), "extra": {
            "encoder": "trained", "backbone": "efficientnet-lite0", "input_size": list(input_size),
            "mean": [0.485, 0.456, 0.406], "std": [0.229, 0.224, 0.225], "dim": dim, "classes": ["CR", "PO"],
        },
    }
    (folder / "model.manifest.json").write_text(json.dumps(manifest))
    return folder
