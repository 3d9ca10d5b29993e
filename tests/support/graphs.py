"""Small hand-made graphs for the readers', writers', exporters' and evaluators' tests."""

from __future__ import annotations

import numpy as np

from vtslam_cli.core.mapping.graph import EdgeKind, Graph, PoseFrame


def small_graph() -> Graph:
    rng = np.random.default_rng(0)
    desc = rng.normal(size=(5, 8)).astype(np.float32)
    desc /= np.linalg.norm(desc, axis=1, keepdims=True)
    return Graph(
        node_id=np.array([0, 1, 7]),
        pose=np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 3.1], [2.0, -1.0, -3.1]]),
        cov=np.stack([np.eye(3) * (i + 1) * 0.01 for i in range(3)]),
        keyframes=((0, 1), (5,), (9, 10)),
        keyframe_images=(("a.jpeg", "b.jpeg"), ("c.jpeg",), ("d.jpeg", "e.jpeg")),
        segments=((0,), (1,), (2, 4)),
        gt_xy=np.array([[0.0, 0.1], [np.nan, np.nan], [2.0, -1.0]]),
        room=("CR-A", None, "1PO-A"),
        category=("CR", None, "1PO"),
        edge_u=np.array([0, 1, 7]),
        edge_v=np.array([1, 7, 0]),
        edge_kind=(EdgeKind.SEQUENTIAL, EdgeKind.SEQUENTIAL, EdgeKind.LOOP),
        edge_length_m=np.array([1.118, 1.802, 2.236]),
        descriptors=desc,
        descriptor_node=np.array([0, 0, 1, 7, 7]),
        descriptor_frame=np.array([0, 1, 5, 9, 10]),
        pose_frame=PoseFrame.ODOMETRY,
        sequence="seq",
    )


def graph_at(gt: np.ndarray, edges: list[tuple[int, int]], segments: list[tuple[int, ...]]) -> Graph:
    """An aligned map whose K nodes stand at their ground truth ``gt`` (K, 2), with ``edges`` and the segments of
    each node."""
    k = len(gt)
    return Graph(
        node_id=np.arange(k), pose=np.column_stack([gt, np.zeros(k)]), cov=np.tile(np.eye(3), (k, 1, 1)),
        keyframes=tuple(() for _ in range(k)), keyframe_images=tuple(() for _ in range(k)),
        segments=tuple(segments), gt_xy=gt, room=tuple("R-A" for _ in range(k)), category=tuple("R" for _ in range(k)),
        edge_u=np.array([u for u, _ in edges]), edge_v=np.array([v for _, v in edges]),
        edge_kind=tuple(EdgeKind.SEQUENTIAL for _ in edges), edge_length_m=np.ones(len(edges)),
        descriptors=np.zeros((0, 4), np.float32), descriptor_node=np.zeros(0), descriptor_frame=np.zeros(0),
        pose_frame=PoseFrame.ALIGNED,
    )
