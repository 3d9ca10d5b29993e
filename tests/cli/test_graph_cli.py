import json
from pathlib import Path

import networkx as nx
import pytest

from tests.support.graph_world import make_world, write_run
from tests.support.helpers import run_cli
from vtslam_cli.io.graph_store import read_decisions
from vtslam_cli.io.schemas import NODES, SEGMENTS


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_run(make_world(rooms_per_side=2, laps=2, seed=11), tmp_path_factory.mktemp("cli") / "run")


def test_build_graph_twice_skips(built: Path, capsys: pytest.CaptureFixture[str]) -> None:
    first = run_cli(capsys, ["build-graph", built, "--json"])
    assert first.code == 0, first.err
    payload = json.loads(first.out)
    assert payload["pose_frame"] == "odometry" and payload["nodes"] > 0 and payload["skipped"] is False
    second = json.loads(run_cli(capsys, ["build-graph", built, "--json"]).out)
    assert second["skipped"] is True and second["nodes"] == payload["nodes"]
    table = run_cli(capsys, ["build-graph", built])
    assert table.code == 0 and "up to date" in " ".join(table.out.split())


def test_poses_gt_and_a_bad_choice(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = write_run(make_world(rooms_per_side=2, laps=1, seed=3), tmp_path / "run")
    result = run_cli(capsys, ["build-graph", run, "--poses", "gt", "--json"])
    assert result.code == 0 and json.loads(result.out)["pose_frame"] == "gt"
    bad = run_cli(capsys, ["build-graph", run, "--poses", "wheel"])
    assert bad.code == 2 and "auto, odometry, gt" in bad.err


def test_evaluate_map_json_and_table(built: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli(capsys, ["build-graph", built]).code == 0
    result = run_cli(capsys, ["evaluate", "map", built, "--json"])
    assert result.code == 0, result.err
    payload = json.loads(result.out)
    for key in ("rooms_covered", "node_purity", "nodes_per_room_instance", "doorway_coverage", "lc_precision",
                "lc_recall", "lc_f1", "false_merge_rate", "ate_raw_m", "ate_opt_m", "edges_through_walls",
                "map_bytes", "same_facing_share", "revisit_segments_same_facing", "lc_precision_segments",
                "lc_recall_segments", "lc_true_positives_segments", "loop_closures_unpaired",
                "lc_pair_gt_distance_median_m", "lc_pair_gt_distance_max_m"):
        assert key in payload
    assert payload["map_bytes"] > 0 and payload["lc_precision"] >= 0.9
    table = run_cli(capsys, ["evaluate", "map", built])
    assert table.code == 0 and "loop-closure precision" in table.out and "(segments)" in table.out


def test_explain(built: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli(capsys, ["build-graph", built]).code == 0
    result = run_cli(capsys, ["explain", built, "--node", "0", "--json"])
    assert result.code == 0, result.err
    payload = json.loads(result.out)
    assert payload["node"] == 0 and payload["decisions"][0]["kind"] == "first"
    text = run_cli(capsys, ["explain", built, "--node", "0"])
    assert text.code == 0 and "first place of the map" in text.out
    loop = next(d for d in read_decisions(built) if d.accepted)
    shown = json.loads(run_cli(capsys, ["explain", built, "--node", str(loop.node), "--json"]).out)
    own = next(d for d in shown["decisions"] if d["segment"] == loop.segment)
    assert (own["frame_new"], own["frame_old"]) == (loop.frame_new, loop.frame_old) and loop.frame_old >= 0
    text = run_cli(capsys, ["explain", built, "--node", str(loop.node)])
    assert f"matched frames new {loop.frame_new} / old {loop.frame_old}" in " ".join(text.out.split())
    missing = run_cli(capsys, ["explain", built, "--node", "999"])
    assert missing.code == 2 and "not in the graph" in missing.err


def test_export_is_read_by_networkx(built: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli(capsys, ["build-graph", built]).code == 0
    nodes = json.loads(run_cli(capsys, ["build-graph", built, "--json"]).out)["nodes"]
    assert run_cli(capsys, ["export", built, "--format", "graphml"]).code == 0
    g = nx.read_graphml(built / "graph.graphml")
    assert g.number_of_nodes() == nodes
    some = next(iter(g.nodes(data=True)))[1]
    assert {"x", "y", "theta", "keyframes"} <= set(some)
    assert {d["kind"] for _, _, d in g.edges(data=True)} <= {"sequential", "loop", "proximity", "rewired"}
    out = built / "g.json"
    assert run_cli(capsys, ["export", built, "--format", "json", "-o", out]).code == 0
    h = nx.node_link_graph(json.loads(out.read_text()), edges="edges")
    assert h.number_of_nodes() == nodes and h.number_of_edges() == g.number_of_edges()
    bad = run_cli(capsys, ["export", built, "--format", "dot"])
    assert bad.code == 2


def test_plot_map(built: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli(capsys, ["build-graph", built]).code == 0
    result = run_cli(capsys, ["plot", "map", built, "-o", built / "m.png"])
    assert result.code == 0, result.err
    assert (built / "m.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("case", ["absent", "no-segments", "truncated-segments"])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                    case: str) -> None:
    run = tmp_path / "run"
    if case != "absent":
        write_run(make_world(rooms_per_side=2, laps=1, seed=3), run)
        path = SEGMENTS.path(run)
        if case == "no-segments":
            path.unlink()
        else:
            path.write_bytes(path.read_bytes()[:40])
    result = run_cli(capsys, ["build-graph", run])
    assert result.code == 2
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("vtslam: error:"), result.err
    assert not NODES.path(run).exists()
