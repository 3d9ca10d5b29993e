"""Names, file names and schema versions of every artefact a run folder holds.

A stage writes ``RUN/<file>`` with manifest ``RUN/<stem>.manifest.json``. Bump a version when the
columns or arrays of an artefact change meaning, so that old run folders are refused, not misread.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

__all__ = ["ARTEFACTS", "ArtefactSpec", "spec"]


@dataclasses.dataclass(frozen=True)
class ArtefactSpec:
    """One artefact kind: its name (used in manifests and lineage), file name and schema version."""

    name: str
    filename: str
    schema_version: int

    def path(self, run_dir: Path) -> Path:
        """Where this artefact lives in a run folder."""
        return Path(run_dir) / self.filename


#: frames.parquet — one row per camera frame (see data/README.md for the columns).
FRAMES = ArtefactSpec("frames", "frames.parquet", 1)
#: descriptors.npz — ``descriptors`` (N, D) float32 L2-normalised, ``frame`` (N,) int64.
DESCRIPTORS = ArtefactSpec("descriptors", "descriptors.npz", 1)
#: segment_frames.parquet — per frame: frame, lambda2, is_valley, segment.
SEGMENT_FRAMES = ArtefactSpec("segment_frames", "segment_frames.parquet", 1)
#: segments.parquet — per segment: segment, start, end, representative, keyframes.
SEGMENTS = ArtefactSpec("segments", "segments.parquet", 1)
#: nodes.parquet — graph nodes with pose, covariance, keyframes and ground-truth room.
NODES = ArtefactSpec("nodes", "nodes.parquet", 1)
#: edges.parquet — graph edges u, v, kind, length_m, path_x, path_y (2: the driven path of each edge).
EDGES = ArtefactSpec("edges", "edges.parquet", 2)
#: node_descriptors.npz — per-keyframe descriptors of every node.
NODE_DESCRIPTORS = ArtefactSpec("node_descriptors", "node_descriptors.npz", 1)
#: decisions.parquet — every loop-closure accept/reject decision with its numbers.
DECISIONS = ArtefactSpec("decisions", "decisions.parquet", 2)
#: trajectory.parquet — per frame odometry and optimised poses.
TRAJECTORY = ArtefactSpec("trajectory", "trajectory.parquet", 1)
#: labels.parquet — per node detected objects and sentence.
LABELS = ArtefactSpec("labels", "labels.parquet", 1)
#: label_embeddings.npz — per node sentence embedding.
LABEL_EMBEDDINGS = ArtefactSpec("label_embeddings", "label_embeddings.npz", 1)
#: MODEL_DIR/model.pt — TorchScript descriptor network of `vtslam train`; its manifest's extra holds
#: encoder, backbone, input_size, mean, std, dim, classes, metrics (see data/README.md).
TRAINED_MODEL = ArtefactSpec("trained_model", "model.pt", 1)
#: MODEL_DIR/epochs.parquet — per epoch training and validation loss and accuracy.
TRAIN_EPOCHS = ArtefactSpec("train_epochs", "epochs.parquet", 1)
#: MODEL_DIR/predictions.parquet — per test frame: true and predicted category, confidence.
TRAIN_PREDICTIONS = ArtefactSpec("train_predictions", "predictions.parquet", 1)
#: MODEL_DIR/confusion.parquet — test confusion matrix, long form: true, predicted, count.
TRAIN_CONFUSION = ArtefactSpec("train_confusion", "confusion.parquet", 1)
#: MODEL_DIR/features/<sequence>.npz — cached backbone features and thumbnails of one sequence.
TRAIN_FEATURES = ArtefactSpec("train_features", "features.npz", 1)

ARTEFACTS: dict[str, ArtefactSpec] = {
    s.name: s
    for s in (
        FRAMES, DESCRIPTORS, SEGMENT_FRAMES, SEGMENTS, NODES, EDGES, NODE_DESCRIPTORS,
        DECISIONS, TRAJECTORY, LABELS, LABEL_EMBEDDINGS,
        TRAINED_MODEL, TRAIN_EPOCHS, TRAIN_PREDICTIONS, TRAIN_CONFUSION, TRAIN_FEATURES,
    )
}


def spec(name: str) -> ArtefactSpec:
    """The spec of artefact ``name``."""
    return ARTEFACTS[name]
