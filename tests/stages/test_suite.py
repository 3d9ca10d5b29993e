"""``vtslam evaluate suite`` end to end on the small simulated office: spec validation, the render cache,
resuming, the baseline comparison and the report files."""

from __future__ import annotations

import contextlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.support.helpers import run_cli
from tests.support.html_page import Page, assert_self_contained
from vtslam_cli.errors import ConfigError, InputError
from vtslam_cli.io.descriptors import read_descriptors
from vtslam_cli.io.frames_table import read_frames
from vtslam_cli.stages import embed as embed_stage
from vtslam_cli.stages import suite

REPO = Path(__file__).resolve().parents[2]
#: small and fast: the test office at 160×120, the colour histogram instead of the CNN
FAST = ["label.detector=groundtruth", "embed.encoder=colour-logchroma", "simulate.width=160",
        "simulate.height=120"]


def _write_spec(folder: Path, trajectory: Path, **changes: object) -> Path:
    spec = {"name": "office", "recordings": [{"name": "office", "trajectory": str(trajectory)}],
            "conditions": ["cloudy"], "cameras": ["forward"], "odometry_noise": ["protocol"], "draws": [17],
            "set": FAST, "queries": str(REPO / "tests" / "data" / "queries.yaml"), "cache": "cache"}
    spec.update(changes)
    spec = {key: value for key, value in spec.items() if value is not None}  # None: the key left out
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "spec.yaml"
    path.write_text(yaml.safe_dump(spec, allow_unicode=True), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def suite_report(sim_office: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A spec and its report folder after one complete run."""
    folder = tmp_path_factory.mktemp("suite")
    spec = _write_spec(folder, sim_office)
    report = folder / "report"
    suite.run(suite.load_spec(spec), report)
    return spec, report


def test_unknown_key_missing_recording_and_bad_level_are_one_line_and_write_nothing(
    sim_office: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "report"
    cases = {
        "unknown key 'colour'": _write_spec(tmp_path / "a", sim_office, colour="red"),
        "does not exist": _write_spec(tmp_path / "b", tmp_path / "nowhere"),
        "'dusk' is not one of": _write_spec(tmp_path / "c", sim_office, conditions=["dusk"]),
    }
    for expected, spec in cases.items():
        result = run_cli(capsys, ["evaluate", "suite", spec, "-o", out])
        assert result.code == 2 and expected in result.err and len(result.err.strip().splitlines()) == 1
        assert not out.exists()


def test_odometry_levels_map_to_the_config_key(sim_office: Path, tmp_path: Path) -> None:
    plans = suite.plan_runs(suite.load_spec(_write_spec(tmp_path, sim_office, odometry_noise=["2x"])))
    assert plans[0].config["simulate"]["odometry_noise"] == "2x"
    default = suite.plan_runs(suite.load_spec(_write_spec(tmp_path / "d", sim_office, odometry_noise=None)))
    assert default[0].config["simulate"]["odometry_noise"] == "realistic"
    with pytest.raises(InputError, match="odometry_noise"):
        suite.load_spec(_write_spec(tmp_path / "b", sim_office, odometry_noise=["3x"]))


def test_a_recordings_own_overrides_follow_the_specs(sim_office: Path, tmp_path: Path) -> None:
    recording = {"name": "office", "trajectory": str(sim_office), "set": ["label.building=freiburg_a"]}
    plans = suite.plan_runs(suite.load_spec(_write_spec(tmp_path, sim_office, recordings=[recording])))
    assert plans[0].config["label"]["building"] == "freiburg_a"
    assert "stairs" in [room["name"] for room in plans[0].config["label"]["rooms"]]
    assert plans[0].config["label"]["detector"] == "groundtruth"  # the spec's set still applies
    for bad, message in (("label.building", "overrides"), (["label.building=nowhere"], "nowhere")):
        with pytest.raises((InputError, ConfigError), match=message):
            suite.load_spec(_write_spec(tmp_path / "bad", sim_office, recordings=[{**recording, "set": bad}]))


def test_suite_writes_figures_per_run_mean_and_worst_and_the_report_files(suite_report: tuple[Path, Path]) -> None:
    _, report = suite_report
    payload = json.loads((report / "suite.json").read_text(encoding="utf-8"))
    (record,) = payload["runs"]
    assert record["id"] == "office-cloudy-forward-protocol-17"
    for figure in ("segments.boundary_f1", "map.lc_recall", "map.ate_opt_m", "query.all.recall_at_1",
                   "labels.room_type_accuracy"):
        assert figure in record["figures"]
    assert 0 < record["figures"]["labels.room_type_accuracy"] <= 1
    assert set(payload["groups"]) == {"all forward", "cloudy forward"}
    stats = payload["recordings"]["office cloudy forward"]["segments.boundary_f1"]
    assert stats["mean"] == record["figures"]["segments.boundary_f1"] == stats["worst"]
    assert "| segments.boundary_f1 | higher |" in (report / "suite.md").read_text(encoding="utf-8")
    assert (report / record["run_dir"] / "evaluation.json").is_file()


def test_rerun_reuses_completed_runs_and_an_interrupted_run_is_redone(suite_report: tuple[Path, Path]) -> None:
    spec_path, report = suite_report
    spec = suite.load_spec(spec_path)
    renders = sorted((spec.cache_dir(report) / "renders").iterdir())
    assert len(renders) == 1
    stamp = renders[0].stat().st_mtime_ns
    assert suite.run(spec, report).ran == 0
    (report / "runs" / "office-cloudy-forward-protocol-17" / ".suite-done.json").unlink()  # as if killed
    again = suite.run(spec, report)
    assert again.ran == 1
    assert renders[0].stat().st_mtime_ns == stamp  # the render came from the cache


def test_render_cache_is_shared_across_reports(suite_report: tuple[Path, Path], tmp_path: Path) -> None:
    spec_path, report = suite_report
    spec = suite.load_spec(spec_path)
    before = sorted((spec.cache_dir(report) / "renders").iterdir())
    suite.run(spec, tmp_path / "another")
    assert sorted((spec.cache_dir(tmp_path / "another") / "renders").iterdir()) == before


def test_baseline_comparison_exits_3_per_regression_and_refuses_another_spec(
    suite_report: tuple[Path, Path], sim_office: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec_path, report = suite_report
    baseline = json.loads((report / "suite.json").read_text(encoding="utf-8"))
    same = run_cli(capsys, ["evaluate", "suite", spec_path, "-o", report, "--baseline", report / "suite.json"])
    assert same.code == 0 and "no regression" in same.out
    better = json.loads(json.dumps(baseline))
    row = better["recordings"]["office cloudy forward"]
    row["segments.purity"]["mean"] = row["segments.purity"]["mean"] + 0.5
    row["map.ate_opt_m"]["mean"] = row["map.ate_opt_m"]["mean"] + 5.0
    doctored = tmp_path / "baseline.json"
    doctored.write_text(json.dumps(better), encoding="utf-8")
    tolerance = tmp_path / "tolerance.yaml"
    tolerance.write_text("default: 0.05\nmeasures: {ate_opt_m: 0.5}\n", encoding="utf-8")
    regressed = run_cli(capsys, ["evaluate", "suite", spec_path, "-o", report, "--baseline", doctored,
                                 "--tolerance", tolerance])
    assert regressed.code == 3
    lines = [line for line in regressed.err.splitlines() if line.startswith("regression:")]
    assert len(lines) == 1 and "office cloudy forward: segments.purity" in lines[0]
    assert "(tolerance 0.05)" in lines[0]
    assert any("improvement: office cloudy forward: map.ate_opt_m" in line for line in regressed.out.splitlines())
    other = shutil.copy(spec_path, tmp_path / "other.yaml")
    other_spec = yaml.safe_load(Path(other).read_text(encoding="utf-8"))
    other_spec["draws"] = [17, 18]
    other_spec["cache"] = str(suite.load_spec(spec_path).cache_dir(report))
    Path(other).write_text(yaml.safe_dump(other_spec), encoding="utf-8")
    out = tmp_path / "fresh"
    refused = run_cli(capsys, ["evaluate", "suite", other, "-o", out, "--baseline", report / "suite.json"])
    assert refused.code == 2 and "another spec" in refused.err and not out.exists()


class _Interrupt(Exception):
    """Stands for the Ctrl-C or kill that stops a suite half-way."""


def test_a_suite_interrupted_in_its_second_run_resumes_where_it_stopped(
    suite_report: tuple[Path, Path], sim_office: Path, tmp_path: Path
) -> None:
    _, done = suite_report
    report = tmp_path / "report"
    shutil.copytree(done, report)  # the first draw is complete, as in the fixture
    spec = suite.load_spec(_write_spec(tmp_path / "spec", sim_office, draws=[17, 18],
                                       cache=str(suite.load_spec(suite_report[0]).cache_dir(done))))
    steps: list[str] = []

    def stop_in_segment(step: str) -> contextlib.AbstractContextManager[object]:
        steps.append(step)
        if step == "segment":
            raise _Interrupt  # killed after the second run's frames and descriptors were written
        return contextlib.nullcontext(lambda *_: None)

    with pytest.raises(_Interrupt):
        suite.run(spec, report, step_progress=stop_in_segment)
    second = report / "runs" / "office-cloudy-forward-protocol-18"
    assert (second / "descriptors.npz").is_file() and not (second / ".suite-done.json").exists()
    assert "simulate" in steps  # the second draw's odometry was redrawn (its images are the first draw's)
    resumed = suite.run(spec, report)
    assert resumed.ran == 1  # only the interrupted run; the first draw was reused
    payload = json.loads((report / "suite.json").read_text(encoding="utf-8"))
    assert [r["seed"] for r in payload["runs"]] == [17, 18]
    assert payload["recordings"]["office cloudy forward"]["map.nodes"]["n"] == 2


def test_levels_and_draws_share_one_render_and_its_descriptors(
    suite_report: tuple[Path, Path], sim_office: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec_path, done = suite_report
    cache, report = tmp_path / "cache", tmp_path / "report"
    shutil.copytree(suite.load_spec(spec_path).cache_dir(done), cache)
    shutil.copytree(done, report)  # protocol, draw 17 is complete, as in the fixture
    spec = suite.load_spec(_write_spec(tmp_path / "spec", sim_office, draws=[17, 18],
                                       odometry_noise=["protocol", "realistic"], cache=str(cache)))

    def no_encoder(*_: object, **__: object) -> None:
        raise AssertionError("the rendered images were encoded again")

    monkeypatch.setattr(embed_stage, "load_encoder", no_encoder)
    assert suite.run(spec, report).ran == 3
    assert len(list((cache / "renders").iterdir())) == 1
    runs = [report / "runs" / f"office-cloudy-forward-{level}-{seed}"
            for seed in (17, 18) for level in ("protocol", "realistic")]
    first, first_frames = read_descriptors(runs[0]), read_frames(runs[0])[0]
    for run in runs[1:]:
        found, frames = read_descriptors(run), read_frames(run)[0]
        assert np.array_equal(found.descriptors, first.descriptors) and np.array_equal(found.frame, first.frame)
        assert [Path(p).name for p in frames.image_path] == [Path(p).name for p in first_frames.image_path]
        assert Path(frames.image_path[0]).parent.parent.parent == cache / "renders"
        assert not np.allclose(frames.pose_odom, first_frames.pose_odom)  # each run has its own odometry


def test_the_cache_folder_comes_from_the_spec_then_the_environment(
    suite_report: tuple[Path, Path], sim_office: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec_path, _ = suite_report
    named = suite.load_spec(spec_path)
    monkeypatch.setenv(suite.CACHE_ENV, str(tmp_path / "env-cache"))
    assert named.cache_dir(tmp_path / "r") == named.cache
    unnamed = suite.load_spec(_write_spec(tmp_path / "s", sim_office, cache=None))
    assert unnamed.cache_dir(tmp_path / "r") == (tmp_path / "env-cache").resolve()
    monkeypatch.delenv(suite.CACHE_ENV)
    assert unnamed.cache_dir(tmp_path / "r") == (tmp_path / ".vtslam-cache").resolve()


def test_index_links_one_report_per_run_holding_every_figure_and_table(
    suite_report: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec_path, done = suite_report
    report = tmp_path / "report"
    shutil.copytree(done, report)  # complete runs written without a page (the stage API writes none)
    result = run_cli(capsys, ["evaluate", "suite", spec_path, "-o", report])
    assert result.code == 0, result.err
    index = Page()
    index.feed((report / "index.html").read_text(encoding="utf-8"))
    assert {"groups", "recordings (over draws)", "runs"} <= set(index.tables) and index.scripts == 0
    assert index.viewport
    payload = json.loads((report / "suite.json").read_text(encoding="utf-8"))
    assert index.links == [f"{r['run_dir']}/report.html" for r in payload["runs"]]
    for link in index.links:
        page = Page()
        page.feed((report / link).read_text(encoding="utf-8"))
        assert {"map", "lambda2", "segments", "keyframes"} <= set(page.figures)
        assert {"labels", "evaluate segments", "evaluate map", "evaluate query"} <= set(page.tables)
        assert_self_contained(page)


@pytest.mark.parametrize("name", ["part-a", "part-a-cloudy", "part-a-levels", "ci"])
def test_the_shipped_specs_load(name: str, cold_dir: Path) -> None:
    spec = suite.load_spec(REPO / "configs" / "suites" / f"{name}.yaml")
    assert spec.name == name and suite.plan_runs(spec)


def test_the_committed_ci_baseline_is_of_the_ci_spec(cold_dir: Path) -> None:
    """What .ci/run compares against: regenerate it with `make ci-baseline` whenever ci.yaml changes."""
    folder = REPO / "configs" / "suites"
    spec = suite.load_spec(folder / "ci.yaml")
    baseline = suite.load_baseline(folder / "ci-baseline.json", spec)
    assert [r["id"] for r in baseline["runs"]] == [p.run_id for p in suite.plan_runs(spec)]
    suite.load_tolerance(folder / "ci-tolerance.yaml")


def test_a_cached_render_is_held_by_one_run_at_a_time(tmp_path: Path) -> None:
    """Two suites on one cache: the second run of a render waits until the first has read its odometry."""
    import threading
    import time

    folder = tmp_path / "renders" / "freiburg-cloudy-forward-0123"
    order: list[str] = []
    inside, release = threading.Event(), threading.Event()

    def first() -> None:
        with suite.render_lock(folder):
            order.append("first in")
            inside.set()
            release.wait(10)
            order.append("first out")

    def second() -> None:
        inside.wait(10)
        with suite.render_lock(folder):
            order.append("second in")

    threads = [threading.Thread(target=first), threading.Thread(target=second)]
    for t in threads:
        t.start()
    inside.wait(10)
    time.sleep(0.3)  # room for the second run to get in, were the render not held
    assert order == ["first in"]
    release.set()
    for t in threads:
        t.join(10)
    assert order == ["first in", "first out", "second in"]
    assert not folder.exists() and not folder.parent.exists()  # the lock lies outside the renders
