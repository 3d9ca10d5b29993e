"""Vocabulary files of other languages (label.languages): parsing, the phrases they add, the bundled Spanish file."""

from pathlib import Path

import numpy as np
import pytest

from vtslam_cli.core.semantics.config import COCO_CLASSES, LabelConfig, LanguageVocabulary, QueryConfig, RoomType
from vtslam_cli.core.semantics.semantic import build_vocabulary
from vtslam_cli.errors import ConfigError
from vtslam_cli.io.config import bundled_config_dir, load_config, section
from vtslam_cli.io.vocabulary_files import language_file, read_languages

ROOMS = (RoomType("corridor", ("hallway",), ("potted plant",)), RoomType("toilet", (), ("toilet", "sink")))
SPANISH = LanguageVocabulary("es", rooms=(("toilet", ("el baño", "el aseo")), ("kitchen", ("la cocina",))),
                             objects=(("sink", ("un lavabo",)),), background=("la playa",))


def test_language_phrases_follow_the_english_ones_of_their_concept() -> None:
    plain = build_vocabulary(ROOMS, classes=("sink", "toilet"))
    vocab = build_vocabulary(ROOMS, classes=("sink", "toilet"), languages=[SPANISH])
    assert plain.keys == vocab.keys  # no new concept: the kitchen is not a room of this building
    assert vocab.phrases == ("the corridor", "the hallway", "the toilet", "el baño", "el aseo", "a sink",
                             "un lavabo", "a toilet")
    assert np.all(np.diff(vocab.phrase_concept) >= 0)
    owner = dict(zip(vocab.phrases, vocab.phrase_concept.tolist(), strict=True))
    assert vocab.keys[owner["el aseo"]] == "room:toilet" and vocab.keys[owner["un lavabo"]] == "object:sink"
    assert "la cocina" not in vocab.phrases


@pytest.mark.parametrize("data", [
    {"rooms": {}},
    {"language": "es", "colours": {}},
    {"language": "es", "objects": {"unicorn": ["un unicornio"]}},
    {"language": "es", "rooms": {"toilet": "el baño"}},
    {"language": "es", "rooms": {"toilet": [""]}},
    {"language": "es", "background": "la playa"},
    ["es"],
])
def test_bad_vocabulary_files(data: object) -> None:
    with pytest.raises(ConfigError, match=r"voc\.yaml"):
        LanguageVocabulary.from_mapping(data, "voc.yaml")


def test_bundled_spanish_names_every_room_type_and_class() -> None:
    (spanish,), checksums = read_languages(["es"])
    assert spanish.language == "es" and set(checksums) == {"vocabulary:es"}
    assert {name for name, _ in spanish.objects} == set(COCO_CLASSES)
    named = {name for name, _ in spanish.rooms}
    for layer in ([], *([p.stem] for p in (bundled_config_dir() / "labs").glob("*.yaml"))):
        rooms = section(load_config(layer), "label", LabelConfig).rooms
        assert {r.name for r in rooms} <= named, layer
    assert len(spanish.background) == len(section(load_config(), "query", QueryConfig).background)


def test_vocabulary_file_by_path_and_unknown_names(tmp_path: Path) -> None:
    path = tmp_path / "fr.yaml"
    path.write_text("language: fr\nrooms: {toilet: [les toilettes]}\n", encoding="utf-8")
    (french,), checksums = read_languages([str(path)])
    assert french.rooms == (("toilet", ("les toilettes",)),) and list(checksums) == [f"vocabulary:{path}"]
    with pytest.raises(ConfigError, match="no vocabulary file for 'xx'"):
        language_file("xx")
    with pytest.raises(ConfigError, match="not found"):
        language_file(str(tmp_path / "missing.yaml"))
