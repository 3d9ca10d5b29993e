"""Vocabulary files of ``label.languages``: room, object and background names in one more language.

A name is a bundled file (``es`` → ``configs/languages/es.yaml``) or a path to a YAML file of the same
layout (see the bundled one). The files' checksums are inputs of the labels they were used for, so
labels made with another vocabulary are out of date.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from vtslam_cli.core.semantics.config import LanguageVocabulary
from vtslam_cli.io.artefacts import file_sha256
from vtslam_cli.io.config import bundled_data_file, read_config_file

__all__ = ["language_file", "read_languages"]


def language_file(name: str) -> Path:
    """The file of ``name``: a path as given, else the bundled ``configs/languages/<name>.yaml``."""
    return bundled_data_file(name, "languages", "label.languages", "vocabulary file")


def read_languages(names: Sequence[str]) -> tuple[tuple[LanguageVocabulary, ...], dict[str, str]]:
    """The vocabularies of ``names``, in order, and each file's checksum keyed ``vocabulary:<name>``."""
    vocabularies = []
    checksums = {}
    for name in names:
        path = language_file(name)
        vocabularies.append(LanguageVocabulary.from_mapping(read_config_file(path), str(path)))
        checksums[f"vocabulary:{name}"] = file_sha256(path)
    return tuple(vocabularies), checksums
