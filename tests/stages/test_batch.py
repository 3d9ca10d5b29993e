"""``vtslam batch``: the batch file, failures that do not stop the others, and the same artefacts on every executor."""

from __future__ import annotations

import builtins
import json
import os
import re
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.support.helpers import run_cli
from vtslam_cli.errors import InputError
from vtslam_cli.io.batch_spec import read_batch_spec, unique_names
from vtslam_cli.stages import batch as batch_stage
from vtslam_cli.stages.executors import LocalExecutor, make_executor

#: Two 60-frame recordings of the test office (tests/simdata.py), maps on ground-truth poses so they can be fused.
TINY_FRAMES = "simulate.frames=60"
SETTINGS = ["label.detector=groundtruth", "graph.poses=gt"]


@pytest.fixture(scope="module")
def tiny_recordings(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """Two tiny renders of one office (two routes) and a dataset folder without images."""
    from tests.support.simdata import SIM_REVISIT_SETTINGS, render_sim_office

    root = tmp_path_factory.mktemp("batch")
    first = render_sim_office(root / "data" / "office_cloudy", TINY_FRAMES)
    second = render_sim_office(root / "data" / "office_sunny", TINY_FRAMES, *SIM_REVISIT_SETTINGS)
    broken = root / "data" / "no_images"
    (broken / "std_cam").mkdir(parents=True)
    return first, second, broken


def _spec(path: Path, datasets: list[Path], *, fuse: bool = True, settings: tuple[str, ...] = ()) -> Path:
    lines = [f"set: {json.dumps([*SETTINGS, *settings])}", "recordings:", *[f"  - {d}" for d in datasets]]
    if fuse:
        lines += ["fuse:", "  office: {recordings: [office_cloudy, office_sunny], assume_same_frame: true}"]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_names_are_the_folders_and_duplicates_get_their_parent(tmp_path: Path) -> None:
    a, b, c = tmp_path / "lab1" / "seq", tmp_path / "lab2" / "seq", tmp_path / "lab2" / "other"
    assert unique_names([a, b, c]) == ["lab1-seq", "lab2-seq", "other"]
    assert unique_names([a, a]) == ["lab1-seq", "lab1-seq-2"]


@pytest.mark.parametrize(("text", "message"), [
    ("recordings: []", "non-empty list"),
    ("recordings: [missing]", "does not exist"),
    ("recordings: [{dataset: d, colour: red}]", "unknown key(s) colour"),
    ("recordings: [{dataset: d, name: x}, {dataset: d, name: x}]", "used twice: x"),
    ("recordings: [d]\nfuse: {m: [d, nope]}", "unknown recording(s) nope"),
    ("recordings: [d]\nfuse: {d: [d, d]}", "also a recording's name"),
    ("recordings: [d\n", "not valid YAML"),
    ("recording: [d]", "unknown key(s) recording"),
])
def test_a_bad_batch_file_is_one_line(tmp_path: Path, text: str, message: str) -> None:
    (tmp_path / "d").mkdir()
    path = tmp_path / "batch.yaml"
    path.write_text(text + "\n", encoding="utf-8")
    with pytest.raises(InputError, match=re.escape(message)) as raised:
        read_batch_spec(path)
    assert "\n" not in str(raised.value)


def test_paths_are_relative_to_the_batch_file_and_config_layers(tmp_path: Path) -> None:
    (tmp_path / "seq").mkdir()
    (tmp_path / "mine.yaml").write_text("embed:\n  batch_size: 4\n", encoding="utf-8")
    path = tmp_path / "batch.yaml"
    path.write_text("config: [mine.yaml]\nset: {embed.workers: 1}\nrecordings:\n"
                    "  - {dataset: seq, set: [embed.batch_size=8]}\n", encoding="utf-8")
    spec = read_batch_spec(path)
    (recording,) = spec.recordings
    assert recording.dataset == tmp_path / "seq" and recording.name == "seq"
    plan = batch_stage.plan(spec, tmp_path / "out", overrides=["embed.workers=0"])
    embed = plan.jobs[0].config["embed"]
    assert embed["batch_size"] == 8 and embed["workers"] == 0  # the recording's --set over the file, CLI's last
    with pytest.raises(InputError, match=r"graph\.nope"):
        batch_stage.plan(spec, tmp_path / "out", overrides=["graph.nope=1"])
    assert not (tmp_path / "out").exists()


def test_ray_executor_without_ray_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    real_import = builtins.__import__

    def no_ray(name: str, *args: object, **kwargs: object) -> object:
        if name == "ray" or name.startswith("ray."):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(InputError, match=r"pip install 'vtslam\[ray\]'"):
        make_executor("ray")
    with pytest.raises(InputError, match="local or ray"):
        make_executor("slurm")


def test_batch_maps_each_recording_reports_a_failure_and_fuses(
    tiny_recordings: tuple[Path, Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = _spec(tmp_path / "batch.yaml", list(tiny_recordings))
    out = tmp_path / "out"
    first = run_cli(capsys, ["batch", spec, "-o", out, "--until", "build-graph", "--json"])
    assert first.code == 1, first.err  # one recording failed, the others went on
    report = json.loads(first.out)
    status = {r["name"]: r["status"] for r in report["recordings"]}
    assert status == {"office_cloudy": "done", "office_sunny": "done", "no_images": "failed"}
    failed = next(r for r in report["recordings"] if r["name"] == "no_images")
    assert "no images" in failed["error"] and "\n" not in failed["error"]
    for name in ("office_cloudy", "office_sunny"):
        assert (out / name / "nodes.parquet").is_file() and (out / name / "descriptors.npz").is_file()
    (fused,) = report["fused"]
    assert fused["error"] is None and fused["nodes"] > 0 and (out / "office" / "nodes.parquet").is_file()
    again = json.loads(run_cli(capsys, ["batch", spec, "-o", out, "--until", "build-graph", "--json"]).out)
    assert [r["status"] for r in again["recordings"]] == ["up to date", "up to date", "failed"]
    assert again["fused"][0]["skipped"]


def test_a_bad_batch_file_exits_2_and_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "seq").mkdir()
    spec = tmp_path / "batch.yaml"
    spec.write_text("recordings: [seq]\n", encoding="utf-8")
    out = tmp_path / "out"
    result = run_cli(capsys, ["batch", spec, "-o", out, "--set", "segment.nope=3"])
    assert result.code == 2 and "segment.nope" in result.err and len(result.err.strip().splitlines()) == 1
    assert not out.exists()


# --- the same artefacts whatever the executor ---------------------------------------------------------------

def _manifest(path: Path, root: Path, *, checksums: bool) -> dict:
    text = path.read_text(encoding="utf-8").replace(str(root.resolve()), "OUT").replace(str(root), "OUT")
    manifest = json.loads(text)
    manifest.pop("created", None)
    if not checksums:  # float arrays that differ in the last bits have other checksums, and so do their consumers
        manifest.pop("sha256", None)
        manifest.pop("inputs", None)
    return manifest


def _close(a: np.ndarray, b: np.ndarray, exact: bool) -> bool:
    if a.dtype.kind == "f" and not exact:
        return a.shape == b.shape and np.allclose(a, b, rtol=1e-5, atol=1e-6, equal_nan=True)
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def assert_same_artefacts(run_a: Path, root_a: Path, run_b: Path, root_b: Path, *, exact: bool) -> None:
    """Every artefact of two run folders: same files, table contents, arrays and manifests (less the time written)."""
    names = sorted(p.name for p in run_a.iterdir())
    assert names == sorted(p.name for p in run_b.iterdir())
    for name in names:
        a, b = run_a / name, run_b / name
        if name.endswith(".json"):
            assert _manifest(a, root_a, checksums=exact) == _manifest(b, root_b, checksums=exact), name
        elif name.endswith(".parquet"):
            table_a, table_b = pq.read_table(a), pq.read_table(b)
            assert table_a.schema.equals(table_b.schema), name
            for column in table_a.column_names:
                values_a, values_b = table_a[column].to_pylist(), table_b[column].to_pylist()
                try:
                    same = _close(np.asarray(values_a, dtype=float), np.asarray(values_b, dtype=float), exact)
                except (TypeError, ValueError):  # strings, lists of ragged lengths: compare as they are
                    same = values_a == values_b
                assert same, f"{name}:{column}"
        elif name.endswith(".npz"):
            with np.load(a) as arrays_a, np.load(b) as arrays_b:
                assert sorted(arrays_a.files) == sorted(arrays_b.files), name
                for key in arrays_a.files:
                    assert _close(arrays_a[key], arrays_b[key], exact), f"{name}:{key}"
        else:
            assert a.read_bytes() == b.read_bytes(), name


def _start_local_ray():
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'vtslam[ray]')")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=256 * 1024**2)
    return ray


def test_serial_and_a_local_ray_cluster_write_the_same_artefacts(
    tiny_recordings: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    """make test's executor comparison: every artefact of a serial batch and of a local Ray cluster of two CPUs
    (frames and the later stages as Ray tasks, embed on Ray Data actors), byte for byte. The colour encoder
    runs no torch, so no thread count can move a bit; the slow test below compares the default encoder."""
    spec = read_batch_spec(_spec(tmp_path / "batch.yaml", list(tiny_recordings[:2]),
                                 settings=("embed.encoder=colour-logchroma",)))
    serial = batch_stage.run(batch_stage.plan(spec, tmp_path / "serial"), LocalExecutor(1))
    assert serial.failed == 0, [r.error for r in serial.recordings] + [f.error for f in serial.fused]
    ray = _start_local_ray()
    try:
        on_ray = batch_stage.run(batch_stage.plan(spec, tmp_path / "ray"), make_executor("ray"))
    finally:
        ray.shutdown()
    assert on_ray.failed == 0, [r.error for r in on_ray.recordings] + [f.error for f in on_ray.fused]
    assert [r.reports[-1].step.value for r in on_ray.recordings] == ["label", "label"]
    for name in ("office_cloudy", "office_sunny", "office"):
        assert_same_artefacts(tmp_path / "serial" / name, tmp_path / "serial", tmp_path / "ray" / name,
                              tmp_path / "ray", exact=True)


@pytest.mark.slow
def test_local_processes_and_ray_write_the_same_artefacts(
    tiny_recordings: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    """Serial, two local processes and a local Ray cluster of two CPUs. Two processes and Ray's actor each run
    torch on one thread, so their artefacts are identical; the serial run's two threads sum float32 in
    another order, so its floats agree to 1e-6 and every discrete result (segments, nodes, edges) is equal."""
    spec = read_batch_spec(_spec(tmp_path / "batch.yaml", list(tiny_recordings[:2])))
    outs = {kind: tmp_path / kind for kind in ("serial", "processes", "ray")}
    executors = {"serial": LocalExecutor(1), "processes": LocalExecutor(2)}
    try:
        import ray
    except ImportError:
        ray = None
    for kind, executor in executors.items():
        outputs = batch_stage.run(batch_stage.plan(spec, outs[kind]), executor)
        assert outputs.failed == 0, [r.error for r in outputs.recordings] + [f.error for f in outputs.fused]
    for name in ("office_cloudy", "office_sunny", "office"):
        assert_same_artefacts(outs["serial"] / name, outs["serial"], outs["processes"] / name, outs["processes"],
                              exact=False)
    if ray is None:
        pytest.skip("ray is not installed (pip install 'vtslam[ray]'): compared serial and local processes only")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=256 * 1024**2)
    try:
        outputs = batch_stage.run(batch_stage.plan(spec, outs["ray"]), make_executor("ray"))
    finally:
        ray.shutdown()
    assert outputs.failed == 0, [r.error for r in outputs.recordings] + [f.error for f in outputs.fused]
    for name in ("office_cloudy", "office_sunny", "office"):
        assert_same_artefacts(outs["processes"] / name, outs["processes"], outs["ray"] / name, outs["ray"],
                              exact=True)


def test_a_local_ray_clusters_workers_start_with_one_malloc_arena() -> None:
    """Ray Data calls the encoder from a second thread, which embeds 2.2x slower without it (vtslam_cli.allocator):
    the setting must be in each worker's environment from its start, where glibc reads it."""
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'vtslam[ray]')")
    from vtslam_cli.allocator import GLIBC_TUNABLES
    from vtslam_cli.stages.ray_executor import RayExecutor

    def start_environment() -> str:
        import os

        with open(f"/proc/{os.getpid()}/environ", "rb") as handle:
            return handle.read().decode(errors="replace")

    before = os.environ.get("GLIBC_TUNABLES")
    RayExecutor(workers=1).connect()
    try:
        seen = ray.get(ray.remote(start_environment).remote())
    finally:
        ray.shutdown()
    assert f"GLIBC_TUNABLES={GLIBC_TUNABLES}" in seen.split("\0")
    assert os.environ.get("GLIBC_TUNABLES") == before  # the driver's own environment is left as it was
