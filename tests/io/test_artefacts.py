from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from vtslam_cli.errors import ArtefactError
from vtslam_cli.io.artefacts import (
    atomic_path,
    check_lineage,
    is_fresh,
    manifest_path,
    read_arrays,
    read_manifest,
    read_table,
    write_arrays,
    write_table,
)

COMMON = {"stage": "test", "config": {"a": 1}, "inputs": {"frames": "abc"}}


def _table() -> pa.Table:
    return pa.table({"x": [1, 2, 3], "name": ["a", "b", "c"]})


class TestTableRoundTrip:
    def test_round_trip(self, tmp_path: Path) -> None:
        path = tmp_path / "t.parquet"
        written = write_table(path, _table(), artefact="t", schema_version=1, **COMMON)
        table, manifest = read_table(path, "t", 1)
        assert table.equals(_table())
        assert manifest == written
        assert manifest.config == {"a": 1} and manifest.inputs == {"frames": "abc"}
        assert manifest_path(path).name == "t.manifest.json"

    def test_truncated_file_is_refused(self, tmp_path: Path) -> None:
        path = tmp_path / "t.parquet"
        write_table(path, _table(), artefact="t", schema_version=1, **COMMON)
        path.write_bytes(path.read_bytes()[:20])
        with pytest.raises(ArtefactError, match="checksum"):
            read_table(path, "t", 1)

    def test_missing_manifest_is_refused(self, tmp_path: Path) -> None:
        path = tmp_path / "t.parquet"
        write_table(path, _table(), artefact="t", schema_version=1, **COMMON)
        manifest_path(path).unlink()
        with pytest.raises(ArtefactError, match="no manifest"):
            read_table(path, "t", 1)

    def test_foreign_artefact_and_schema_version(self, tmp_path: Path) -> None:
        path = tmp_path / "t.parquet"
        write_table(path, _table(), artefact="t", schema_version=1, **COMMON)
        with pytest.raises(ArtefactError, match="expected 'nodes'"):
            read_table(path, "nodes", 1)
        with pytest.raises(ArtefactError, match="schema version 1"):
            read_table(path, "t", 2)

    def test_missing_artefact(self, tmp_path: Path) -> None:
        with pytest.raises(ArtefactError, match="not found"):
            read_manifest(tmp_path / "absent.parquet")
        with pytest.raises(ArtefactError, match="no such run folder"):
            read_manifest(tmp_path / "absent" / "nodes.parquet")


class TestArrays:
    def test_round_trip(self, tmp_path: Path) -> None:
        path = tmp_path / "d.npz"
        desc = np.random.default_rng(0).normal(size=(5, 4)).astype(np.float32)
        write_arrays(path, {"descriptors": desc}, artefact="d", schema_version=1, **COMMON)
        arrays, _ = read_arrays(path, "d", 1)
        assert np.array_equal(arrays["descriptors"], desc)
        assert arrays["descriptors"].dtype == np.float32


class TestAtomic:
    def test_failure_leaves_nothing(self, tmp_path: Path) -> None:
        target = tmp_path / "out.bin"
        with pytest.raises(RuntimeError), atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("interrupted")
        assert list(tmp_path.iterdir()) == []

    def test_old_artefact_survives_a_failed_rewrite(self, tmp_path: Path) -> None:
        path = tmp_path / "t.parquet"
        write_table(path, _table(), artefact="t", schema_version=1, **COMMON)
        before = path.read_bytes()
        with pytest.raises(RuntimeError), atomic_path(path) as tmp:
            tmp.write_bytes(b"garbage")
            raise RuntimeError
        assert path.read_bytes() == before
        read_table(path, "t", 1)


class TestFreshnessAndLineage:
    def test_is_fresh(self, tmp_path: Path) -> None:
        path = tmp_path / "t.parquet"
        write_table(path, _table(), artefact="t", schema_version=1, **COMMON)
        assert is_fresh(path, {"a": 1}, {"frames": "abc"}, 1)
        assert not is_fresh(path, {"a": 2}, {"frames": "abc"}, 1)
        assert not is_fresh(path, {"a": 1}, {"frames": "abd"}, 1)
        assert not is_fresh(tmp_path / "absent.parquet", {}, {}, 1)
        assert not is_fresh(path, {"a": 1}, {"frames": "abc"}, 2)  # an older schema is stale

    def test_stale_input_is_refused(self, tmp_path: Path) -> None:
        frames = write_table(tmp_path / "frames.parquet", _table(), artefact="frames", schema_version=1,
                             stage="frames", config={}, inputs={})
        seg = write_table(tmp_path / "seg.parquet", _table(), artefact="seg", schema_version=1,
                          stage="seg", config={}, inputs={"frames": frames.sha256})
        check_lineage({"frames": frames, "seg": seg})
        newer = write_table(tmp_path / "frames.parquet", _table().slice(0, 2), artefact="frames",
                            schema_version=1, stage="frames", config={}, inputs={})
        with pytest.raises(ArtefactError, match="seg is stale"):
            check_lineage({"frames": newer, "seg": seg})
