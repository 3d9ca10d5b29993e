"""``vtslam evaluate vpr``: place recognition of an encoder on a VPR-Bench-style folder (real images).

Reference and query images go through the encoder (the same streaming as ``vtslam embed``); every
query is matched by cosine similarity against every reference, optionally after PCA-whitening
fitted on the references only, optionally over sequences; then Recall@K, PR-AUC and recall at 100 %
precision (:mod:`vtslam_cli.core.evaluation.vpr`).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from vtslam_cli.core.appearance.embed import EmbedConfig
from vtslam_cli.core.evaluation.vpr import VprConfig, VprMetrics, fit_whitening, sequence_similarity, vpr_metrics
from vtslam_cli.core.memory import vpr_peak_bytes
from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.core.result import Result, Section
from vtslam_cli.io.encoder_files import load_encoder
from vtslam_cli.io.images import read_image_bgr
from vtslam_cli.io.resources import check_memory
from vtslam_cli.io.vpr_dataset import read_vpr_dataset
from vtslam_cli.models.encoders import Encoder, size_for_short_side
from vtslam_cli.stages.embed import encode_images

__all__ = ["VPR_BENCH_CORRIDOR", "VprReport", "evaluate"]

#: Corridor figures of VPR-Bench's released match files (Zaffar et al., IJCV 2021), for comparison.
VPR_BENCH_CORRIDOR: dict[str, dict[str, float]] = {
    "HybridNet": {"recall_at_1": 0.90},
    "AMOSNet": {"recall_at_1": 0.85, "pr_auc": 0.95},
    "NetVLAD": {"recall_at_1": 0.68, "pr_auc": 0.82},
}


@dataclasses.dataclass(frozen=True)
class VprReport:
    """What one encoder achieves on one dataset."""

    dataset: Path
    encoder: str  # identity
    dim: int
    references: int
    queries: int
    sequence_length: int
    whitening_dims: int  # components kept; 0 when off
    metrics: VprMetrics
    encode_ms_per_image: float
    seconds: float

    def as_result(self) -> Result:
        """``vtslam evaluate vpr``'s report: Recall@K, PR-AUC and R@P=1, beside VPR-Bench's published figures
        when the dataset is its Corridor."""
        metrics = self.metrics
        figures = {f"recall_at_{k}": v for k, v in metrics.recall_at_k.items()}
        figures["pr_auc"] = metrics.pr_auc
        figures["recall_at_100_precision"] = metrics.recall_at_100_precision
        title = (f"{self.dataset.name}: {self.queries} queries × {self.references} references, "
                 f"{self.encoder} ({self.dim}-d)")
        if self.sequence_length > 1:
            title += f", sequences of {self.sequence_length}"
        if self.whitening_dims:
            title += f", PCA-whitened to {self.whitening_dims}"
        names = list(figures)
        columns = ("method", *(n.replace("_", " ").replace("recall at ", "R@").replace("R@100 precision", "R@P=1")
                               for n in names))
        rows = [("this encoder", *(f"{figures[c]:.3f}" for c in names))]
        if "corridor" in self.dataset.name.lower():
            rows += [(f"VPR-Bench {method}", *(f"{values[c]:.2f}" if c in values else "" for c in names))
                     for method, values in VPR_BENCH_CORRIDOR.items()]
        payload = {"dataset": str(self.dataset), "encoder": self.encoder, "dim": self.dim,
                   "references": self.references, "queries": self.queries, "sequence_length": self.sequence_length,
                   "whitening_dims": self.whitening_dims, **figures, "encode_ms_per_image": self.encode_ms_per_image,
                   "seconds": self.seconds}
        return Result(payload, (Section(title, columns, tuple(rows), right=columns[1:]),),
                      lines=(f"{self.encode_ms_per_image:.1f} ms per image encoded; {self.seconds:.1f} s in all",))


def evaluate(
    embed_conf: EmbedConfig,
    vpr_conf: VprConfig,
    dataset: Path,
    *,
    progress: ProgressFn | None = None,
    encoder: Encoder | None = None,
) -> VprReport:
    """Embed ``dataset``'s references and queries with ``embed_conf.encoder`` and measure place recognition.

    Args:
        embed_conf: encoder, input size, batch size and decoding threads.
        vpr_conf: sequence matching and whitening.
        dataset: folder with ``ref/``, ``query/`` and ``ground_truth.json``.
        progress: ``progress(images_done, images_total, note)``.
        encoder: an already loaded encoder (replaces ``embed_conf.encoder``).
    """
    started = time.perf_counter()
    report = progress or no_progress
    data = read_vpr_dataset(dataset)
    input_hw = size_for_short_side(read_image_bgr(data.references[0]).shape[:2], embed_conf.short_side_px)
    check_memory(vpr_peak_bytes(embed_conf, len(data.references), len(data.queries), input_hw),
                 f"vtslam evaluate vpr ({len(data.queries)} queries x {len(data.references)} references)",
                 "evaluate on fewer images or lower embed.batch_size")
    if encoder is None:
        encoder = load_encoder(embed_conf.encoder, short_side_px=embed_conf.short_side_px)
    total = len(data.references) + len(data.queries)
    done = 0
    encode_started = time.perf_counter()
    sets = []
    for images in (data.references, data.queries):
        blocks = []
        for block in encode_images(encoder, [str(p) for p in images], batch_size=embed_conf.batch_size,
                                   workers=embed_conf.workers):
            blocks.append(block)
            done += len(block)
            report(done, total, f"{done / max(time.perf_counter() - encode_started, 1e-9):.1f} images/s")
        sets.append(np.concatenate(blocks))
    encode_ms = 1000.0 * (time.perf_counter() - encode_started) / total
    reference, query = sets  # (R, D), (Q, D) float32 unit rows
    kept = 0
    if vpr_conf.whitening_dims:
        whitening = fit_whitening(reference, vpr_conf.whitening_dims)
        kept = whitening.projection.shape[1]
        reference, query = whitening.apply(reference), whitening.apply(query)
    similarity = query.astype(np.float64) @ reference.astype(np.float64).T  # (Q, R) cosine
    if vpr_conf.sequence_length > 1:
        similarity = sequence_similarity(similarity, vpr_conf.sequence_length)
    metrics = vpr_metrics(similarity, data.true_references, vpr_conf.recall_k)
    return VprReport(
        dataset=data.root,
        encoder=encoder.identity,
        dim=int(reference.shape[1]),
        references=len(data.references),
        queries=len(data.queries),
        sequence_length=vpr_conf.sequence_length,
        whitening_dims=kept,
        metrics=metrics,
        encode_ms_per_image=encode_ms,
        seconds=time.perf_counter() - started,
    )
