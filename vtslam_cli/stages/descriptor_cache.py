"""Descriptors of a rendered sequence's images, kept for every later run that reads the same images.

A render's images do not depend on its odometry: ``simulate`` redraws only ``odom.tdf`` when nothing
else changed. So the odometry levels and draws of one recording, condition and camera in a suite share
one render, and each run's embed step would encode the very same images again (embedding is most of a
run's time). :class:`DescriptorCache` keeps what the first such run's embed step wrote, keyed by the
render's images and the encoder's identity, and hands it to the later runs' embed step as its block
source (:data:`vtslam_cli.stages.embed.BlockSource`). What those runs write is what encoding would have
written: the same rows, the same manifests.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vtslam_cli.core.appearance.embed import EmbedConfig
from vtslam_cli.errors import ArtefactError
from vtslam_cli.io.artefacts import is_fresh, json_sha256, read_arrays, write_arrays
from vtslam_cli.io.descriptors import read_descriptors
from vtslam_cli.io.encoder_files import encoder_identity
from vtslam_cli.io.frames_table import read_frames
from vtslam_cli.stages.embed import BlockSource

__all__ = ["DescriptorCache"]

_ARTEFACT = "render-descriptors"
_SCHEMA_VERSION = 1
_BLOCK_ROWS = 256  # rows handed to the embed step at a time (it checkpoints in chunks of its own)


@dataclasses.dataclass(frozen=True)
class DescriptorCache:
    """The kept descriptors of one render under one encoder: ``path`` and what they were made from."""

    path: Path
    config: dict[str, Any]  # {"render": the render's cache key, "encoder": the encoder's identity}

    @classmethod
    def of_render(cls, cache_dir: Path, render_key: str, embed: EmbedConfig) -> DescriptorCache:
        """The cache entry of the render keyed ``render_key`` under the ``embed`` section's encoder."""
        config = {"render": render_key, "encoder": encoder_identity(embed.encoder, short_side_px=embed.short_side_px)}
        return cls(Path(cache_dir) / "descriptors" / f"{json_sha256(config)[:16]}.npz", config)

    def _fresh(self) -> bool:
        return is_fresh(self.path, self.config, {}, _SCHEMA_VERSION)

    def source(self) -> tuple[BlockSource, int] | None:
        """The embed block source serving the kept rows and their dimension; None when nothing is kept here."""
        if not self._fresh():
            return None
        arrays, _ = read_arrays(self.path, _ARTEFACT, _SCHEMA_VERSION)
        names, descriptors = arrays.get("image"), arrays.get("descriptors")
        if names is None or descriptors is None or descriptors.ndim != 2 or len(names) != len(descriptors):
            raise ArtefactError(f"{self.path}: needs arrays 'image' (N,) and 'descriptors' (N, D); delete it")
        row = {str(name): i for i, name in enumerate(names.tolist())}

        def serve(paths: Sequence[str]) -> Iterator[np.ndarray]:
            missing = next((p for p in paths if Path(p).name not in row), None)
            if missing is not None:
                raise ArtefactError(f"{self.path}: holds no descriptor of {missing}; delete it to embed anew")
            for start in range(0, len(paths), _BLOCK_ROWS):
                yield descriptors[[row[Path(p).name] for p in paths[start:start + _BLOCK_ROWS]]]

        return serve, int(descriptors.shape[1])

    def keep(self, run_dir: Path) -> None:
        """Keep ``run_dir``'s descriptors (with its frames' image names) unless this entry already holds them."""
        if self._fresh():
            return
        frames, _ = read_frames(run_dir)
        found = read_descriptors(run_dir)
        names = np.array([Path(str(frames.image_path[f])).name for f in found.frame.tolist()])
        write_arrays(self.path, {"image": names, "descriptors": found.descriptors}, artefact=_ARTEFACT,
                     schema_version=_SCHEMA_VERSION, stage="suite", config=self.config, inputs={})
