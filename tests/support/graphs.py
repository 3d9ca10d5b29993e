"""A small hand-made graph (three nodes, a loop) for the readers', writers' and exporters' tests."""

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
