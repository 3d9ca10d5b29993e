"""The hand-labelled real-office keyframes (tests/data/real_office_objects.yaml) and ../shared's images."""

from __future__ import annotations

from pathlib import Path

import yaml

from vtslam_cli.core.semantics.detection_eval import LabelledFrame

LABELS = Path(__file__).resolve().parents[1] / "data" / "real_office_objects.yaml"


def labelled_frames() -> dict[str, LabelledFrame]:
    """``folder/file`` (inside real-office/) → what is in view there."""
    frames = yaml.safe_load(LABELS.read_text())["frames"]
    return {rel: LabelledFrame(frozenset(v["objects"]), frozenset(v.get("maybe", []))) for rel, v in frames.items()}


def detect_labelled(root: Path, conf) -> dict[str, list]:
    """The default image detector of ``conf`` (with its ignored classes) on every labelled frame."""
    import cv2

    from vtslam_cli.models.detectors import load_detector, parse_detector

    detector = load_detector(parse_detector(conf.detector), min_confidence=conf.min_confidence,
                             nms_iou=conf.nms_iou, tiles=conf.tiles)
    ignored = set(conf.ignore_classes)
    out = {}
    for rel in labelled_frames():
        image = cv2.imread(str(root / rel), cv2.IMREAD_COLOR)
        out[rel] = [d for d in detector.detect(image) if d.label not in ignored]
    return out
