import dataclasses
import re
from pathlib import Path

import pytest

from vtslam_cli.errors import ConfigError
from vtslam_cli.io.config import bundled_config_dir, load_config, parse_override, section


@dataclasses.dataclass(frozen=True)
class SegmentLike:
    window: int = 30
    gamma: float = 0.5
    delta: float = 0.11


class TestLoadConfig:
    def test_default_has_every_section(self) -> None:
        config = load_config()
        assert config["segment"]["window"] == 30

    @pytest.mark.parametrize(
        ("lab", "gamma", "delta", "fusion", "close"),
        [("freiburg_a", 0.5, 0.11, 3.5, 0.7), ("freiburg_ext", 0.4, 0.09, 2.0, 0.7),
         ("saarbruecken_a", 0.5, 0.11, 3.0, 0.55), ("saarbruecken_ext", 0.4, 0.09, 4.0, 0.7)],
    )
    def test_lab_files_carry_thesis_values(self, lab, gamma, delta, fusion, close) -> None:
        config = load_config([lab])
        assert config["segment"]["gamma"] == gamma and config["segment"]["delta"] == delta
        assert config["graph"]["fusion_distance_m"] == fusion
        assert config["graph"]["passing_close_m"] == close

    def test_each_load_is_a_fresh_copy_of_the_cached_default(self) -> None:
        first = load_config(overrides=["segment.window=7"])
        first["label"]["rooms"].clear()
        again = load_config()
        assert again["segment"]["window"] == 30 and again["label"]["rooms"]

    def test_lab_by_path(self) -> None:
        config = load_config([bundled_config_dir() / "labs" / "saarbruecken_a.yaml"])
        assert config["graph"]["rewire_distance_loop_m"] == 1.25

    def test_a_building_names_the_room_types_of_its_file(self, tmp_path: Path) -> None:
        saarbruecken = load_config(["saarbruecken_a"])["label"]
        assert saarbruecken["building"] == "saarbruecken_a"
        assert [r["name"] for r in saarbruecken["rooms"]][-2:] == ["terminal room", "robotics lab"]
        freiburg = load_config(overrides=["label.building=freiburg_a"])["label"]["rooms"]
        assert "stairs" in [r["name"] for r in freiburg] and "lab" not in [r["name"] for r in freiburg]
        general = load_config()["label"]
        assert general["building"] == "" and "conference room" in [r["name"] for r in general["rooms"]]
        own = tmp_path / "my_floor.yaml"
        own.write_text("rooms:\n  - {name: lobby, objects: [couch]}\n", encoding="utf-8")
        assert load_config(overrides=[f"label.building={own}"])["label"]["rooms"] == [
            {"name": "lobby", "objects": ["couch"]}]

    @pytest.mark.parametrize(("text", "message"), [
        ("", "no room-type file for 'nowhere'"),
        ("rooms: []\n", "non-empty list"),
        ("rooms:\n  - {name: lobby}\nsegment: {window: 3}\n", "holds rooms only"),
    ])
    def test_a_missing_or_bad_building_file_is_one_config_error(self, tmp_path: Path, text: str,
                                                                message: str) -> None:
        name = "nowhere"
        if text:
            (tmp_path / "b.yaml").write_text(text, encoding="utf-8")
            name = str(tmp_path / "b.yaml")
        with pytest.raises(ConfigError, match=message):
            load_config(overrides=[f"label.building={name}"])

    def test_set_overrides_and_int_widens_to_float(self) -> None:
        config = load_config(overrides=["segment.gamma=1", "segment.window=20"])
        assert config["segment"]["gamma"] == 1.0 and isinstance(config["segment"]["gamma"], float)
        assert config["segment"]["window"] == 20

    @pytest.mark.parametrize(
        ("override", "message"),
        [("segment.nope=1", "segment.nope"), ("nosection.key=1", "nosection"),
         ("segment.window=abc", "segment.window"), ("segment.window=1.5", "segment.window"),
         ("segment.delta=.nan", "segment.delta"), ("segment", "section.key=value")],
    )
    def test_bad_override_names_the_key(self, override: str, message: str) -> None:
        with pytest.raises(ConfigError, match=re.escape(message)):
            load_config(overrides=[override])

    def test_unknown_key_in_file(self, tmp_path: Path) -> None:
        bad = tmp_path / "bad.yaml"
        bad.write_text("segment:\n  windw: 3\n")
        with pytest.raises(ConfigError, match=r"segment\.windw"):
            load_config([bad])

    def test_malformed_yaml(self, tmp_path: Path) -> None:
        bad = tmp_path / "bad.yaml"
        bad.write_text("segment: [unclosed\n")
        with pytest.raises(ConfigError, match="not valid YAML"):
            load_config([bad])

    @pytest.mark.parametrize(("text", "line"), [("segment:\n  window: 20\n  window: 30\n", 3),
                                                 ("segment: {}\nsegment:\n  window: 3\n", 2)])
    def test_duplicate_key_is_refused_with_its_line(self, tmp_path: Path, text: str, line: int) -> None:
        bad = tmp_path / "dup.yaml"
        bad.write_text(text)
        with pytest.raises(ConfigError, match=rf"not valid YAML \(line {line}\): found the key '\w+' twice"):
            load_config([bad])

    def test_merge_key_may_be_overridden(self, tmp_path: Path) -> None:
        good = tmp_path / "merge.yaml"
        good.write_text("x: &base\n  window: 20\nsegment:\n  <<: *base\n  window: 30\n")
        from vtslam_cli.io.strict_yaml import safe_load_unique

        assert safe_load_unique(good.read_text())["segment"] == {"window": 30}

    @pytest.mark.parametrize("text", ["segment:\n  window: 2024-13-45\n", "\xff\xfe"])
    def test_invalid_date_or_bytes(self, tmp_path: Path, text: str) -> None:
        bad = tmp_path / "bad.yaml"
        bad.write_bytes(text.encode("latin-1"))
        with pytest.raises(ConfigError, match=r"bad\.yaml"):
            load_config([bad])

    def test_missing_file(self) -> None:
        with pytest.raises(ConfigError, match="not found"):
            load_config(["does/not/exist.yaml"])

    def test_unknown_lab(self) -> None:
        with pytest.raises(ConfigError, match="bundled lab"):
            load_config(["atlantis"])


class TestSection:
    def test_builds_dataclass_widening_ints(self) -> None:
        conf = section({"segment": {"window": 20, "gamma": 1}}, "segment", SegmentLike)
        assert conf == SegmentLike(window=20, gamma=1.0) and isinstance(conf.gamma, float)

    def test_rejects_wrong_types(self) -> None:
        with pytest.raises(ConfigError, match=r"segment\.window"):
            section({"segment": {"window": "thirty"}}, "segment", SegmentLike)

    def test_rejects_nan(self) -> None:
        with pytest.raises(ConfigError, match=r"segment\.gamma.*nan"):
            section({"segment": {"window": 20, "gamma": float("nan")}}, "segment", SegmentLike)

    def test_rejects_keys_the_dataclass_lacks(self) -> None:
        with pytest.raises(ConfigError, match="extra"):
            section({"segment": {"extra": 1}}, "segment", SegmentLike)


def test_parse_override_yaml_values() -> None:
    assert parse_override("a.b=[1, 2]") == ("a", "b", [1, 2])
    assert parse_override("a.b=true") == ("a", "b", True)
    assert parse_override("a.b=hello") == ("a", "b", "hello")
