"""One-file maps: export --format vtmap, and every map command taking the file where it takes a run folder."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from tests.support.helpers import run_cli
from tests.support.semantic_maps import write_world
from tests.support.synthetic_maps import loop_route, make_recording, make_world, snake_route, write_recording
from vtslam_cli.io.graph_store import read_graph
from vtslam_cli.io.vtmap import map_folder


@pytest.fixture(autouse=True)
def _cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("VTSLAM_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("VTSLAM_MAP", raising=False)


@pytest.fixture
def labelled_map(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[Path, Path]:
    run = write_world(tmp_path / "run")
    assert run_cli(capsys, ["label", run, "--detector", "groundtruth", "--json"]).code == 0
    packed = tmp_path / "floor2.vtmap"
    result = run_cli(capsys, ["export", run, "--format", "vtmap", "-o", packed])
    assert result.code == 0, result.err
    return run, packed


def _one_line_exit_2(result) -> str:
    assert result.code == 2, result.out + result.err
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.err, result.err
    return lines[0]


def test_vtmap_answers_as_its_run_folder(labelled_map: tuple[Path, Path], tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    run, packed = labelled_map
    with zipfile.ZipFile(packed) as archive:
        names = set(archive.namelist())
    assert {"vtmap.json", "nodes.parquet", "nodes.manifest.json", "labels.parquet", "node_descriptors.npz"} <= names
    from_run = json.loads(run_cli(capsys, ["query", run, "go to the kitchen", "--json"]).out)
    from_file = json.loads(run_cli(capsys, ["query", packed, "go to the kitchen", "--json"]).out)
    assert from_file == from_run
    route_run = run_cli(capsys, ["route", run, "take me to the toilet", "--from", "0,0", "--json"])
    route_file = run_cli(capsys, ["route", packed, "take me to the toilet", "--from", "0,0", "--json"])
    assert route_file.code == 0 and json.loads(route_file.out)["route"] == json.loads(route_run.out)["route"]
    plotted = run_cli(capsys, ["plot", "map", packed])
    assert plotted.code == 0, plotted.err
    assert (tmp_path / "floor2.map.png").read_bytes()[:4] == b"\x89PNG"
    exported = run_cli(capsys, ["export", packed, "--format", "json"])
    assert exported.code == 0 and (tmp_path / "floor2.graph.json").is_file()
    graph = read_graph(map_folder(packed))
    np.testing.assert_array_equal(graph.pose, read_graph(run).pose)


def test_vtslam_map_variable(labelled_map: tuple[Path, Path], capsys: pytest.CaptureFixture[str],
                             monkeypatch: pytest.MonkeyPatch) -> None:
    _, packed = labelled_map
    unset = run_cli(capsys, ["query", "go to the kitchen"])
    assert "VTSLAM_MAP is unset" in _one_line_exit_2(unset)
    monkeypatch.setenv("VTSLAM_MAP", str(packed))
    result = run_cli(capsys, ["query", "go to the kitchen", "--json"])
    assert result.code == 0, result.err
    assert json.loads(result.out)["accepted"] and f"VTSLAM_MAP = {packed}" in result.err
    route = run_cli(capsys, ["route", "take me to the toilet", "--from", "0,0", "--json"])
    assert route.code == 0 and json.loads(route.out)["route"]


@pytest.mark.parametrize("case", ["truncated", "foreign_zip", "not_zip", "altered", "missing"])
def test_truncated_or_foreign_map_file_one_line_exit_2(labelled_map: tuple[Path, Path], tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str], case: str) -> None:
    _, packed = labelled_map
    bad = tmp_path / "bad.vtmap"
    if case == "truncated":
        bad.write_bytes(packed.read_bytes()[: packed.stat().st_size // 2])
    elif case == "foreign_zip":
        with zipfile.ZipFile(bad, "w") as archive:
            archive.writestr("readme.txt", "hello")
    elif case == "not_zip":
        bad.write_text("nodes: []", encoding="utf-8")
    elif case == "altered":
        with zipfile.ZipFile(packed) as src, zipfile.ZipFile(bad, "w") as dst:
            for name in src.namelist():
                data = src.read(name)
                dst.writestr(name, data[:-10] + b"0123456789" if name == "edges.parquet" else data)
    for args in (["query", bad, "go to the kitchen"], ["plot", "map", bad], ["evaluate", "map", bad]):
        line = _one_line_exit_2(run_cli(capsys, args))
        assert str(bad) in line


def test_align_two_map_files_into_one(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    world = make_world()
    a = make_recording(world, snake_route(world, "rows") + loop_route(world, 1), seed=1, sequence="a")
    b = make_recording(world, snake_route(world, "cols"), seed=2, sequence="b", world_from_frame=(0.7, 3.0, 1.0))
    files = []
    for r in (a, b):
        run = write_recording(tmp_path / r.graph.sequence, r.graph)
        files.append(tmp_path / f"{r.graph.sequence}.vtmap")
        assert run_cli(capsys, ["export", run, "--format", "vtmap", "-o", files[-1]]).code == 0
    result = run_cli(capsys, ["align", *files, "-o", tmp_path / "both.vtmap", "--json"])
    assert result.code == 0, result.err
    payload = json.loads(result.out)
    assert payload["out"] == str(tmp_path / "both.vtmap") and Path(payload["figure"]).is_file()
    folder = run_cli(capsys, ["align", tmp_path / "a", tmp_path / "b", "-o", tmp_path / "both", "--json"])
    fused = read_graph(map_folder(tmp_path / "both.vtmap"))
    assert fused.num_nodes == json.loads(folder.out)["nodes"] == payload["nodes"]
    np.testing.assert_allclose(fused.pose, read_graph(tmp_path / "both").pose)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_label_a_map_file_in_place(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A map packed before labelling (a fused map from align, say) is labelled in the file; again: up to date."""
    run = write_world(tmp_path / "run")
    packed = tmp_path / "floor2.vtmap"
    assert run_cli(capsys, ["export", run, "--format", "vtmap", "-o", packed]).code == 0
    unlabelled = run_cli(capsys, ["query", packed, "go to the kitchen"])
    assert f"{packed}: the map has no labels.parquet; run `vtslam label {packed}`" in _one_line_exit_2(unlabelled)
    first = run_cli(capsys, ["label", packed, "--detector", "groundtruth", "--json"])
    assert first.code == 0, first.err
    assert json.loads(first.out)["skipped"] is False and json.loads(first.out)["labels"] == str(packed)
    with zipfile.ZipFile(packed) as archive:
        assert "labels.parquet" in archive.namelist()
    assert run_cli(capsys, ["query", packed, "go to the kitchen", "--json"]).code == 0
    again = run_cli(capsys, ["label", packed, "--detector", "groundtruth", "--json"])
    assert json.loads(again.out)["skipped"] is True
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cache", "floor2.vtmap", "run"]
