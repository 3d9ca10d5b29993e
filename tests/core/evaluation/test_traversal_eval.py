"""Edges with no traversal behind them, judged by where each place's frames were."""

import numpy as np

from tests.support.graphs import graph_at
from vtslam_cli.core.evaluation.traversal_eval import frame_recordings, undriven_edges


class TestUndrivenEdges:
    @staticmethod
    def corridor() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Recording 0 drives KT (0, 0) → next (6, 0), 0.5 m a frame; recording 1 drives (3, 16) → PA (3, 12.2)."""
        a = np.column_stack([np.arange(0.0, 6.5, 0.5), np.zeros(13)])
        b = np.column_stack([np.full(8, 3.0), np.linspace(16.0, 12.2, 8)])
        node = np.concatenate([np.where(a[:, 0] < 3.0, 0, 1), np.where(b[:, 1] > 14.0, 2, 3)])
        return np.vstack([a, b]), node, np.repeat([0, 1], [13, 8])

    def test_an_edge_between_places_no_recording_drove_between_is_counted(self) -> None:
        """KT ↔ PA: 12.2 m apart in truth, joined by a 3 m edge in the map; nobody drove it."""
        gt_frames, node, recording = self.corridor()
        nodes = np.array([[0.0, 0.0], [6.0, 0.0], [3.0, 16.0], [3.0, 12.2]])
        graph = graph_at(nodes, [(0, 1), (2, 3), (0, 3)], [(0,), (1,), (2,), (3,)])
        assert undriven_edges(graph, node, gt_frames, recording) == [2]

    def test_a_place_on_the_way_supports_a_rerouted_edge(self) -> None:
        """Recording 1 also stopped at (3, 0.3), on recording 0's way KT → next: KT ↔ that place was driven."""
        gt_frames, node, recording = self.corridor()
        gt_frames = np.vstack([gt_frames, [[3.0, 0.3], [3.0, 0.3]]])
        node, recording = np.concatenate([node, [4, 4]]), np.concatenate([recording, [1, 1]])
        nodes = np.array([[0.0, 0.0], [6.0, 0.0], [3.0, 16.0], [3.0, 12.2], [3.0, 0.3]])
        graph = graph_at(nodes, [(0, 4), (4, 1), (2, 3), (3, 4)], [(0,), (1,), (2,), (3,), (4,)])
        assert undriven_edges(graph, node, gt_frames, recording) == []

    def test_a_long_place_entered_at_its_end_is_driven_into(self) -> None:
        """An office, then a 12 m corridor place the robot enters at its end: the edge to the corridor is driven
        though the corridor's mean position lies 6 m from the office (the old figure counted it)."""
        office = np.column_stack([np.linspace(-2.0, -0.6, 8), np.zeros(8)])
        corridor = np.column_stack([np.linspace(0.0, 12.0, 25), np.zeros(25)])
        gt_frames = np.vstack([office, corridor])
        node = np.repeat([0, 1], [8, 25])
        graph = graph_at(np.array([[-1.3, 0.0], [6.0, 0.0]]), [(0, 1)], [(0,), (1,)])
        assert undriven_edges(graph, node, gt_frames, np.zeros(33, np.int64)) == []

    def test_recordings_of_a_fused_map(self) -> None:
        assert frame_recordings([0, 3], np.arange(5)).tolist() == [0, 0, 0, 1, 1]
        assert frame_recordings(None, np.arange(3)).tolist() == [0, 0, 0]
