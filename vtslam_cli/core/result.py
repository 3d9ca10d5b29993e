"""What a command reports, built once by the stage that computed it: a JSON payload and the tables a person reads.

A stage's output (or an evaluation's scores) builds a :class:`Result` itself: ``payload`` is its ``--json``
object, ``sections`` its tables of already formatted cells, ``lead`` and ``lines`` the plain lines around them.
The CLI only shows it (``cli.output.emit``: one JSON line, or rich tables that wrap their cells). Modelled on
evo's ``Result``, which carries its numbers and knows how to show them. Plain dataclasses, no rich: every
layer may build one.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from typing import Any

__all__ = ["Result", "Section", "fmt", "stage_title", "to_json"]


def fmt(value: float | None, digits: int = 3, unit: str = "") -> str:
    """A figure for a table: ``digits`` decimals and ``unit``, or "—" when it is missing (None, NaN or inf)."""
    if value is None or not math.isfinite(value):
        return "—"
    return f"{value:.{digits}f}{unit}"


def stage_title(title: str, skipped: bool) -> str:
    """A stage's table title, marked " (up to date)" when the stage computed nothing."""
    return title + (" (up to date)" if skipped else "")


def to_json(payload: Any) -> str:
    """The one JSON text of a payload: sorted keys, numpy scalars as numbers, anything else as its string."""
    return json.dumps(payload, sort_keys=True, default=lambda v: v.item() if hasattr(v, "item") else str(v))


@dataclasses.dataclass(frozen=True)
class Section:
    """One table of a result: a title, its column names, its rows of already formatted cells."""

    title: str | None
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    right: tuple[str, ...] = ()  # columns aligned right (numbers)
    notes: tuple[str, ...] = ()  # plain lines printed under the table
    show_header: bool = True  # False: a key → value table, whose column names are not shown


@dataclasses.dataclass(frozen=True)
class Result:
    """A command's outcome: ``payload`` is its ``--json`` object; ``lead``, ``sections`` and ``lines`` its
    table view, printed in that order (lines as plain text: no rich markup is read from them)."""

    payload: Mapping[str, Any]
    sections: tuple[Section, ...] = ()
    lines: tuple[str, ...] = ()
    lead: tuple[str, ...] = ()

    def to_json(self) -> str:
        """The payload as the one-line JSON object scripts read."""
        return to_json(self.payload)
