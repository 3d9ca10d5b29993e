"""``vtslam report``: the page parses, embeds every image as a PNG and holds every figure and table of the run."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.support.helpers import run_cli
from tests.support.html_page import Page, assert_self_contained
from vtslam_cli.io.config import load_config
from vtslam_cli.io.graph_store import read_graph
from vtslam_cli.stages import pipeline

REPO = Path(__file__).resolve().parents[2]
#: the colour histogram instead of the CNN: the page, not the descriptor, is under test
FAST = ("label.detector=groundtruth", "embed.encoder=colour-logchroma")


@pytest.fixture(scope="module")
def labelled_run(sim_office: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("report") / "run"
    pipeline.run(load_config((), FAST), sim_office, run)
    return run


def test_report_holds_every_figure_and_table_of_the_run(
    labelled_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "report.html"
    result = run_cli(capsys, ["report", labelled_run, "-o", out, "--queries", REPO / "tests/data/queries.yaml"])
    assert result.code == 0, result.err
    page = Page()
    page.feed(out.read_text(encoding="utf-8"))
    assert {"map", "lambda2", "segments", "keyframes"} <= set(page.figures)
    assert {"labels", "evaluate segments", "evaluate map", "evaluate query"} <= set(page.tables)
    graph = read_graph(labelled_run)
    assert sorted(page.nodes) == sorted(graph.node_id.tolist())  # a keyframe strip per node
    assert_self_contained(page)


def test_report_of_a_partial_run_says_what_is_missing(sim_office: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    pipeline.run(load_config((), FAST), sim_office, run, until=pipeline.Step.SEGMENT)
    result = run_cli(capsys, ["report", run])
    assert result.code == 0, result.err
    text = (run / "report.html").read_text(encoding="utf-8")
    assert "not in this run" in text and "vtslam build-graph" in text and "lambda2" in text


def test_report_of_a_folder_that_is_no_run_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, ["report", tmp_path, "-o", tmp_path / "r.html"])
    assert result.code == 2 and "not a run folder" in result.err and not (tmp_path / "r.html").exists()


def test_a_suite_runs_unreadable_evaluation_is_one_line(sim_office: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    from vtslam_cli.stages.suite import EVALUATION_FILE

    run = tmp_path / "run"
    pipeline.run(load_config((), FAST), sim_office, run, until=pipeline.Step.FRAMES)
    (run / EVALUATION_FILE).write_text("{not json", encoding="utf-8")
    result = run_cli(capsys, ["report", run, "-o", tmp_path / "r.html"])
    assert result.code == 2 and f"{EVALUATION_FILE}: unreadable" in result.err
    assert len(result.err.strip().splitlines()) == 1 and not (tmp_path / "r.html").exists()
