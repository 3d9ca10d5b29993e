"""``vtslam evaluate suite`` (map quality over many recordings, against a baseline) and ``vtslam report``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from vtslam_cli.cli.app import app, console, err_console, evaluate_app, lazy_progress_bar

#: exit code of a suite that regressed against its baseline
REGRESSION_EXIT = 3


@evaluate_app.command("suite")
def evaluate_suite_command(
    spec_path: Annotated[Path, typer.Argument(metavar="SPEC", help="Suite spec (YAML), e.g. configs/suites/ci.yaml.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Report folder: suite.json, suite.md, index.html, runs/.")],
    baseline: Annotated[Path | None, typer.Option(
        "--baseline", help="A suite.json of the same spec to compare with, figure by figure (exit 3 on regression).")
    ] = None,
    tolerance: Annotated[Path | None, typer.Option(
        "--tolerance", help="YAML: default: 0.05, measures: {lc_recall: 0.1, …} (default 0.05 for every figure).")
    ] = None,
) -> None:
    """Render (cached), run and evaluate every recording × condition × camera × odometry level × draw of SPEC;
    completed runs are reused, so an interrupted suite resumes."""
    from vtslam_cli.core.evaluation.suite import Tolerance
    from vtslam_cli.stages import suite as stage
    from vtslam_cli.viz.report import write_run_report, write_suite_index

    spec = stage.load_spec(spec_path)
    # bad input is refused before anything is written
    before = stage.load_baseline(baseline, spec) if baseline is not None else None
    allowed = stage.load_tolerance(tolerance) if tolerance is not None else Tolerance(0.05)
    total = len(stage.plan_runs(spec))

    def announce(done: int, count: int, note: str = "") -> None:
        if note and done < count:
            console.print(f"[{done + 1}/{count}] {note}", highlight=False)

    result = stage.run(spec, out, progress=announce, step_progress=lazy_progress_bar,
                       on_run_done=lambda run_dir: write_run_report(run_dir))
    for run_dir in result.run_dirs:  # runs completed by an earlier invocation that wrote no page
        if not (run_dir / "report.html").is_file():
            write_run_report(run_dir)
    index = write_suite_index(out, result.payload, stage.HEADLINE)
    _print_groups(result.payload)
    console.print(f"{total} runs ({result.ran} computed now) in {result.payload['wall_s']:.0f} s → "
                  f"{result.json_path}, {result.markdown_path}, {index}", highlight=False)
    if before is None:
        return
    changes = stage.compare_to_baseline(before, result.payload, allowed)
    for change in (c for c in changes if not c.regression):
        console.print(f"improvement: {change.line()}", highlight=False, markup=False, soft_wrap=True)
    regressions = [c for c in changes if c.regression]
    for change in regressions:
        err_console.print(f"regression: {change.line()}", highlight=False, markup=False, soft_wrap=True)
    if regressions:
        raise typer.Exit(REGRESSION_EXIT)
    console.print(f"no regression against {baseline}", highlight=False)


def _print_groups(payload: dict) -> None:
    from vtslam_cli.stages.suite import HEADLINE

    groups = payload["groups"]
    table = Table(title=f"suite {payload['spec']['name']}: mean (worst) per group")
    table.add_column("figure", overflow="fold")
    for name in groups:
        table.add_column(name, justify="right", overflow="fold")
    for figure in HEADLINE:
        cells = []
        for name in groups:
            stats = groups[name].get(figure) or {}
            mean, worst = stats.get("mean"), stats.get("worst")
            cells.append("—" if mean is None else f"{mean:.3g}" + ("" if worst is None or (stats.get("n") or 0) < 2
                                                                  else f" ({worst:.3g})"))
        table.add_row(figure, *cells)
    console.print(table)


@app.command("report")
def report_command(
    run_dir: Annotated[Path, typer.Argument(metavar="RUN", help="Run folder (vtslam run, or a suite's runs/<id>).")],
    out: Annotated[Path | None, typer.Option("--out", "-o", help="HTML file (default RUN/report.html).")] = None,
    queries: Annotated[Path | None, typer.Option(
        "--queries", help="Query file to evaluate (YAML, as vtslam evaluate query takes).")] = None,
) -> None:
    """One static HTML page of a run: the map over the floor plan, λ2, segments, labels, keyframes of each node and
    every evaluate table (images embedded; no server, no JavaScript)."""
    from vtslam_cli.viz.report import write_run_report

    path = write_run_report(run_dir, out, queries=queries)
    console.print(f"wrote {path}", highlight=False)
