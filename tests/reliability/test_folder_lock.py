"""The run-folder lock: one writer at a time, the holder named, a dead holder's lock taken over."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.datasets import make_cold
from tests.support.helpers import run_cli
from vtslam_cli.errors import ArtefactError
from vtslam_cli.io.artefacts import LOCK_FILE, folder_lock
from vtslam_cli.io.frames_table import read_frames


def _dead_pid() -> int:
    """The pid of a process that has exited (and been reaped)."""
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def _hold(folder: Path) -> subprocess.Popen[str]:
    """Another process holding ``folder``'s lock until its stdin closes."""
    code = ("import sys; from pathlib import Path; from vtslam_cli.io.artefacts import folder_lock\n"
            f"with folder_lock(Path({str(folder)!r})):\n    print('held', flush=True); sys.stdin.read()")
    holder = subprocess.Popen([sys.executable, "-c", code, "run", "ds", "-o", "elsewhere"], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
    return holder


def test_second_writer_is_refused_naming_the_holder(tmp_path: Path) -> None:
    holder = _hold(tmp_path / "run")
    try:
        refused = pytest.raises(ArtefactError, match=rf"being written by process {holder.pid} \(vtslam run ds -o")
        with refused, folder_lock(tmp_path / "run"):
            pass
    finally:
        holder.communicate("")
    with folder_lock(tmp_path / "run"):  # released when its holder finished
        pass


def test_stale_lock_of_a_dead_process_is_taken_over(tmp_path: Path) -> None:
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / LOCK_FILE).write_text(json.dumps({"pid": _dead_pid(), "command": "vtslam run x"}))
    with folder_lock(tmp_path / "run"):
        assert json.loads((tmp_path / "run" / LOCK_FILE).read_text())["pid"] == os.getpid()
    assert not (tmp_path / "run" / LOCK_FILE).exists()


def test_reentrant_within_a_process(tmp_path: Path) -> None:
    with folder_lock(tmp_path / "run"), folder_lock(tmp_path / "run"):
        assert (tmp_path / "run" / LOCK_FILE).exists()
    assert not (tmp_path / "run" / LOCK_FILE).exists()


def test_refused_input_leaves_no_empty_folder(tmp_path: Path) -> None:
    with pytest.raises(ArtefactError), folder_lock(tmp_path / "new"):
        raise ArtefactError("refused")
    assert not (tmp_path / "new").exists()


def test_cli_writer_refused_while_reader_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = make_cold(tmp_path / "seq")
    assert run_cli(capsys, ["frames", seq, "-o", tmp_path / "run"]).code == 0
    holder = _hold(tmp_path / "run")
    try:
        refused = run_cli(capsys, ["frames", seq, "-o", tmp_path / "run", "--overwrite"])
        assert refused.code == 2 and f"being written by process {holder.pid}" in refused.err
        assert len(refused.err.strip().splitlines()) == 1
        assert len(read_frames(tmp_path / "run")[0]) == 6  # a reader takes no lock
    finally:
        holder.communicate("")


def test_vtslam_run_holds_the_lock_between_its_steps(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A second ``vtslam run`` must not slip in between two steps of the first (it did: each step locked alone)."""
    from vtslam_cli.io.config import load_config
    from vtslam_cli.stages import frames as frames_stage
    from vtslam_cli.stages import pipeline
    from vtslam_cli.stages.pipeline import Step

    seen: list[int | None] = []
    real = frames_stage.run

    def frames_then_look(*args: object, **kwargs: object) -> object:
        out = real(*args, **kwargs)  # type: ignore[arg-type]
        lock = tmp_path / "run" / LOCK_FILE
        seen.append(json.loads(lock.read_text())["pid"] if lock.exists() else None)
        return out

    monkeypatch.setattr(frames_stage, "run", frames_then_look)
    pipeline.run(load_config(), make_cold(tmp_path / "seq"), tmp_path / "run", until=Step.FRAMES)
    assert seen == [os.getpid()]
    assert not (tmp_path / "run" / LOCK_FILE).exists()
