"""Peak memory of each stage, estimated from its inputs' sizes before it starts (pure: sizes in, bytes out).

A stage calls its estimate with what its manifests and configuration say (frames, descriptor length,
image size, batch, workers) and refuses in one line when the machine has less free
(:func:`vtslam_cli.io.resources.check_memory`), instead of running into swap or the OOM killer.

Each estimate is what the stage holds at its busiest moment: the interpreter and the libraries it
imports, a network's weights and activations, the arrays that grow with the recording, and one copy
of the per-process part for every worker process. The constants were measured as the peak of the
summed PSS of the process tree (``/usr/bin/time -v`` sees one process only), on 300- and 4,000-frame
renders; the estimates are meant to lie above the measured peaks, within a factor of about 1.5, and
the figures are in the issue #27 report. ``train``'s estimate lives with its configuration
(:func:`vtslam_cli.core.appearance.training.peak_memory_bytes`).
"""

from __future__ import annotations

from vtslam_cli.core.appearance.embed import EmbedConfig
from vtslam_cli.core.mapping.segment import SegmentConfig

__all__ = [
    "MB",
    "align_peak_bytes",
    "build_graph_peak_bytes",
    "embed_peak_bytes",
    "label_peak_bytes",
    "segment_peak_bytes",
    "simulate_peak_bytes",
    "vpr_peak_bytes",
]

MB = 1024**2

#: The interpreter with NumPy, PyArrow, OpenCV and the CLI imported (about 170 MB measured).
PYTHON_BYTES = 250 * MB
#: PyTorch's runtime with an EfficientNet-Lite0-sized network loaded (about 330 MB over the interpreter).
TORCH_BYTES = 450 * MB
#: A CNN encoder's activations in a forward pass without gradients, per input pixel of one image.
CNN_BYTES_PER_PIXEL = 600
#: A decoded, resized float32 image waiting for the network, per pixel (3 channels).
INPUT_BYTES_PER_PIXEL = 12
#: The longest descriptor of the bundled encoders (EfficientNet-Lite0 with the spatial pyramid).
MAX_DIM = 2688
#: One frame's rows in the frames table and the stage's per-frame arrays (names, poses, rooms, flags).
FRAME_ROW_BYTES = 4096
#: Memory of a decoded Parquet table (Arrow buffers and the Python rows made of it) per byte on disk.
PARQUET_EXPANSION = 12
#: λ2 of one frame's window per window frame: the band of affinities in float64 and float32, its prefix
#: sums, the degrees, the Gram blocks and the Lanczos vectors.
SEGMENT_BYTES_PER_WINDOW_FRAME = 160
#: A λ2 worker process of segment beyond what it shares with its parent (copy-on-write).
WORKER_BYTES = 60 * MB
#: The SSD-MobileNetV2 detector (cv2.dnn) or a YOLO ONNX model, with a frame and its four tiles.
DETECTOR_BYTES = 150 * MB
#: The multilingual sentence encoder the label and query stages load (label with both measured 483 MB in all).
TEXT_ENCODER_BYTES = 250 * MB
#: align's pose-graph solver, RANSAC and floor-plan code over the interpreter (322 MB measured on two small maps).
ALIGN_BYTES = 100 * MB
#: A rendering worker: forked with the scene, it soon holds its own copy of the pages it touches.
RENDER_WORKER_BYTES = 180 * MB
#: The renderer's per-pixel buffers (rays, depths, colours in float64, the JPEG) of one frame.
RENDER_BYTES_PER_PIXEL = 200


def _cnn(encoder: str) -> bool:
    """Whether the encoder runs a network (everything but the colour statistics)."""
    return encoder != "colour-logchroma"


def embed_peak_bytes(conf: EmbedConfig, frames: int, input_hw: tuple[int, int]) -> int:
    """``embed`` of ``frames`` frames resized to ``input_hw``: the network, the batches decoded ahead
    (``workers`` + 2 of ``batch_size`` images), one pass's activations and a checkpoint's rows twice (the
    blocks and their concatenation). The NPZ is streamed: nothing else grows with ``frames``."""
    pixels = input_hw[0] * input_hw[1]
    network = TORCH_BYTES + 8 * pixels * CNN_BYTES_PER_PIXEL if _cnn(conf.encoder) else 0
    decoded = (conf.workers + 2) * conf.batch_size * pixels * INPUT_BYTES_PER_PIXEL
    checkpoint = 2 * min(frames, conf.checkpoint_frames) * MAX_DIM * 4
    return int(PYTHON_BYTES + network + decoded + checkpoint + frames * FRAME_ROW_BYTES)


def segment_peak_bytes(conf: SegmentConfig, frames: int, dim: int) -> int:
    """``segment`` of ``frames`` descriptors of ``dim`` float32: the descriptors (shared with the forked
    workers), per process one chunk's windows, and the keyframe choice's copies of the longest segment's
    descriptors (gathered in float32, then in float64: 12 bytes a value; one segment may be the recording)."""
    workers = max(1, conf.workers)
    chunk = min(conf.chunk_frames, -(-frames // workers)) + conf.window
    per_process = chunk * conf.window * SEGMENT_BYTES_PER_WINDOW_FRAME
    descriptors = frames * dim * (4 + 12)
    return int(PYTHON_BYTES + descriptors + workers * per_process + (workers - 1) * WORKER_BYTES
               + frames * FRAME_ROW_BYTES)


def build_graph_peak_bytes(frames: int, dim: int, segments: int) -> int:
    """``build-graph``: the descriptors, once more for the keyframes and places gathered from them, the
    frames table and per-frame poses and covariances, and per segment its node, edges and evidence."""
    return int(PYTHON_BYTES + 2 * frames * dim * 4 + frames * FRAME_ROW_BYTES + segments * 64 * 1024)


def align_peak_bytes(nodes: list[int], npz_bytes: int, parquet_bytes: int) -> int:
    """``align`` of graphs with ``nodes`` nodes each, whose NPZ arrays (node descriptors) take ``npz_bytes``
    and Parquet tables (frames, trajectories, segments, decisions) ``parquet_bytes`` on disk: the arrays
    read, shifted and fused (three copies), the tables decoded and concatenated, and the similarities
    between every pair of inputs' nodes."""
    pairs = sum(a * b for i, a in enumerate(nodes) for b in nodes[i + 1:])
    return int(PYTHON_BYTES + ALIGN_BYTES + 3 * npz_bytes + PARQUET_EXPANSION * parquet_bytes + pairs * 8 * 4)


def label_peak_bytes(detector_runs: bool, frames: int) -> int:
    """``label`` of ``frames`` labelled frames: the sentence encoder, the detector when it runs on images
    (one frame and its tiles at a time), and per frame its detections and the frames table's row."""
    return int(PYTHON_BYTES + TEXT_ENCODER_BYTES + (DETECTOR_BYTES if detector_runs else 0)
               + frames * FRAME_ROW_BYTES)


def simulate_peak_bytes(frames: int, width: int, height: int, workers: int) -> int:
    """``simulate``: the route and per-frame ground truth, and per rendering process a worker and the
    frames of the chunks it has in flight (three chunks of 16 per worker are queued)."""
    workers = max(1, workers)
    render = RENDER_BYTES_PER_PIXEL * width * height
    queued = 3 * 16 * width * height * 3  # JPEG bytes are smaller; bound them by the raw frame
    return int(PYTHON_BYTES + workers * (RENDER_WORKER_BYTES + render + queued) + frames * FRAME_ROW_BYTES)


def vpr_peak_bytes(conf: EmbedConfig, references: int, queries: int, input_hw: tuple[int, int]) -> int:
    """``evaluate vpr``: embedding as :func:`embed_peak_bytes`, all descriptors kept, and the (queries,
    references) similarity in float64 twice (the matrix and its sequence-filtered or sorted copy)."""
    embedding = embed_peak_bytes(conf, 0, input_hw)
    return int(embedding + (references + queries) * MAX_DIM * 4 * 2 + 2 * queries * references * 8)
