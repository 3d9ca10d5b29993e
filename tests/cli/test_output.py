"""core.result and cli.output: a command's Result shown as JSON and as tables that stay readable at 80 columns."""

from __future__ import annotations

import io
import json

import numpy as np
from rich.console import Console

from vtslam_cli.cli.output import render
from vtslam_cli.core.result import Result, Section, fmt, stage_title, to_json


def _rendered(result: Result, width: int = 80) -> str:
    buffer = io.StringIO()
    render(result, Console(file=buffer, width=width, color_system=None))
    return buffer.getvalue()


def test_json_is_one_sorted_object_with_numpy_scalars_as_numbers() -> None:
    text = Result({"b": np.int64(3), "a": np.float32(0.5), "path": object}).to_json()
    assert "\n" not in text
    assert list(json.loads(text)) == ["a", "b", "path"]
    assert json.loads(text)["b"] == 3 and json.loads(text)["a"] == 0.5
    assert text == to_json({"b": np.int64(3), "a": np.float32(0.5), "path": object})


def test_long_cells_wrap_at_80_columns_instead_of_being_cut() -> None:
    path = "/work/renders/some/rather/long/run/folder/that/does/not/fit/in/one/cell/" + "x" * 60 + "/segments.parquet"
    words = "kitchen, toilet, printer room, corridor, " * 6
    result = Result({}, (Section("a title that is long enough to need wrapping " * 3, ("step", "output", "what"),
                                 (("segment", path, words),)),), lead=("lead line",), lines=("closing line",))
    text = _rendered(result)
    assert all(len(line) <= 80 for line in text.splitlines())
    assert "…" not in text
    cells = [line.split("│")[2].strip() for line in text.splitlines() if line.count("│") == 4]
    assert "".join(cells) == path  # every character of the path is shown, in order
    assert text.index("lead line") < text.index("step") < text.index("closing line")


def test_sections_print_their_notes_under_their_table() -> None:
    result = Result({}, (Section("first", ("column a",), (("1",),), notes=("note of first",)),
                         Section("second", ("column b",), (("2",),))))
    text = _rendered(result)
    assert text.index("first") < text.index("note of first") < text.index("second")


def test_a_key_value_section_hides_its_header() -> None:
    text = _rendered(Result({}, (Section(None, ("KEYCOL", "VALCOL"), (("frames", "12"),), show_header=False),)))
    assert "frames" in text and "KEYCOL" not in text


def test_missing_figures_show_as_a_dash() -> None:
    assert fmt(None) == fmt(float("nan")) == fmt(float("inf")) == "—"
    assert fmt(0.12345) == "0.123" and fmt(2.5, 1, " m") == "2.5 m"


def test_a_stage_title_says_when_nothing_was_computed() -> None:
    assert stage_title("embed run", skipped=True) == "embed run (up to date)"
    assert stage_title("embed run", skipped=False) == "embed run"
