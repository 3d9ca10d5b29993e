from pathlib import Path

import numpy as np
import pytest

from vtslam_cli.errors import ArtefactError, ShapeError
from vtslam_cli.io.artefacts import read_arrays, write_arrays
from vtslam_cli.io.descriptors import ChunkStore, read_descriptors, write_descriptors
from vtslam_cli.io.schemas import DESCRIPTORS


def unit_rows(n: int, d: int, seed: int = 0) -> np.ndarray:
    rows = np.random.default_rng(seed).normal(size=(n, d)).astype(np.float32)
    return rows / np.linalg.norm(rows, axis=1, keepdims=True)


def write(path: Path, rows: np.ndarray, chunk: int) -> None:
    write_descriptors(
        path, (rows[i : i + chunk] for i in range(0, len(rows), chunk)), count=len(rows), dim=rows.shape[1],
        frame=np.arange(len(rows)), stage="embed", config={"encoder": "x"}, inputs={"frames": "abc"},
        extra={"encoder": "x@123"},
    )


class TestWriteDescriptors:
    def test_round_trip_in_chunks(self, tmp_path: Path) -> None:
        rows = unit_rows(23, 5)
        write(tmp_path / "descriptors.npz", rows, chunk=4)
        loaded = read_descriptors(tmp_path)
        assert np.array_equal(loaded.descriptors, rows) and loaded.descriptors.dtype == np.float32
        assert np.array_equal(loaded.frame, np.arange(23)) and loaded.frame.dtype == np.int64
        assert loaded.encoder == "x@123" and loaded.manifest.inputs == {"frames": "abc"}

    def test_same_arrays_as_write_arrays(self, tmp_path: Path) -> None:
        rows = unit_rows(7, 3)
        write(tmp_path / "a" / "descriptors.npz", rows, chunk=2)
        write_arrays(tmp_path / "b" / "descriptors.npz", {"descriptors": rows, "frame": np.arange(7)},
                     artefact=DESCRIPTORS.name, schema_version=DESCRIPTORS.schema_version, stage="embed",
                     config={}, inputs={})
        a, _ = read_arrays(tmp_path / "a" / "descriptors.npz", DESCRIPTORS.name, DESCRIPTORS.schema_version)
        b, _ = read_arrays(tmp_path / "b" / "descriptors.npz", DESCRIPTORS.name, DESCRIPTORS.schema_version)
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)

    @pytest.mark.parametrize(("count", "dim", "match"), [(24, 5, "23 descriptor rows"), (22, 5, "more than"),
                                                        (23, 4, "chunk must be")])
    def test_wrong_rows_leave_nothing(self, tmp_path: Path, count: int, dim: int, match: str) -> None:
        rows = unit_rows(23, 5)
        with pytest.raises(ShapeError, match=match):
            write_descriptors(tmp_path / "descriptors.npz", iter([rows[:10], rows[10:]]), count=count, dim=dim,
                              frame=np.arange(count), stage="embed", config={}, inputs={})
        assert list(tmp_path.iterdir()) == []

    def test_missing_and_truncated_are_refused(self, tmp_path: Path) -> None:
        with pytest.raises(ArtefactError, match="not found"):
            read_descriptors(tmp_path)
        write(tmp_path / "descriptors.npz", unit_rows(5, 3), chunk=2)
        path = tmp_path / "descriptors.npz"
        path.write_bytes(path.read_bytes()[:50])
        with pytest.raises(ArtefactError, match="checksum"):
            read_descriptors(tmp_path)

    def test_wrong_arrays_are_refused(self, tmp_path: Path) -> None:
        write_arrays(tmp_path / "descriptors.npz", {"descriptors": np.ones((3, 2)), "frame": np.arange(3)},
                     artefact=DESCRIPTORS.name, schema_version=DESCRIPTORS.schema_version, stage="embed",
                     config={}, inputs={})
        with pytest.raises(ArtefactError, match="float32"):
            read_descriptors(tmp_path)


class TestChunkStore:
    def test_save_load_and_reopen(self, tmp_path: Path) -> None:
        block = unit_rows(4, 3)
        store = ChunkStore(tmp_path / "p", {"config": 1})
        store.save(0, block)
        again = ChunkStore(tmp_path / "p", {"config": 1})
        assert len(again) == 1 and np.array_equal(again.load(0, 4, 3), block)
        assert again.load(0, 5, 3) is None and again.load(4, 8, 3) is None

    def test_resumable_is_the_intact_run_from_row_0(self, tmp_path: Path) -> None:
        store = ChunkStore(tmp_path / "p", {"config": 1})
        for start, rows in ((0, 3), (3, 5), (10, 2)):
            store.save(start, unit_rows(rows, 3))
        assert ChunkStore(tmp_path / "p", {"config": 1}).resumable(3) == [(0, 3), (3, 8)]

    def test_another_key_starts_empty(self, tmp_path: Path) -> None:
        ChunkStore(tmp_path / "p", {"config": 1}).save(0, unit_rows(4, 3))
        other = ChunkStore(tmp_path / "p", {"config": 2})
        assert len(other) == 0 and other.load(0, 4, 3) is None and not (tmp_path / "p").exists()

    def test_state_that_is_not_utf8_starts_empty(self, tmp_path: Path) -> None:
        ChunkStore(tmp_path / "p", {"config": 1}).save(0, unit_rows(4, 3))
        (tmp_path / "p" / ChunkStore.STATE).write_bytes(b"\xff\xfe\x00")
        store = ChunkStore(tmp_path / "p", {"config": 1})
        assert len(store) == 0 and not (tmp_path / "p").exists()

    @pytest.mark.parametrize("state", ['{"key": {"config": 1}, "chunks": [1]}', '{"key": 1, "chunks": {"0": "x"}}',
                                       "[]"])
    def test_state_of_another_shape_starts_empty(self, tmp_path: Path, state: str) -> None:
        (tmp_path / "p").mkdir()
        (tmp_path / "p" / ChunkStore.STATE).write_text(state)
        assert len(ChunkStore(tmp_path / "p", {"config": 1})) == 0

    def test_modified_chunk_is_not_trusted(self, tmp_path: Path) -> None:
        store = ChunkStore(tmp_path / "p", {"config": 1})
        store.save(0, unit_rows(4, 3))
        chunk = next((tmp_path / "p").glob("chunk-*.npy"))
        data = bytearray(chunk.read_bytes())
        data[-1] ^= 0xFF
        chunk.write_bytes(bytes(data))
        assert ChunkStore(tmp_path / "p", {"config": 1}).load(0, 4, 3) is None

    def test_clear(self, tmp_path: Path) -> None:
        store = ChunkStore(tmp_path / "p", {"config": 1})
        store.save(0, unit_rows(2, 3))
        store.clear()
        assert not (tmp_path / "p").exists() and len(store) == 0
