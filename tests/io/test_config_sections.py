"""Every stage's config dataclass and its section of configs/default.yaml hold exactly the same keys."""

from __future__ import annotations

import dataclasses
import importlib

import pytest

from vtslam_cli.io.config import load_config, section

#: (section name, "module:Class") of every stage configuration. Add yours here.
SECTIONS: list[tuple[str, str]] = [
    ("train", "vtslam_cli.core.appearance.training:TrainConfig"),
    ("embed", "vtslam_cli.core.appearance.embed:EmbedConfig"),
    ("vpr", "vtslam_cli.core.evaluation.vpr:VprConfig"),
    ("align", "vtslam_cli.core.mapping.align:AlignConfig"),
    ("label", "vtslam_cli.core.semantics.semantic:LabelConfig"),
    ("query", "vtslam_cli.core.semantics.semantic:QueryConfig"),
    ("graph", "vtslam_cli.core.mapping.graph_build:GraphConfig"),
    ("simulate", "vtslam_cli.core.simulation.simulation:SimulateConfig"),
    ("segment", "vtslam_cli.core.mapping.segment:SegmentConfig"),
]


@pytest.mark.parametrize(("name", "target"), SECTIONS)
def test_section_matches_dataclass(name: str, target: str) -> None:
    module, cls_name = target.split(":")
    cls = getattr(importlib.import_module(module), cls_name)
    config = load_config()
    assert set(config[name]) == {f.name for f in dataclasses.fields(cls)}
    assert section(config, name, cls) == cls(**{k: getattr(section(config, name, cls), k) for k in config[name]})


def test_every_section_is_claimed() -> None:
    claimed = {name for name, _ in SECTIONS}
    missing = set(load_config()) - claimed
    if not SECTIONS:
        pytest.skip("no stage has registered its section yet")
    assert not missing, f"sections of default.yaml no dataclass reads: {sorted(missing)}"
