"""How a command shows its :class:`~vtslam_cli.core.result.Result`: one JSON object for scripts, rich tables for
people.

The stage builds the result (its payload and its tables, see :mod:`vtslam_cli.core.result`); a command hands it
to :func:`emit` and never prints field by field. Tables wrap long cells (paths, lists) onto more lines rather
than cutting them with "…", so that every value stays readable in an 80-column terminal.
"""

from __future__ import annotations

from collections.abc import Sequence

import typer
from rich.console import Console
from rich.table import Table

from vtslam_cli.core.result import Result, Section

__all__ = ["emit", "render", "section_table", "wrapping_table"]


def wrapping_table(title: str | None, columns: Sequence[str], *, right: Sequence[str] = (),
                   show_header: bool = True) -> Table:
    """A rich table whose cells wrap (long words fold onto the next line) instead of ending in "…"."""
    table = Table(title=title, show_header=show_header)
    for column in columns:
        table.add_column(column, justify="right" if column in right else "left", overflow="fold")
    return table


def section_table(section: Section) -> Table:
    """A section as a rich table that wraps its cells."""
    table = wrapping_table(section.title, section.columns, right=section.right, show_header=section.show_header)
    for row in section.rows:
        table.add_row(*row)
    return table


def render(result: Result, console: Console) -> None:
    """Print the lead lines, each table with its notes, then the closing lines."""
    for line in result.lead:
        console.print(line, highlight=False, markup=False)
    for section in result.sections:
        console.print(section_table(section))
        for line in section.notes:
            console.print(line, highlight=False, markup=False)
    for line in result.lines:
        console.print(line, highlight=False, markup=False)


def emit(result: Result, *, as_json: bool, console: Console) -> None:
    """Show ``result``: its JSON object on stdout with ``as_json``, else its tables on ``console``."""
    if as_json:
        typer.echo(result.to_json())
    else:
        render(result, console)
