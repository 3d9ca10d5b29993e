"""Static HTML pages: one per run folder (``vtslam report``) and the suite's index.

Every image is embedded as a base64 PNG, the page needs no server and no JavaScript, and the CSS
lets figures shrink and tables scroll sideways on a phone. Figures come from the viz modules the
``plot`` commands use, drawn into a temporary folder and read back.
"""

from __future__ import annotations

import base64
import html
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from vtslam_cli.errors import InputError
from vtslam_cli.io.artefacts import atomic_path
from vtslam_cli.io.images import read_image_bgr
from vtslam_cli.stages.report import ReportTable, RunContent, collect, keyframe_paths
from vtslam_cli.viz.graph import save_map_figure
from vtslam_cli.viz.segment import save_lambda2_figure, save_segments_figure

__all__ = ["page", "run_report_html", "suite_index_html", "write_run_report", "write_suite_index"]

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0 auto; max-width: 1200px;
       padding: 0.8rem; color: #222; line-height: 1.4; }
h1 { font-size: 1.4rem; word-break: break-word; } h2 { font-size: 1.15rem; margin-top: 1.6rem; }
figure { margin: 0.6rem 0; overflow-x: auto; -webkit-overflow-scrolling: touch; }
figure img { max-width: 100%; height: auto; display: block; border: 1px solid #ddd; }
figcaption { font-size: 0.85rem; color: #555; }
.scroll { overflow-x: auto; -webkit-overflow-scrolling: touch; margin: 0.4rem 0 1rem; }
table { border-collapse: collapse; font-size: 0.85rem; }
th, td { border: 1px solid #ccc; padding: 0.2rem 0.45rem; text-align: left; vertical-align: top; }
th { background: #f2f2f2; } td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
.nodes { display: flex; flex-wrap: wrap; gap: 0.4rem 1.2rem; }
.node { margin: 0.3rem 0; } .node p { margin: 0.1rem 0; font-size: 0.85rem; }
.strip { display: flex; flex-wrap: wrap; gap: 4px; }
.strip img { height: 72px; width: auto; max-width: 30vw; border: 1px solid #ccc; }
.sub { color: #555; font-size: 0.9rem; margin-top: -0.5rem; word-break: break-word; }
.note { color: #8a5a00; font-size: 0.9rem; }
nav a { margin-right: 0.8rem; }
@media (max-width: 600px) { body { padding: 0.5rem; } h1 { font-size: 1.15rem; } table { font-size: 0.78rem; }
  figure.wide img { max-width: none; width: 900px; } figure.plan img { max-width: none; width: 600px; } }
"""


def _png_data(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def page(title: str, body: str, subtitle: str = "") -> str:
    """A whole HTML document around ``body``."""
    sub = f"<p class=\"sub\">{html.escape(subtitle)}</p>\n" if subtitle else ""
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head>\n<body>\n"
            f"<h1>{html.escape(title)}</h1>\n{sub}{body}\n</body></html>\n")


def _is_number(text: str) -> bool:
    """Numbers, "mean (worst)" pairs and the dash of a missing one are right-aligned."""
    if text == "—":
        return True
    try:
        for part in text.replace(",", "").replace(" (", " ").removesuffix(")").split(" "):
            float(part)
    except ValueError:
        return False
    return True


def table_html(table: ReportTable, *, links: Sequence[str] | None = None) -> str:
    """A table in a sideways-scrolling box; numbers right-aligned; ``links``: an href per row for its first cell."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in table.columns)
    body = []
    for i, row in enumerate(table.rows):
        cells = []
        for j, value in enumerate(row):
            text = html.escape(value)
            if j == 0 and links is not None:
                text = f"<a href=\"{html.escape(links[i])}\">{text}</a>"
            cells.append(f"<td class=\"num\">{text}</td>" if _is_number(value) else f"<td>{text}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>\n")
    return (f"<h2>{html.escape(table.title)}</h2>\n<div class=\"scroll\"><table "
            f"data-table=\"{html.escape(table.title)}\"><thead><tr>{head}</tr></thead><tbody>\n{''.join(body)}"
            "</tbody></table></div>")


#: how each figure is laid out on a phone: a wide series or a plan, both shown at a readable width that
#: scrolls sideways rather than shrunk to the screen
_SHAPE = {"map": "plan", "segments": "plan", "lambda2": "wide"}


def _figure(name: str, png: bytes, caption: str) -> str:
    shape = _SHAPE.get(name, "plan")
    return (f"<figure class=\"{shape}\" data-figure=\"{html.escape(name)}\"><img src=\"{_png_data(png)}\" "
            f"alt=\"{html.escape(caption)}\"><figcaption>{html.escape(caption)}</figcaption></figure>")


def _thumbnail(path: Path, height: int = 72) -> bytes | None:
    """A small PNG of one keyframe image (None when it cannot be read)."""
    try:
        image = read_image_bgr(path)
    except InputError:
        return None
    h, w = image.shape[:2]
    small = cv2.resize(image, (max(1, round(w * height / h)), height), interpolation=cv2.INTER_AREA)
    ok, encoded = cv2.imencode(".png", small)
    return encoded.tobytes() if ok else None


def _figures(content: RunContent, folder: Path) -> list[tuple[str, bytes, str]]:
    """(name, PNG, caption) of the map, the λ2 series and the segments, drawn by the ``plot`` functions."""
    out: list[tuple[str, bytes, str]] = []
    if content.graph is not None:
        path = save_map_figure(folder / "map.png", content.graph, trajectory=content.trajectory,
                               floorplan=content.floorplan, labels=content.labels)
        out.append(("map", path.read_bytes(), f"map: {content.graph.num_nodes} nodes, {content.graph.num_edges} "
                                              "edges over the floor plan"))
    if content.lambda2 is not None:
        series = content.lambda2
        path = save_lambda2_figure(folder / "lambda2.png", series.lambda2, window=series.window, gamma=series.gamma,
                                   levels=series.levels, rule=series.rule, valleys=series.valleys,
                                   boundaries=series.boundaries, room=series.room,
                                   title=f"{series.sequence}: λ2 of the last {series.window} frames")
        out.append(("lambda2", path.read_bytes(), "λ2 per frame, valleys and segment starts"))
    if content.segments is not None:  # what `vtslam plot segments` draws
        view = content.segments
        path = save_segments_figure(folder / "segments.png", view.xy, view.segment, view.representative,
                                    floorplan=view.floorplan, pose_frame=view.pose_frame,
                                    title=f"{view.sequence}: {len(view.representative)} segments")
        out.append(("segments", path.read_bytes(), f"trajectory by segment ({view.pose_frame} poses)"))
    return out


def _labels_table(content: RunContent) -> ReportTable | None:
    if content.labels is None or content.graph is None:
        return None
    rows = []
    for row, label in enumerate(content.labels):
        objects = ", ".join(f"{o} ×{c}" for o, c in zip(label.objects.objects, label.objects.counts, strict=True))
        score = label.room_type_score
        rows.append((str(label.node), content.graph.room[row] or "—", label.room_type or "—",
                     "—" if not np.isfinite(score) else f"{score:.2f}", objects or "—", label.sentence))
    return ReportTable("labels", ("node", "true room", "room type", "share", "objects", "sentence"), tuple(rows))


def _keyframe_strips(content: RunContent) -> str:
    blocks = []
    for node, paths in keyframe_paths(content):
        row = content.graph.index_of(node) if content.graph is not None else -1
        room = content.graph.room[row] if row >= 0 else None
        images = []
        for path in paths:
            png = _thumbnail(path)
            if png is not None:
                images.append(f"<img src=\"{_png_data(png)}\" alt=\"node {node} keyframe {html.escape(path.name)}\">")
        if not images:
            continue
        where = f" · {html.escape(room)}" if room else ""
        blocks.append(f"<div class=\"node\" data-node=\"{node}\"><p>node {node}{where}</p>"
                      f"<div class=\"strip\">{''.join(images)}</div></div>")
    if not blocks:
        return ""
    return ("<h2>keyframes per node</h2>\n<section class=\"nodes\" data-figure=\"keyframes\">" + "\n".join(blocks)
            + "</section>")


def run_report_html(content: RunContent) -> str:
    """The report page of one run."""
    parts = []
    if content.missing:
        parts.append("<p class=\"note\">not in this run: " + html.escape("; ".join(content.missing)) + "</p>")
    with tempfile.TemporaryDirectory(prefix="vtslam-report-") as tmp:
        figures = _figures(content, Path(tmp))
    parts += [_figure(name, png, caption) for name, png, caption in figures]
    labels = _labels_table(content)
    if labels is not None:
        parts.append(table_html(labels))
    parts.append(_keyframe_strips(content))
    parts += [table_html(t) for t in content.tables]
    return page(content.title, "\n".join(p for p in parts if p), subtitle=f"sequence {content.frames.sequence}")


def write_run_report(run_dir: Path, out: Path | None = None, *, queries: Path | None = None) -> Path:
    """Write ``out`` (default ``RUN/report.html``) for the run folder ``run_dir``."""
    content = collect(run_dir, queries=queries)
    path = Path(out) if out is not None else Path(run_dir) / "report.html"
    text = run_report_html(content)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def _stat(stats: Mapping[str, Any] | None) -> str:
    if not stats or stats.get("mean") is None:
        return "—"
    if stats.get("worst") is None or int(stats.get("n") or 0) < 2:
        return f"{stats['mean']:.3g}"
    return f"{stats['mean']:.3g} ({stats['worst']:.3g})"


def suite_index_html(payload: Mapping[str, Any], headline: Sequence[str]) -> str:
    """The suite's ``index.html``: groups (mean, worst) and one linked row per run."""
    from vtslam_cli.core.evaluation.suite import direction_of

    spec = payload["spec"]
    groups = payload["groups"]
    names = list(groups)
    group_rows = tuple((f, direction_of(f).value, *(_stat(groups[n].get(f)) for n in names))
                       for f in headline if any(f in groups[n] for n in names))
    cells = payload["recordings"]
    cell_names = list(cells)
    cell_rows = tuple((f, direction_of(f).value, *(_stat(cells[n].get(f)) for n in cell_names))
                      for f in headline if any(f in cells[n] for n in cell_names))
    parts = [f"<p>{len(payload['runs'])} runs, {payload['run_seconds_total']:.0f} s of run time in all. Each cell: "
             "mean over the runs, worst in brackets (in the measure's bad direction).</p>",
             table_html(ReportTable("groups", ("figure", "better", *names), group_rows)),
             table_html(ReportTable("recordings (over draws)", ("figure", "better", *cell_names), cell_rows))]
    if payload.get("vpr"):
        vnames = list(payload["vpr"])
        figures = sorted({f for n in vnames for f in payload["vpr"][n]})
        parts.append(table_html(ReportTable("place recognition (evaluate vpr)", ("figure", *vnames), tuple(
            (f, *("—" if payload["vpr"][n].get(f) is None else f"{payload['vpr'][n][f]:.3f}" for n in vnames))
            for f in figures))))
    run_rows = tuple((record["id"], *("—" if record["figures"].get(f) is None else f"{record['figures'][f]:.3g}"
                                      for f in headline)) for record in payload["runs"])
    links = [f"{record['run_dir']}/report.html" for record in payload["runs"]]
    parts.append(table_html(ReportTable("runs", ("run", *headline), run_rows), links=links))
    return page(f"suite {spec['name']} ({spec['id']})", "\n".join(parts))


def write_suite_index(report_dir: Path, payload: Mapping[str, Any], headline: Sequence[str]) -> Path:
    """Write ``REPORT/index.html``."""
    path = Path(report_dir) / "index.html"
    with atomic_path(path) as tmp:
        tmp.write_text(suite_index_html(payload, headline), encoding="utf-8")
    return path
