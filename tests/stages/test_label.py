import dataclasses
from pathlib import Path

import numpy as np
import pytest

from tests.semantic_maps import write_world
from vtslam_cli.core.semantic import LabelConfig
from vtslam_cli.errors import InputError
from vtslam_cli.io.config import load_config, section
from vtslam_cli.io.labels_store import read_labels
from vtslam_cli.stages import label as label_stage


def _conf(**changes: object) -> LabelConfig:
    conf = section(load_config(), "label", LabelConfig)
    return dataclasses.replace(conf, **changes)


def test_groundtruth_labels_then_skip_then_rerun_on_change(tmp_path: Path) -> None:
    run = write_world(tmp_path / "run")
    conf = _conf(detector="groundtruth")
    first = label_stage.run(conf, run)
    assert not first.skipped and first.nodes == 18 and first.detector == "groundtruth"
    labels, _ = read_labels(run)
    by_room = {lab.room_type for lab in labels}
    assert {"kitchen", "toilet", "office", "conference room", "corridor"} <= by_room
    kitchen = next(lab for lab in labels if lab.room_type == "kitchen")
    assert (kitchen.sentence.startswith("a kitchen with ") and "refrigerator" in kitchen.sentence) or \
        "microwave" in kitchen.sentence
    assert label_stage.run(conf, run).skipped
    assert not label_stage.run(dataclasses.replace(conf, min_keyframes=2), run).skipped
    assert not label_stage.run(dataclasses.replace(conf, min_keyframes=2), run, overwrite=True).skipped


def test_labels_are_deterministic(tmp_path: Path) -> None:
    conf = _conf(detector="groundtruth")
    for name in ("a", "b"):
        label_stage.run(conf, write_world(tmp_path / name))
    assert (tmp_path / "a" / "labels.parquet").read_bytes() == (tmp_path / "b" / "labels.parquet").read_bytes()


def test_groundtruth_without_sidecar_is_one_clear_error(tmp_path: Path) -> None:
    run = write_world(tmp_path / "run", with_objects=False)
    with pytest.raises(InputError, match="groundtruth"):
        label_stage.run(_conf(detector="groundtruth"), run)
    assert not (run / "labels.parquet").exists()


def test_ssd_on_real_photographs(tmp_path: Path) -> None:
    data = pytest.importorskip("skimage.data")
    import cv2

    images = []
    for i, photo in enumerate((data.chelsea(), data.coffee())):
        path = tmp_path / "seq" / "std_cam" / f"t{i}.jpeg"
        path.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(path), np.ascontiguousarray(photo[:, :, ::-1]))
        images.append(str(path))
    run = write_world(tmp_path / "run", rooms=("KT",), keyframes=1, image_paths=images)
    result = label_stage.run(_conf(), run)
    labels, manifest = read_labels(run)
    assert manifest.extra["detector"] == "ssd-mobilenet-v2-coco"
    assert "cat" in labels[0].objects.objects
    assert "cup" in labels[1].objects.objects and labels[1].image == images[1]
    assert "cup" in result.classes


def test_missing_image_is_an_input_error(tmp_path: Path) -> None:
    run = write_world(tmp_path / "run", rooms=("KT",), keyframes=1,
                      image_paths=[str(tmp_path / "absent0.jpeg"), str(tmp_path / "absent1.jpeg")])
    with pytest.raises(InputError, match="cannot read frame image"):
        label_stage.run(_conf(), run)
