from pathlib import Path

import numpy as np
import pytest

from vtslam_cli.core.semantics.config import COCO_CLASSES
from vtslam_cli.errors import InputError, ShapeError
from vtslam_cli.models.detectors import (
    SSD_CLASS_IDS,
    DetectorKind,
    image_views,
    load_detector,
    merge_views,
    parse_detector,
)


def test_parse_detector(tmp_path: Path) -> None:
    assert parse_detector("ssd-mobilenet-v2-coco").kind is DetectorKind.SSD
    assert parse_detector("groundtruth").kind is DetectorKind.GROUNDTRUTH
    spec = parse_detector(f"yolo-onnx:{tmp_path / 'y.onnx'}")
    assert spec.kind is DetectorKind.YOLO_ONNX and spec.path == tmp_path / "y.onnx"
    for bad in ("yolo", "yolo-onnx", "groundtruth:x"):
        with pytest.raises(InputError):
            parse_detector(bad)


def test_ssd_class_ids_cover_coco() -> None:
    assert len(SSD_CLASS_IDS) == len(COCO_CLASSES) == 80 and SSD_CLASS_IDS[-1] == 90


def test_ssd_finds_the_cup_in_a_real_photograph() -> None:
    data = pytest.importorskip("skimage.data")
    detector = load_detector(parse_detector("ssd-mobilenet-v2-coco"), min_confidence=0.5)
    coffee = np.ascontiguousarray(data.coffee()[:, :, ::-1])  # RGB → BGR
    found = detector.detect(coffee)
    cups = [d for d in found if d.label == "cup"]
    assert cups and cups[0].confidence > 0.8
    x0, y0, x1, y1 = cups[0].box
    assert 0 <= x0 < x1 <= 1 and 0 <= y0 < y1 <= 1
    cat = detector.detect(np.ascontiguousarray(data.chelsea()[:, :, ::-1]))
    assert "cat" in {d.label for d in cat} and "cup" not in {d.label for d in cat}
    for bad in (np.zeros((10, 10, 2), np.uint8), np.zeros((10, 10, 3), np.float32), np.zeros((1, 10), np.uint8)):
        with pytest.raises(ShapeError):
            detector.detect(bad)


def test_grayscale_input_is_a_normal_case() -> None:
    """A robot's mono camera: (H, W) and (H, W, 1) images are detected like their three-channel copies."""
    data = pytest.importorskip("skimage.data")
    gray = np.ascontiguousarray(data.coffee().mean(axis=2).astype(np.uint8))
    for tiles in (False, True):
        detector = load_detector(parse_detector("ssd-mobilenet-v2-coco"), min_confidence=0.5, tiles=tiles)
        found = detector.detect(gray)
        assert "cup" in {d.label for d in found}
        assert found == detector.detect(gray[:, :, None]) == detector.detect(np.repeat(gray[:, :, None], 3, axis=2))


def test_tiles_are_the_whole_image_and_its_four_corners() -> None:
    views = image_views(240, 320, True)
    assert views[0] == (0, 0, 320, 240) and len(views) == 5
    assert {(x, y) for x, y, _, _ in views[1:]} == {(0, 0), (128, 0), (0, 96), (128, 96)}
    assert image_views(240, 320, False) == [(0, 0, 320, 240)]


def test_merged_views_keep_one_box_per_object_and_class() -> None:
    found = [("tv", 0.6, (10.0, 10.0, 50.0, 40.0)), ("tv", 0.8, (12.0, 11.0, 52.0, 41.0)),
             ("chair", 0.7, (12.0, 11.0, 52.0, 41.0)), ("tv", 0.55, (200.0, 10.0, 240.0, 40.0))]
    merged = merge_views(found, 0.45)
    assert [(d.label, d.confidence) for d in merged] == [("tv", 0.8), ("chair", 0.7), ("tv", 0.55)]
    assert merge_views([], 0.45) == []


def _tiny_yolo(path: Path) -> Path:
    """A YOLOv8-shaped ONNX graph (1, 84, 4) with fixed boxes: a cup twice (NMS keeps one), a chair."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    out = np.zeros((1, 84, 4), np.float32)
    out[0, :4] = np.array([[320, 160, 100, 100], [100, 100, 50, 50], [500, 500, 80, 80], [322, 162, 100, 100]]).T
    out[0, 4 + COCO_CLASSES.index("cup"), [0, 3]] = [0.9, 0.8]
    out[0, 4 + COCO_CLASSES.index("chair"), 1] = 0.7
    out[0, 4, 2] = 0.1  # a person below the threshold
    graph = helper.make_graph(
        [helper.make_node("ReduceMean", ["images"], ["m"], axes=[1, 2, 3], keepdims=1),
         helper.make_node("Reshape", ["m", "shape"], ["m1"]),
         helper.make_node("Mul", ["m1", "zero"], ["z"]),
         helper.make_node("Add", ["z", "C"], ["output0"])],
        "tiny_yolo",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 640, 640])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 84, 4])],
        initializer=[numpy_helper.from_array(out, "C"),
                     numpy_helper.from_array(np.zeros((1, 1, 1), np.float32), "zero"),
                     numpy_helper.from_array(np.array([1, 1, 1], np.int64), "shape")],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 12)])
    model.ir_version = 7
    onnx.save(model, str(path))
    return path


def test_yolo_onnx_decodes_and_suppresses(tmp_path: Path) -> None:
    model = _tiny_yolo(tmp_path / "tiny.onnx")
    detector = load_detector(parse_detector(f"yolo-onnx:{model}"), min_confidence=0.3)
    found = detector.detect(np.zeros((480, 640, 3), np.uint8))
    assert [d.label for d in found] == ["cup", "chair"]
    assert found[0].box == pytest.approx((270 / 640, 110 / 480, 370 / 640, 210 / 480), abs=1e-4)


def test_yolo_onnx_bad_files(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        load_detector(parse_detector(f"yolo-onnx:{tmp_path / 'absent.onnx'}"))
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    with pytest.raises(InputError):
        load_detector(parse_detector(f"yolo-onnx:{junk}"))
    with pytest.raises(InputError):
        load_detector(parse_detector("groundtruth"))
