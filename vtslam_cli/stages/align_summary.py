"""The report of ``vtslam align``: an :class:`~vtslam_cli.stages.align.AlignOutputs` as JSON and as tables.

Beside the stage (whose module keeps to the alignment and stays under 700 lines) so that the CLI only calls,
writes and shows: the payload and the table of each input's registration are built here, once.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import TYPE_CHECKING

from vtslam_cli.core.result import Result, Section, stage_title
from vtslam_cli.stages.align_inputs import Incremental

if TYPE_CHECKING:
    from vtslam_cli.stages.align import AlignOutputs, InputSummary

__all__ = ["align_result"]


def align_result(outputs: AlignOutputs, out: Path, figure: Path) -> Result:
    """``vtslam align``'s report of the fused map written to ``out`` (a folder or a .vtmap) and its ``figure``:
    one row per input (its registration onto the first), then the fused map's counts and the warnings."""
    columns = ("input", "nodes", "edges", "registration", "inliers", "rms")
    rows = tuple(_input_row(summary, summary is outputs.inputs[0]) for summary in outputs.inputs)
    expanded = tuple(f"re-aligned {e.map_dir} from its {len(e.sources)} unchanged sources"
                     for e in outputs.expansions if e.mode is Incremental.EXPANDED)
    payload = {
        "out": str(out),
        "nodes": outputs.nodes,
        "edges": outputs.edges,
        "fused_nodes": outputs.fused_nodes,
        "merged_input_nodes": outputs.merged_input_nodes,
        "rerouted_edges": outputs.rerouted_edges,
        "inputs": [dataclasses.asdict(i) for i in outputs.inputs],
        "recordings": [dataclasses.asdict(r) for r in outputs.recordings],
        "figure": str(figure),
        "skipped": outputs.skipped,
        "incremental": [{**dataclasses.asdict(e), "mode": e.mode.value} for e in outputs.expansions],
        "warnings": list(outputs.warnings),
    }
    return Result(
        payload,
        (Section(stage_title(f"align → {out}", outputs.skipped), columns, rows,
                 right=("nodes", "edges", "inliers", "rms")),),
        lines=(
            f"fused ({len(outputs.recordings)} recordings): {outputs.nodes} nodes, {outputs.edges} edges; "
            f"{outputs.fused_nodes} places seen by two or more, {outputs.merged_input_nodes} input nodes merged, "
            f"{outputs.rerouted_edges} edges re-routed",
            *expanded,
            *(f"warning: {line}" for line in outputs.warnings),
            f"wrote {figure}",
        ),
    )


def _input_row(summary: InputSummary, first: bool) -> tuple[str, ...]:
    """One input's cells in the align table: its registration onto the reference, or why it has none."""
    theta, tx, ty = summary.transform
    registered = summary.estimated
    return (
        summary.sequence or summary.run_dir,
        str(summary.nodes),
        str(summary.edges),
        f"{math.degrees(theta):.1f}°, ({tx:.2f}, {ty:.2f}) m" if registered else "reference" if first
        else "same frame",
        f"{summary.inliers}/{summary.matches}" if registered else "—",
        f"{summary.rms_m:.2f} m" if summary.rms_m is not None else "—",
    )
