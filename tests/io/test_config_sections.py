"""Every stage's config dataclass and its section of configs/default.yaml hold the same keys and the same
values: the YAML is what users run, the dataclass defaults are what tests and library callers get."""

from __future__ import annotations

import dataclasses

import pytest

from vtslam_cli.errors import ConfigError
from vtslam_cli.io.config import SECTIONS, load_config, section, section_class, stage_config


@pytest.mark.parametrize("name", sorted(SECTIONS))
def test_section_holds_exactly_the_dataclass_fields(name: str) -> None:
    cls = section_class(name)
    assert set(load_config()[name]) == {f.name for f in dataclasses.fields(cls)}


#: vocabularies (data, not tuning values) that only the YAML holds: their dataclass default is empty, and a
#: test or caller that needs them reads the shipped config
VOCABULARIES = {("label", "rooms"), ("label", "object_names"), ("query", "background")}


@pytest.mark.parametrize("name", sorted(SECTIONS))
def test_every_yaml_value_is_the_dataclass_default(name: str) -> None:
    cls = section_class(name)
    shipped, default = section(load_config(), name, cls), cls()
    drifted = {f.name: (getattr(shipped, f.name), getattr(default, f.name)) for f in dataclasses.fields(cls)
               if (name, f.name) not in VOCABULARIES and getattr(shipped, f.name) != getattr(default, f.name)}
    assert not drifted, f"{name}: YAML value vs dataclass default differ: {drifted}"


@pytest.mark.parametrize(("name", "key"), sorted(VOCABULARIES))
def test_vocabularies_live_in_the_yaml_alone(name: str, key: str) -> None:
    cls = section_class(name)
    assert getattr(section(load_config(), name, cls), key), f"{name}.{key} is empty in default.yaml"
    assert getattr(cls(), key) == ()


def test_every_section_is_claimed() -> None:
    missing = set(load_config()) - set(SECTIONS)
    assert not missing, f"sections of default.yaml no dataclass reads: {sorted(missing)}"


def test_stage_config_finds_the_section_of_a_class() -> None:
    cls = section_class("align")
    assert stage_config(load_config(overrides=["align.seed=5"]), cls).seed == 5


def test_a_class_without_a_section_is_refused() -> None:
    @dataclasses.dataclass(frozen=True)
    class Stray:
        x: int = 1

    with pytest.raises(ConfigError, match="Stray"):
        stage_config(load_config(), Stray)
