import numpy as np

from tests.support.synthetic_maps import EITHER_WAY, make_recording, make_world, snake_route, write_recording
from vtslam_cli.core.floorplan import Floorplan
from vtslam_cli.stages import align as align_stage
from vtslam_cli.viz.align import save_alignment_figure

PNG = b"\x89PNG\r\n\x1a\n"


def _aligned(tmp_path):
    world = make_world()
    a = make_recording(world, snake_route(world, "rows"), seed=1, sequence="a")
    b = make_recording(world, snake_route(world, "cols"), seed=2, sequence="b", world_from_frame=(0.5, 2.0, 1.0))
    runs = [write_recording(tmp_path / "a", a.graph), write_recording(tmp_path / "b", b.graph)]
    align_stage.run(EITHER_WAY, runs, tmp_path / "ab")
    return align_stage.alignment_view(tmp_path / "ab")


def test_alignment_view_moves_the_inputs_into_the_aligned_frame(tmp_path):
    view = _aligned(tmp_path)
    assert [label for label, _ in view.inputs] == ["a", "b"]
    moved_b = view.inputs[1][1]
    # After registration b's nodes lie on the fused map's places (within the association gate).
    dist = np.linalg.norm(moved_b.pose[:, None, :2] - view.fused.pose[None, :, :2], axis=2).min(axis=1)
    assert np.median(dist) < 1.0
    assert view.shared.shape == (view.fused.num_nodes,) and view.shared.sum() > 0.8 * view.fused.num_nodes


def test_figure_is_a_png_with_and_without_a_floor_plan(tmp_path):
    view = _aligned(tmp_path)
    plain = save_alignment_figure(tmp_path / "plain.png", view.fused, view.inputs, shared=view.shared)
    assert plain.read_bytes()[:8] == PNG
    plan = Floorplan(np.full((400, 400), 254, np.uint8), 0.1, (-10.0, -10.0), (), (0.2, 1.0, -2.0))
    on_plan = save_alignment_figure(tmp_path / "plan.png", view.fused, view.inputs, floorplan=plan)
    assert on_plan.read_bytes()[:8] == PNG and on_plan.stat().st_size > 10_000


def test_the_inputs_may_have_moved_away(tmp_path):
    view = _aligned(tmp_path)
    assert len(view.inputs) == 2
    (tmp_path / "b" / "nodes.parquet").unlink()
    again = align_stage.alignment_view(tmp_path / "ab")
    assert [label for label, _ in again.inputs] == ["a"]
