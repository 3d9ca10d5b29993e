import json
import shutil
from pathlib import Path

import pytest

from tests.support.helpers import run_cli
from tests.support.synthetic_maps import loop_route, make_recording, make_world, snake_route, write_recording
from vtslam_cli.io.graph_store import read_graph


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> list[Path]:
    root = tmp_path_factory.mktemp("cli-runs")
    world = make_world()
    a = make_recording(world, snake_route(world, "rows") + loop_route(world, 1), seed=1, sequence="a")
    b = make_recording(world, snake_route(world, "cols"), seed=2, sequence="b", world_from_frame=(0.7, 3.0, 1.0))
    c = make_recording(world, loop_route(world), seed=3, sequence="c", world_from_frame=(-2.0, 1.0, 9.0))
    return [write_recording(root / r.graph.sequence, r.graph) for r in (a, b, c)]


def test_align_json_then_skip(runs, tmp_path, capsys):
    out = tmp_path / "fused"
    first = run_cli(capsys, ["align", *runs, "-o", out, "--json"])
    assert first.code == 0, first.err
    payload = json.loads(first.out)
    assert payload["skipped"] is False and payload["nodes"] == read_graph(out).num_nodes
    assert [i["sequence"] for i in payload["inputs"]] == ["a", "b", "c"]
    assert payload["inputs"][1]["transform"] == pytest.approx([0.7, 3.0, 1.0], abs=0.5)
    assert [r["sequence"] for r in payload["recordings"]] == ["a", "b", "c"]
    assert Path(payload["figure"]).read_bytes()[:4] == b"\x89PNG"
    second = run_cli(capsys, ["align", *runs, "-o", out, "--json"])
    assert second.code == 0 and json.loads(second.out)["skipped"] is True
    third = run_cli(capsys, ["align", *runs, "-o", out, "--json", "--set", "align.k_nearest=3"])
    assert json.loads(third.out)["skipped"] is False


def test_align_table_and_incremental(runs, tmp_path, capsys):
    result = run_cli(capsys, ["align", runs[0], runs[1], "-o", tmp_path / "ab"])
    assert result.code == 0, result.err
    assert "fused (2 recordings)" in result.out and "inliers" in result.out
    more = run_cli(capsys, ["align", tmp_path / "ab", runs[2], "-o", tmp_path / "abc", "--json"])
    assert more.code == 0, more.err
    payload = json.loads(more.out)
    assert [r["sequence"] for r in payload["recordings"]] == ["a", "b", "c"]
    assert [e["mode"] for e in payload["incremental"]] == ["expanded"] and payload["warnings"] == []
    once = run_cli(capsys, ["align", *runs, "-o", tmp_path / "a-b-c", "--json"])
    assert json.loads(once.out)["nodes"] == payload["nodes"]
    assert (read_graph(tmp_path / "a-b-c").pose == read_graph(tmp_path / "abc").pose).all()
    table = run_cli(capsys, ["align", tmp_path / "ab", runs[2], "-o", tmp_path / "abc"])
    assert table.code == 0 and "re-aligned" in table.out and "warning" not in table.out
    again = run_cli(capsys, ["align", tmp_path / "ab", runs[2], "-o", tmp_path / "abc", "--json"])
    assert json.loads(again.out)["skipped"] is True


def test_incremental_fallback_warns(runs, tmp_path, capsys):
    """--no-expand, or a source that is gone: the aligned map is one input and the summary says so."""
    root = tmp_path / "copies"
    copies = [Path(shutil.copytree(r, root / r.name)) for r in runs]
    assert run_cli(capsys, ["align", copies[0], copies[1], "-o", tmp_path / "ab"]).code == 0
    forced = run_cli(capsys, ["align", tmp_path / "ab", copies[2], "-o", tmp_path / "abc", "--no-expand"])
    assert forced.code == 0, forced.err
    assert "warning:" in forced.out and "expansion turned off" in forced.out
    shutil.rmtree(copies[1])
    gone = run_cli(capsys, ["align", tmp_path / "ab", copies[2], "-o", tmp_path / "abc2", "--json"])
    assert gone.code == 0, gone.err
    payload = json.loads(gone.out)
    assert [e["mode"] for e in payload["incremental"]] == ["fallback"]
    assert len(payload["warnings"]) == 1 and "missing" in payload["warnings"][0]
    assert [r["sequence"] for r in payload["recordings"]] == ["a", "b", "c"]


def test_assume_same_frame(runs, tmp_path, capsys):
    result = run_cli(capsys, ["align", runs[0], runs[1], "-o", tmp_path / "ab", "--assume-same-frame", "--json"])
    assert result.code == 0, result.err
    assert json.loads(result.out)["inputs"][1]["estimated"] is False


def _one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("vtslam: error:") and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize(("case", "message"), [
    ("missing", "not a run folder"),
    ("no-graph", "not found"),
    ("single", "at least two"),
    ("bad-config", "align.k_nearest"),
])
def test_bad_input_exit_2_one_line_nothing_written(runs, tmp_path, capsys, case, message):
    out = tmp_path / "out"
    extra: list[str] = []
    graphs: list[Path] = [runs[0], runs[1]]
    if case == "missing":
        graphs = [runs[0], tmp_path / "absent"]
    elif case == "no-graph":
        (tmp_path / "empty").mkdir()
        graphs = [runs[0], tmp_path / "empty"]
    elif case == "single":
        graphs = [runs[0]]
    else:
        extra = ["--set", "align.k_nearest=0"]
    result = run_cli(capsys, ["align", *graphs, "-o", out, *extra])
    assert result.code == 2
    assert message in _one_error_line(result.err)
    assert not out.exists()


def test_unrelated_recordings_exit_1(runs, tmp_path, capsys):
    elsewhere = make_recording(make_world(seed=42), snake_route(make_world()), seed=5, sequence="elsewhere")
    other = write_recording(tmp_path / "elsewhere", elsewhere.graph)
    result = run_cli(capsys, ["align", runs[0], other, "-o", tmp_path / "out"])
    assert result.code == 1
    assert "elsewhere" in _one_error_line(result.err)
    assert not (tmp_path / "out").exists()


def test_later_commands_read_the_fused_folder(tmp_path, capsys):
    """plot map draws recordings and fused map; evaluate map scores the fused folder like any run."""
    world = make_world()
    runs = []
    for seed, (name, route, frame) in enumerate((("a", snake_route(world, "rows") + loop_route(world, 1), (0, 0, 0)),
                                                 ("b", snake_route(world, "cols"), (0.7, 3.0, 1.0)))):
        rec = make_recording(world, route, seed=seed, sequence=name, world_from_frame=frame, drift_m=0.15)
        runs.append(write_recording(tmp_path / name, rec.graph, per_frame=True))
    # The synthetic views depend on the place alone: rows and columns see one view (synthetic_maps.EITHER_WAY).
    either_way = ["--set", "align.appearance_max_turn_rad=null"]
    assert run_cli(capsys, ["align", *runs, "-o", tmp_path / "ab", *either_way]).code == 0
    plot = run_cli(capsys, ["plot", "map", tmp_path / "ab", "-o", tmp_path / "map.png"])
    assert plot.code == 0, plot.err
    assert (tmp_path / "map.png").read_bytes()[:4] == b"\x89PNG"
    scores = {}
    for name in ("a", "b", "ab"):
        result = run_cli(capsys, ["evaluate", "map", tmp_path / name, "--json"])
        assert result.code == 0, result.err
        scores[name] = json.loads(result.out)
    fused, singles = scores["ab"], [scores["a"], scores["b"]]
    assert fused["pose_frame"] == "aligned"
    assert fused["rooms_covered"] >= max(s["rooms_covered"] for s in singles)
    assert fused["ate_opt_m"] < sum(s["ate_opt_m"] for s in singles) / len(singles)
    assert fused["lc_precision"] >= 0.95
