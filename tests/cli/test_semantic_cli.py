import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.support.helpers import run_cli
from tests.support.semantic_maps import write_world

QUERIES = Path(__file__).resolve().parents[1] / "data" / "queries.yaml"


@pytest.fixture
def labelled(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> Path:
    run = write_world(tmp_path / "run")
    result = run_cli(capsys, ["label", run, "--detector", "groundtruth", "--json"])
    assert result.code == 0, result.err
    return run


def test_label_twice_skips(labelled: Path, capsys: pytest.CaptureFixture[str]) -> None:
    second = run_cli(capsys, ["label", labelled, "--detector", "groundtruth", "--json"])
    payload = json.loads(second.out)
    assert second.code == 0 and payload["skipped"] is True and payload["nodes"] == 18
    assert "kitchen" in payload["room_types"] and payload["frames"] == "keyframes"  # the world has no segments
    table = run_cli(capsys, ["label", labelled, "--detector", "groundtruth", "--overwrite"])
    assert table.code == 0 and "labels.parquet" in table.out


def test_query_json_and_table(labelled: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, ["query", labelled, "llévame al baño", "--json", "--top-k", "2"])
    assert result.code == 0, result.err
    payload = json.loads(result.out)
    assert payload["accepted"] and len(payload["matches"]) == 2
    assert payload["matches"][0]["category"] == "TL" and "toilet" in payload["matches"][0]["objects"]
    assert {u["concept"].split(":")[0] for u in payload["understood"]} <= {"room", "object"}
    # --top-k is query.top_k, given over --set as every command's flags are
    flagged = run_cli(capsys, ["query", labelled, "llévame al baño", "--json", "-k", "1", "--set", "query.top_k=4"])
    assert len(json.loads(flagged.out)["matches"]) == 1
    table = run_cli(capsys, ["query", labelled, "go to the kitchen"])
    assert table.code == 0 and "kitchen (room)" in table.out and "understood as" in table.out


def test_query_rejected_exits_1(labelled: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, ["query", labelled, "go to the swimming pool"])
    assert result.code == 1
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and "no place in this map matches" in lines[0]
    as_json = run_cli(capsys, ["query", labelled, "go to the swimming pool", "--json"])
    assert as_json.code == 1 and json.loads(as_json.out)["accepted"] is False


def test_a_cold_query_loads_no_heavy_library(labelled: Path) -> None:
    """The cold ``vtslam query`` budget (3 s) has no room for torch, OpenCV or scipy (0.4 s for scipy.sparse alone)."""
    snippet = (
        "import sys\n"
        "from vtslam_cli.cli.main import main\n"
        "code = main(['query', sys.argv[1], 'take me to the toilet', '--json'])\n"
        "heavy = sorted(m for m in ('torch', 'cv2', 'scipy') if m in sys.modules)\n"
        "print(code, ','.join(heavy) or '-', file=sys.stderr)\n"
    )
    done = subprocess.run([sys.executable, "-c", snippet, str(labelled)], capture_output=True, text=True, check=False)
    assert done.stderr.strip().splitlines()[-1] == "0 -", done.stderr[-500:]


def test_route_json_and_plot(labelled: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "route.png"
    result = run_cli(capsys, ["route", labelled, "take me to the toilet", "--from", "0,0", "--plot", png, "--json"])
    assert result.code == 0, result.err
    payload = json.loads(result.out)
    assert payload["route"][0] == payload["start"] and payload["route"][-1] == payload["goal"]
    assert payload["length_m"] > 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # A position starts at the nearest node, and the answer says how far that is.
    start_xy = np.array(payload["positions"][0])
    assert payload["start_xy"] == [0.0, 0.0]
    assert payload["start_offset_m"] == pytest.approx(float(np.linalg.norm(start_xy)), abs=1e-3)
    table = run_cli(capsys, ["route", labelled, "ve a la cocina", "--from", "3"])
    assert table.code == 0 and "node 3" in table.out
    assert json.loads(run_cli(capsys, ["route", labelled, "ve a la cocina", "--from", "3", "--json"]).out)[
        "start_offset_m"] is None


def test_plot_map_annotates_nodes_with_their_objects(labelled: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    plain = run_cli(capsys, ["plot", "map", labelled, "-o", tmp_path / "plain.png"])
    annotated = run_cli(capsys, ["plot", "map", labelled, "--objects", "-o", tmp_path / "objects.png"])
    assert plain.code == 0 and annotated.code == 0, annotated.err
    assert (tmp_path / "objects.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "objects.png").read_bytes() != (tmp_path / "plain.png").read_bytes()
    unlabelled = write_world(tmp_path / "unlabelled")
    refused = run_cli(capsys, ["plot", "map", unlabelled, "--objects", "-o", tmp_path / "none.png"])
    assert refused.code == 2 and "vtslam label" in refused.err and not (tmp_path / "none.png").exists()


def test_evaluate_query(labelled: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, ["evaluate", "query", labelled, QUERIES, "--json"])
    assert result.code == 0, result.err
    payload = json.loads(result.out)
    assert set(payload["languages"]) == {"en", "es", "all"}
    for lang in ("en", "es"):
        assert payload["languages"][lang]["recall_at_1"] >= 0.9
    assert payload["languages"]["all"]["rejection_auroc"] >= 0.9
    assert payload["languages"]["all"]["curve"][0]["coverage"] > 0
    table = run_cli(capsys, ["evaluate", "query", labelled, QUERIES])
    assert table.code == 0 and "R@1" in table.out


def test_evaluate_labels(labelled: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, ["evaluate", "labels", labelled, "--json"])
    assert result.code == 0, result.err
    payload = json.loads(result.out)
    assert payload["nodes"] == 18 and 0 < payload["scored"] <= 18
    assert payload["room_type_accuracy"] == pytest.approx(payload["correct"] / payload["scored"])
    assert sum(n for *_, n in payload["confusion"]) == payload["scored"] - payload["correct"]
    table = run_cli(capsys, ["evaluate", "labels", labelled])
    assert table.code == 0 and "room-type accuracy" in table.out


@pytest.mark.parametrize("args", [
    ["evaluate", "labels", "{missing}"],
    ["query", "{missing}", "kitchen"],
    ["query", "{run}", "kitchen", "--set", "query.temperature=-1"],
    ["route", "{run}", "kitchen", "--from", "x"],
    ["route", "{run}", "kitchen", "--from", "4242"],
    ["route", "{run}", "kitchen", "--from", "nan,0"],
    ["evaluate", "query", "{run}", "{missing}"],
    ["label", "{run}", "--detector", "yolo"],
    ["label", "{run}", "--detector", "yolo-onnx:{missing}"],
])
def test_bad_input_one_line_exit_2(labelled: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                   args: list[str]) -> None:
    before = sorted(p.name for p in labelled.iterdir())
    filled = [a.format(run=labelled, missing=tmp_path / "absent") for a in args]
    result = run_cli(capsys, filled)
    assert result.code == 2, (result.out, result.err)
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("vtslam: error:") and "Traceback" not in result.err
    assert sorted(p.name for p in labelled.iterdir()) == before


def test_label_on_unlabelled_graph_without_ground_truth(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = write_world(tmp_path / "run", with_objects=False)
    result = run_cli(capsys, ["label", run, "--detector", "groundtruth"])
    assert result.code == 2 and "groundtruth" in result.err
    assert not (run / "labels.parquet").exists()
