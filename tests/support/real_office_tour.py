"""The real office tour (``../shared/data/real-office``) and its by-eye labels (tests/data/real_office_tour.yaml).

The tour chains the keyframes of the loop's paths in driving order (each path's files in name order);
there are no poses, so it is a list of images, not a dataset folder. The labels give the tour index where
a person sees the place change and the place each span shows. The Corridor traversals of
``../shared/data/vpr-corridor`` are read with :func:`vtslam_cli.io.vpr_dataset.read_vpr_dataset`.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np
import yaml

from vtslam_cli.io.vpr_dataset import IMAGE_SUFFIXES

LABELS = Path(__file__).resolve().parent.parent / "data" / "real_office_tour.yaml"
#: Keyframes either side within which a detected boundary matches a labelled one (the issue's ± 2).
TOUR_TOLERANCE = 2


@dataclasses.dataclass(frozen=True)
class Tour:
    """The tour's images in driving order and the labelled place of each."""

    images: list[Path]  # (N,) keyframes in driving order
    path_of: list[str]  # (N,) the topological-map path each keyframe belongs to
    boundaries: np.ndarray  # (B,) int64 tour indices where a person sees the place change
    place: list[str]  # (N,) labelled place of every keyframe (a name; the tour's end revisits its start)
    span: np.ndarray  # (N,) int64 index of the labelled span (visit) each keyframe lies in


def read_tour(root: Path, labels: Path = LABELS) -> Tour:
    """The tour of ``root`` (the real-office folder) with the labels; checks that the labels name its files."""
    spec = yaml.safe_load(labels.read_text(encoding="utf-8"))
    images: list[Path] = []
    path_of: list[str] = []
    for name in spec["paths"]:
        files = sorted(p for p in (root / name).iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        images += files
        path_of += [name] * len(files)
    if len(images) != spec["frames"]:
        raise ValueError(f"{labels}: labels are for {spec['frames']} keyframes, {root} holds {len(images)}")
    starts = [int(s["start"]) for s in spec["spans"]]
    for s in spec["spans"]:
        i = int(s["start"])
        if (path_of[i], images[i].name) != (s["path"], s["file"]):
            raise ValueError(f"{labels}: span at {i} names {s['path']}/{s['file']}, the tour has "
                             f"{path_of[i]}/{images[i].name}")
    if starts[0] != 0 or any(b <= a for a, b in itertools.pairwise(starts)):
        raise ValueError(f"{labels}: span starts must increase from 0, got {starts}")
    span = np.searchsorted(np.asarray(starts), np.arange(len(images)), side="right") - 1
    place = [spec["spans"][k]["place"] for k in span]
    return Tour(images, path_of, np.asarray(starts[1:], dtype=np.int64), place, span.astype(np.int64))


def image_descriptors(images: list[Path]) -> np.ndarray:
    """(N, D) float32 unit descriptors of ``images`` in order, by the default ``embed:`` configuration."""
    from vtslam_cli.core.appearance.embed import EmbedConfig
    from vtslam_cli.io.config import load_config, section
    from vtslam_cli.models.encoders import load_encoder
    from vtslam_cli.stages.embed import encode_images

    conf = section(load_config(), "embed", EmbedConfig)
    model = load_encoder(conf.encoder, short_side_px=conf.short_side_px)
    return np.concatenate(list(encode_images(model, [str(p) for p in images], batch_size=conf.batch_size,
                                             workers=0)))
