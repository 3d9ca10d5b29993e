"""The bundled camera presets (configs/presets/*.yaml): found by bare name, valid, every key explained."""

import math

import pytest

from vtslam_cli.core.mapping.graph_build import Evidence, GraphConfig, LoopHeading
from vtslam_cli.core.mapping.segment import BoundaryPlacement, SegmentConfig, ValleyRule
from vtslam_cli.core.simulation.simulation import SimulateConfig
from vtslam_cli.core.simulation.world import Projection
from vtslam_cli.errors import ConfigError
from vtslam_cli.io.config import SECTIONS, bundled_config_dir, load_config, section, section_class

PRESETS = sorted(p.stem for p in (bundled_config_dir() / "presets").glob("*.yaml"))


def test_the_panoramic_preset_is_bundled() -> None:
    assert "panoramic" in PRESETS


@pytest.mark.parametrize("name", PRESETS)
def test_every_section_of_a_preset_validates(name: str) -> None:
    config = load_config([name])
    for section_name in SECTIONS:
        section(config, section_name, section_class(section_name))


@pytest.mark.parametrize("name", PRESETS)
def test_every_key_is_commented(name: str) -> None:
    lines = (bundled_config_dir() / "presets" / f"{name}.yaml").read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines):
        if line.startswith("  ") and not line.strip().startswith("#"):
            assert lines[i - 1].strip().startswith("#"), f"{name}.yaml line {i + 1} has no comment: {line!r}"


def test_panoramic_values() -> None:
    config = load_config(["panoramic"])
    assert section(config, "simulate", SimulateConfig).projection is Projection.PANORAMIC
    assert config["embed"]["encoder"] == "efficientnet-lite0-pano"
    assert config["embed"]["short_side_px"] == config["simulate"]["panorama_height"]
    seg = section(config, "segment", SegmentConfig)
    assert seg.valley_rule is ValleyRule.FIXED and seg.delta == 0.01 and seg.boundary is BoundaryPlacement.NCUT
    graph = section(config, "graph", GraphConfig)
    assert graph.evidence is Evidence.FRAMES and graph.loop_heading is LoopHeading.PANORAMA
    assert graph.evidence_max_dtheta_rad == pytest.approx(math.pi, abs=1e-4)


def test_a_lab_layers_over_the_preset() -> None:
    config = load_config(["panoramic", "freiburg_a"])
    assert config["segment"]["delta"] == 0.11 and config["graph"]["evidence"] == "frames"


def test_unknown_name_lists_labs_and_presets() -> None:
    with pytest.raises(ConfigError, match="panoramic") as info:
        load_config(["atlantis"])
    assert "freiburg_a" in str(info.value)
