"""What a command reports, built once and shown two ways: a rich table for people, one JSON object for scripts.

A command builds a :class:`Result` (its JSON payload, the tables and lines a person reads) and hands it to
:func:`emit`; it never prints field by field. Tables wrap long cells (paths, lists) onto more lines rather
than cutting them with "…", so that every value stays readable in an 80-column terminal. Modelled on evo's
``Result``, which carries its numbers and knows how to show them.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import typer
from rich.console import Console
from rich.table import Table

__all__ = ["Result", "Section", "emit", "fmt", "to_json", "wrapping_table"]


def fmt(value: float | None, digits: int = 3, unit: str = "") -> str:
    """A figure for a table: ``digits`` decimals and ``unit``, or "—" when it is missing (None, NaN or inf)."""
    if value is None or not math.isfinite(value):
        return "—"
    return f"{value:.{digits}f}{unit}"


def to_json(payload: Any) -> str:
    """The one JSON text of a payload: sorted keys, numpy scalars as numbers, anything else as its string."""
    return json.dumps(payload, sort_keys=True, default=lambda v: v.item() if hasattr(v, "item") else str(v))


def wrapping_table(title: str | None, columns: Sequence[str], *, right: Sequence[str] = (),
                   show_header: bool = True) -> Table:
    """A rich table whose cells wrap (long words fold onto the next line) instead of ending in "…"."""
    table = Table(title=title, show_header=show_header)
    for column in columns:
        table.add_column(column, justify="right" if column in right else "left", overflow="fold")
    return table


@dataclasses.dataclass(frozen=True)
class Section:
    """One table of a result: a title, its column names, its rows of already formatted cells."""

    title: str | None
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    right: tuple[str, ...] = ()  # columns aligned right (numbers)
    notes: tuple[str, ...] = ()  # plain lines printed under the table
    show_header: bool = True  # False: a key → value table, whose column names are not shown

    def table(self) -> Table:
        """The section as a rich table that wraps its cells."""
        table = wrapping_table(self.title, self.columns, right=self.right, show_header=self.show_header)
        for row in self.rows:
            table.add_row(*row)
        return table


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

    def render(self, console: Console) -> None:
        """Print the lead lines, each table with its notes, then the closing lines."""
        for line in self.lead:
            console.print(line, highlight=False, markup=False)
        for section in self.sections:
            console.print(section.table())
            for line in section.notes:
                console.print(line, highlight=False, markup=False)
        for line in self.lines:
            console.print(line, highlight=False, markup=False)


def emit(result: Result, *, as_json: bool, console: Console) -> None:
    """Show ``result``: its JSON object on stdout with ``as_json``, else its tables on ``console``."""
    if as_json:
        typer.echo(result.to_json())
    else:
        result.render(console)
