import math
from pathlib import Path

import numpy as np
import pytest

from vtslam_cli.core.semantics.config import RoomType
from vtslam_cli.core.semantics.presence import NodeObjects
from vtslam_cli.core.semantics.semantic import build_vocabulary
from vtslam_cli.errors import ArtefactError, InputError
from vtslam_cli.io.labels_store import (
    LabelEmbeddings,
    NodeLabel,
    read_label_embeddings,
    read_labels,
    read_queries,
    sidecar_visible_objects,
    write_labels,
)
from vtslam_cli.io.schemas import LABEL_EMBEDDINGS, LABELS

ROOMS = (RoomType("kitchen", ("kitchenette",), ("sink", "oven")),)


def _labels() -> list[NodeLabel]:
    return [
        NodeLabel(NodeObjects(3, ("sink", "oven"), (2, 1), (0.9, 0.6), (2, 1), 3, 0), "kitchen", 1.0,
                  "a kitchen with a sink and an oven", "/data/seq/std_cam/a.jpeg"),
        NodeLabel(NodeObjects(8, (), (), (), (), 2, -1), None, float("nan"), "a place where nothing was recognised",
                  None),
    ]


def _write(tmp_path: Path) -> tuple:
    vocab = build_vocabulary(ROOMS, classes=("sink", "oven"))
    emb = LabelEmbeddings(np.array([3, 8]), np.eye(2, 4, dtype=np.float32), np.eye(len(vocab.phrases), 4,
                          dtype=np.float32), vocab, np.ones((2, 3), np.float32), np.full((2, 3), 0.5, np.float32))
    manifests = write_labels(tmp_path, _labels(), emb, config={"a": 1}, inputs={"nodes": "abc"})
    return emb, manifests


def test_round_trip(tmp_path: Path) -> None:
    emb, (labels_manifest, _) = _write(tmp_path)
    back, manifest = read_labels(tmp_path)
    assert back[0] == _labels()[0]
    assert back[1].objects == _labels()[1].objects and np.isnan(back[1].room_type_score) and back[1].image is None
    arrays = read_label_embeddings(tmp_path, manifest, ROOMS)
    np.testing.assert_array_equal(arrays.sentence, emb.sentence)
    np.testing.assert_array_equal(arrays.presence, emb.presence)
    np.testing.assert_array_equal(arrays.support, emb.support)
    assert arrays.vocabulary.phrases == emb.vocabulary.phrases and arrays.vocabulary.keys == emb.vocabulary.keys
    np.testing.assert_array_equal(arrays.vocabulary.phrase_concept, emb.vocabulary.phrase_concept)
    assert manifest.inputs == {"nodes": "abc"} and manifest.sha256 == labels_manifest.sha256


def test_embeddings_of_other_labels_are_refused(tmp_path: Path) -> None:
    emb, _ = _write(tmp_path)
    other = tmp_path / "other"
    write_labels(other, _labels()[:1], emb, config={"a": 2}, inputs={"nodes": "abc"})
    for name in ("labels.parquet", "labels.manifest.json"):
        (tmp_path / name).write_bytes((other / name).read_bytes())
    _, manifest = read_labels(tmp_path)
    with pytest.raises(ArtefactError):
        read_label_embeddings(tmp_path, manifest, ROOMS)
    LABELS.path(tmp_path).write_bytes(b"truncated")
    with pytest.raises(ArtefactError):
        read_labels(tmp_path)
    LABEL_EMBEDDINGS.path(other).write_bytes(b"truncated")
    with pytest.raises(ArtefactError):
        read_label_embeddings(other, read_labels(other)[1], ROOMS)


def test_read_queries(tmp_path: Path) -> None:
    path = tmp_path / "q.yaml"
    path.write_text("queries:\n  - {text: go to the kitchen, lang: en, expect: KT}\n"
                    "  - {text: x, expect: [1PO, 2PO]}\n  - {text: pool, lang: en, expect: none}\n", encoding="utf-8")
    q = read_queries(path)
    assert [x.expect for x in q] == [("KT",), ("1PO", "2PO"), ()] and q[1].lang == "und"
    for bad in ("queries: []\n", "queries:\n  - {text: a}\n", "queries:\n  - {text: a, expect: 3}\n", ": :\n"):
        path.write_text(bad, encoding="utf-8")
        with pytest.raises(InputError):
            read_queries(path)
    with pytest.raises(InputError):
        read_queries(tmp_path / "absent.yaml")


def test_sidecar_visible_objects(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    (tmp_path / "seq" / "groundtruth").mkdir(parents=True)
    pq.write_table(pa.table({"image_name": ["a.jpeg", "b.jpeg"], "visible_objects": [["sink", "toilet"], []],
                             "visible_object_areas": [[0.01, 0.2], []]}),
                   tmp_path / "seq" / "groundtruth" / "frames.parquet")
    cam = tmp_path / "seq" / "std_cam"
    out = sidecar_visible_objects([str(cam / "a.jpeg"), str(cam / "b.jpeg"), str(cam / "c.jpeg"), None,
                                   str(tmp_path / "other" / "std_cam" / "a.jpeg")])
    assert out == [[("sink", 0.01), ("toilet", 0.2)], [], None, None, None]


def test_sidecar_without_areas_reads_them_as_unknown(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    (tmp_path / "seq" / "groundtruth").mkdir(parents=True)
    pq.write_table(pa.table({"image_name": ["a.jpeg"], "visible_objects": [["sink"]]}),
                   tmp_path / "seq" / "groundtruth" / "frames.parquet")
    [(name, area)] = sidecar_visible_objects([str(tmp_path / "seq" / "std_cam" / "a.jpeg")])[0]
    assert name == "sink" and math.isnan(area)
