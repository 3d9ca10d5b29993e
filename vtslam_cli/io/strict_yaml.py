"""YAML as ``yaml.safe_load`` reads it, except that a key given twice in one mapping is an error.

PyYAML keeps the last of two equal keys without a word, so a config file that sets a key twice
would run with whichever came last; here it is refused with the line of the second one.
"""

from __future__ import annotations

from typing import Any

import yaml

__all__ = ["DuplicateKeyError", "safe_load_unique"]

_MERGE_TAG = "tag:yaml.org,2002:merge"


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping that names one key twice (a :class:`yaml.YAMLError`, with the second key's mark)."""


#: libyaml's parser when PyYAML was built with it (about 10x faster than the pure-Python one), else that one
_SAFE_LOADER: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _UniqueKeyLoader(_SAFE_LOADER):  # type: ignore[misc,valid-type]
    """The safe loader, refusing duplicate keys (a ``<<`` merge may still be overridden explicitly)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            seen: set[Any] = set()
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG:
                    continue
                key = self.construct_object(key_node, deep=deep)
                try:
                    duplicate = key in seen
                except TypeError:  # an unhashable key: the safe loader's own error follows
                    continue
                if duplicate:
                    raise DuplicateKeyError(
                        "while constructing a mapping", node.start_mark,
                        f"found the key {key!r} twice", key_node.start_mark,
                    )
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


def safe_load_unique(text: str) -> Any:
    """Parse ``text`` like ``yaml.safe_load``; a duplicate key raises :class:`DuplicateKeyError`."""
    return yaml.load(text, Loader=_UniqueKeyLoader)
