"""Full disk, read-only output, permission denied, ``-o`` on a file, unreadable manifests: one line, exit 2."""

import errno
import json
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from tests.support.datasets import make_cold
from tests.support.helpers import run_cli
from vtslam_cli.errors import ArtefactError
from vtslam_cli.io import artefacts
from vtslam_cli.io.artefacts import atomic_path, check_writable, read_manifest, write_arrays, write_table
from vtslam_cli.io.descriptors import ChunkStore

COMMON = {"schema_version": 1, "stage": "t", "config": {}, "inputs": {}}


def _refuse_writes(monkeypatch: pytest.MonkeyPatch, code: int, after: int = 0) -> None:
    """From the ``after``-th rename on, every atomic write fails as a full (or read-only …) disk would."""
    calls = {"n": 0}
    real = os.replace

    def replace(src: str | Path, dst: str | Path) -> None:
        calls["n"] += 1
        if calls["n"] > after:
            raise OSError(code, os.strerror(code), str(src))
        real(src, dst)

    monkeypatch.setattr(artefacts.os, "replace", replace)


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS, errno.EACCES])
def test_atomic_write_refused_names_the_file_and_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, code: int
) -> None:
    _refuse_writes(monkeypatch, code)
    with pytest.raises(ArtefactError, match=rf"t\.parquet: cannot write t\.parquet \({os.strerror(code)}\)"):
        write_table(tmp_path / "t.parquet", pa.table({"a": [1]}), artefact="t", **COMMON)
    assert list(tmp_path.iterdir()) == []


def test_kept_artefact_is_untouched_when_its_rewrite_fails(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    write_arrays(tmp_path / "a.npz", {"x": np.arange(3)}, artefact="a", **COMMON)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    _refuse_writes(monkeypatch, errno.ENOSPC)
    with pytest.raises(ArtefactError, match="No space left"):
        write_arrays(tmp_path / "a.npz", {"x": np.arange(4)}, artefact="a", **COMMON)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_output_that_is_a_file(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(ArtefactError, match="exists and is not a folder"):
        check_writable(tmp_path / "f")


def test_temporaries_of_dead_processes_go_with_the_next_write(tmp_path: Path) -> None:
    dead = tmp_path / ".descriptors.npz.tmp-999999999"
    dead.write_bytes(b"half")
    alive = tmp_path / f".other.npz.tmp-{os.getppid()}"
    alive.write_bytes(b"in use")
    with atomic_path(tmp_path / "x.json") as tmp:
        tmp.write_text("{}")
    assert not dead.exists() and alive.exists()


class TestManifests:
    def _artefact(self, tmp_path: Path) -> Path:
        write_arrays(tmp_path / "a.npz", {"x": np.arange(3)}, artefact="a", **COMMON)
        return tmp_path / "a.npz"

    def test_not_utf8(self, tmp_path: Path) -> None:
        path = self._artefact(tmp_path)
        (tmp_path / "a.manifest.json").write_bytes(b'{"artefact": "\xff\xfe"}')
        with pytest.raises(ArtefactError, match=r"unreadable manifest \(not UTF-8"):
            read_manifest(path)
        assert not artefacts.is_fresh(path, {}, {}, 1)

    @pytest.mark.parametrize(("field", "value"), [("extra", [1, 2]), ("config", "x"), ("schema_version", "1"),
                                                   ("inputs", {"frames": 3})])
    def test_field_of_the_wrong_kind(self, tmp_path: Path, field: str, value: object) -> None:
        path = self._artefact(tmp_path)
        manifest = json.loads((tmp_path / "a.manifest.json").read_text())
        manifest[field] = value
        (tmp_path / "a.manifest.json").write_text(json.dumps(manifest))
        with pytest.raises(ArtefactError, match="unreadable manifest"):
            read_manifest(path)


def test_cli_full_disk_one_line_exit_2_then_rerun_works(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    seq = make_cold(tmp_path / "seq")
    with monkeypatch.context() as patch:
        _refuse_writes(patch, errno.ENOSPC)
        full = run_cli(capsys, ["frames", seq, "-o", tmp_path / "run"])
    assert full.code == 2 and len(full.err.strip().splitlines()) == 1
    assert "frames.parquet: cannot write frames.parquet (No space left on device); free some space" in full.err
    assert not (tmp_path / "run").exists()  # nothing half-written, not even the folder
    assert run_cli(capsys, ["frames", seq, "-o", tmp_path / "run"]).code == 0


@pytest.mark.parametrize("command", [["frames", "SEQ", "-o", "FILE"], ["run", "SEQ", "-o", "FILE"],
                                     ["simulate", "--frames", "3", "--size", "16x12", "-o", "FILE/x"]])
def test_cli_output_naming_an_existing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                            command: list[str]) -> None:
    seq = make_cold(tmp_path / "seq")
    (tmp_path / "file").write_text("keep me")
    args = [str(seq) if a == "SEQ" else a.replace("FILE", str(tmp_path / "file")) for a in command]
    result = run_cli(capsys, args)
    assert result.code == 2 and len(result.err.strip().splitlines()) == 1, result.err
    assert "not a folder" in result.err or "Not a directory" in result.err
    assert (tmp_path / "file").read_text() == "keep me"


def test_cli_debug_keeps_the_errors_exit_code(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = run_cli(capsys, ["--debug", "frames", tmp_path / "absent", "-o", tmp_path / "run"])
    assert result.code == 2 and "Traceback" in result.err and "dataset folder not found" in result.err


def test_cli_embed_partial_state_not_utf8_then_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = make_cold(tmp_path / "seq")
    assert run_cli(capsys, ["frames", seq, "-o", tmp_path / "run"]).code == 0
    partial = tmp_path / "run" / ".embed-partial"
    partial.mkdir()
    (partial / ChunkStore.STATE).write_bytes(b"\xff\xfe\x00")
    args = ["embed", tmp_path / "run", "--set", "embed.encoder=colour-logchroma", "--overwrite"]
    result = run_cli(capsys, args)
    assert result.code == 0, result.err
    assert not partial.exists()


def test_numpys_short_write_on_a_full_disk_is_a_full_disk(tmp_path: Path) -> None:
    """``np.save`` on a full disk raises an OSError with no errno: '43008 requested and 30688 written'."""
    full = pytest.raises(ArtefactError, match=r"c\.npy: cannot write c\.npy \(No space left on device\); free some")
    with full, atomic_path(tmp_path / "c.npy"):
        raise OSError("43008 requested and 30688 written")
    assert list(tmp_path.iterdir()) == []
