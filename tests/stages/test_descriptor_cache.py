"""The kept descriptors of a render: served by image name, keyed by render and encoder, refused when foreign."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vtslam_cli.core.appearance.embed import EmbedConfig
from vtslam_cli.errors import ArtefactError
from vtslam_cli.io.artefacts import write_arrays
from vtslam_cli.stages.descriptor_cache import DescriptorCache

HISTOGRAM = EmbedConfig(encoder="colour-logchroma")


def _keep_by_hand(cache: DescriptorCache, names: list[str], rows: np.ndarray) -> None:
    write_arrays(cache.path, {"image": np.array(names), "descriptors": rows}, artefact="render-descriptors",
                 schema_version=1, stage="suite", config=cache.config, inputs={})


def test_rows_are_served_by_image_name_in_the_order_asked(tmp_path: Path) -> None:
    cache = DescriptorCache.of_render(tmp_path, "render-a", HISTOGRAM)
    assert cache.source() is None  # nothing kept yet: the embed step encodes
    _keep_by_hand(cache, ["a.jpeg", "b.jpeg", "c.jpeg"], np.arange(6, dtype=np.float32).reshape(3, 2))
    serve, dim = cache.source()
    assert dim == 2
    rows = np.concatenate(list(serve(["/run/std_cam/c.jpeg", "/elsewhere/a.jpeg"])))
    np.testing.assert_array_equal(rows, [[4.0, 5.0], [0.0, 1.0]])
    with pytest.raises(ArtefactError, match=r"no descriptor of d\.jpeg"):
        list(serve(["d.jpeg"]))


def test_another_render_or_encoder_has_an_entry_of_its_own(tmp_path: Path) -> None:
    cache = DescriptorCache.of_render(tmp_path, "render-a", HISTOGRAM)
    _keep_by_hand(cache, ["a.jpeg"], np.ones((1, 2), np.float32))
    other_render = DescriptorCache.of_render(tmp_path, "render-b", HISTOGRAM)
    other_encoder = DescriptorCache.of_render(tmp_path, "render-a", EmbedConfig(encoder="efficientnet-lite0"))
    same_rows = DescriptorCache.of_render(tmp_path, "render-a", EmbedConfig(encoder="colour-logchroma",
                                                                            short_side_px=128))
    assert other_render.path != cache.path and other_render.source() is None
    assert other_encoder.path != cache.path and other_encoder.source() is None
    assert same_rows.path == cache.path  # the histogram reads a fixed thumbnail: its identity ignores the size
    other_render.path.parent.mkdir(parents=True, exist_ok=True)
    other_render.path.write_bytes(cache.path.read_bytes())  # the file alone, without its manifest
    assert other_render.source() is None
