"""``vtslam demo``: simulate the built-in office and run the pipeline on it (what ``make demo`` does)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vtslam_cli.cli.app import ConfigFiles, Overrides, Overwrite, app, console, lazy_progress_bar, resolve_config
from vtslam_cli.cli.output import wrapping_table

DEMO_OVERRIDES = ("label.detector=groundtruth",)
#: Requests the demo answers, English and Spanish; the first the map accepts is routed to.
DEMO_QUERIES = ("take me to the toilet", "ve a la cocina", "I need to print a document", "go to the swimming pool")
DEMO_START = "0,0"


@app.command("demo")
def demo_command(
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the sequence, the run and the figures.")],
    config: ConfigFiles = None,
    overrides: Overrides = None,
    overwrite: Overwrite = False,
) -> None:
    """Simulate the built-in office (OUT/office), run every stage on it (OUT/run), draw its figures, answer
    requests in English and Spanish and route to the first place found (OUT/route.png)."""
    from vtslam_cli.core.semantics.config import QueryConfig
    from vtslam_cli.core.simulation.simulation import SimulateConfig
    from vtslam_cli.errors import NoMatchError
    from vtslam_cli.io.config import stage_config
    from vtslam_cli.stages import pipeline
    from vtslam_cli.stages import simulate as simulate_stage
    from vtslam_cli.stages.plot import floorplan_view, frames_view
    from vtslam_cli.stages.query import QueryEngine, load_semantic_map
    from vtslam_cli.viz.semantic import save_route_figure
    from vtslam_cli.viz.simulate import save_contact_sheet, save_floorplan_figure

    # Rendered furniture is flat-shaded boxes a COCO detector cannot name, so the demo labels nodes
    # with the simulator's visible-object ground truth; --set label.detector=... overrides it.
    resolved = resolve_config(config, [*DEMO_OVERRIDES, *(overrides or [])])
    out = Path(out)
    sequence, run_dir = out / "office", out / "run"
    rows: list[tuple[str, bool, str, str]] = []
    with lazy_progress_bar("simulate") as bar:
        simulated = simulate_stage.run(stage_config(resolved, SimulateConfig), sequence, overwrite=overwrite,
                                       progress=bar)
    summary = simulated.summary
    rows.append(("simulate", simulated.skipped, str(sequence),
                 f"{summary.frames} frames {summary.size} {summary.condition}, {len(summary.rooms)} rooms, "
                 f"{summary.revisit_frames} revisit frames"))
    for report in pipeline.run(resolved, sequence, run_dir, overwrite=overwrite, progress=lazy_progress_bar):
        rows.append((report.step.value, report.skipped, str(report.output), report.summary))
    sheet = save_contact_sheet(frames_view(sequence), out / "frames.png")
    plan = floorplan_view(sequence, sequence)
    figure = save_floorplan_figure(plan.floorplan, out / "floorplan.png", place_names=plan.place_names,
                                   trajectory_xy_map=plan.trajectory_xy_map,
                                   title=f"{summary.source}: floor plan and trajectory")
    rows.append(("plot frames", False, str(sheet), "contact sheet"))
    rows.append(("plot floorplan", False, str(figure), "occupancy map, outlines, trajectory"))
    table = wrapping_table("vtslam demo", ("step", "output", "what"))
    for step, skipped, path, what in rows:
        table.add_row(step + (" (up to date)" if skipped else ""), path, what)
    console.print(table)
    engine = QueryEngine(load_semantic_map(run_dir), stage_config(resolved, QueryConfig))
    answers = wrapping_table("vtslam query: what the map answers",
                             ("request", "answer", "score", "node", "x, y (m)", "objects"))
    for text in DEMO_QUERIES:
        answer = engine.answer(text)
        best = answer.matches[0] if answer.matches else None
        if answer.accepted and best is not None:
            answers.add_row(text, best.room_type or "—", f"{answer.best_score:.2f}", str(best.node),
                            f"{best.x:.1f}, {best.y:.1f}", ", ".join(best.objects[:4]))
        else:
            answers.add_row(text, "no place in this map matches", f"{answer.best_score:.2f}", "", "", "")
    console.print(answers)
    for text in DEMO_QUERIES:
        try:
            routed = engine.route(text, DEMO_START)
        except NoMatchError:
            continue
        figure_path = save_route_figure(out / "route.png", engine.map, routed)
        legs = " → ".join(str(n) for n in routed.route.nodes)
        console.print(f"route for {text!r} from {DEMO_START} (m): nodes {legs}, "
                      f"{routed.route.length_m:.1f} m; figure {figure_path}", highlight=False)
        break
    else:
        console.print("no request of the demo matched a place of this map, so no route was drawn")
