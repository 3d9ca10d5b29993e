"""The default image detector on the hand-labelled real-office keyframes (../shared/data/real-office).

Frame-level precision over all classes and recall of chair, tv (monitor), potted plant and person at
``label.min_confidence`` with ``label.ignore_classes`` dropped, each frame judged alone (the labels are
tests/data/real_office_objects.yaml, made by eye before any detector ran; ``maybe`` classes neither count
for nor against). Targets of #26: precision ≥ 0.8, each recall ≥ 0.5. Skipped without ../shared. Slow on
a loaded machine (135 frames × 5 SSD passes with label.tiles).
"""

from __future__ import annotations

from pathlib import Path

from tests.support.real_office_objects import detect_labelled, labelled_frames
from vtslam_cli.core.semantics.config import LabelConfig
from vtslam_cli.core.semantics.detection_eval import score_detections
from vtslam_cli.io.config import load_config, section

ROOT = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real-office"
CLASSES = ("chair", "tv", "potted plant", "person")


def run(report) -> None:
    if not ROOT.is_dir():
        report("real-office detector", "skipped: ../shared/data/real-office is absent")
        return
    conf = section(load_config(), "label", LabelConfig)
    found = detect_labelled(ROOT, conf)
    frames = labelled_frames()
    scores = score_detections([frames[rel] for rel in found], [{d.label for d in dets} for dets in found.values()])
    total = scores.total
    report(f"real-office precision, all classes ({conf.detector}, tiles {conf.tiles})",
           f"{total.precision:.2f} ({total.false_positives} false of {total.true_positives + total.false_positives})",
           "≥ 0.8", total.precision >= 0.8)
    for name in CLASSES:
        score = scores.per_class.get(name)
        recall = score.recall if score else float("nan")
        report(f"real-office recall, {name}", f"{recall:.2f} of {score.positives if score else 0} frames", "≥ 0.5",
               recall >= 0.5)
