import numpy as np
import pytest

from vtslam_cli.core.geometry import compose, relative
from vtslam_cli.core.mapping.pose_graph import PoseGraph, RobustKernel, Solver, robust_weight
from vtslam_cli.errors import ShapeError

SQUARE = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, np.pi / 2], [4.0, 4.0, np.pi], [0.0, 4.0, -np.pi / 2],
                   [0.0, 0.0, 0.0]])
ODO_COV = np.diag([0.01, 0.01, 0.004])
LOOP_COV = np.diag([0.01, 0.01, 0.01])


def drifting_square(solver: Solver, kernel: RobustKernel = RobustKernel.CAUCHY) -> PoseGraph:
    """Four sides with a heading bias per side; pose 4 is where pose 0 was."""
    graph = PoseGraph(solver=solver, kernel=kernel)
    estimate = SQUARE[0]
    graph.add_pose(0, estimate)
    for k in range(1, 5):
        rel = relative(SQUARE[k - 1], SQUARE[k]) + np.array([0.05, 0.0, 0.06])
        estimate = compose(estimate, rel)
        graph.add_pose(k, estimate)
        graph.add_odometry(k - 1, k, rel, ODO_COV)
    graph.update()
    return graph


@pytest.mark.parametrize("solver", list(Solver))
def test_loop_closure_pulls_the_end_back(solver: Solver) -> None:
    graph = drifting_square(solver)
    before = np.linalg.norm(graph.pose(4)[:2])
    cov_before = graph.world_covariances([2])[0]
    graph.add_loop(0, 4, np.zeros(3), LOOP_COV)
    graph.optimise()
    after = np.linalg.norm(graph.pose(4)[:2])
    assert before > 0.5 and after < 0.2 * before
    assert np.trace(graph.world_covariances([2])[0]) < np.trace(cov_before)
    assert graph.loop_residuals()[0].weight > 0.5


def test_solvers_agree_after_the_final_optimisation() -> None:
    poses = []
    for solver in Solver:
        graph = drifting_square(solver)
        graph.add_loop(0, 4, np.zeros(3), LOOP_COV)
        graph.optimise()
        poses.append(graph.poses(range(5)))
    np.testing.assert_allclose(poses[0], poses[1], atol=1e-4)


@pytest.mark.parametrize("kernel", list(RobustKernel))
def test_a_wrong_loop_is_down_weighted(kernel: RobustKernel) -> None:
    reference = drifting_square(Solver.LM, kernel)
    reference.optimise()
    graph = drifting_square(Solver.LM, kernel)
    graph.add_loop(1, 3, np.array([10.0, -5.0, 2.0]), LOOP_COV)  # nonsense: 1 and 3 are 5.7 m apart
    graph.optimise()
    assert graph.loop_residuals()[0].weight < 0.1
    # a Gaussian factor this confident would drag the poses metres away; the robust one barely moves them
    shift = np.linalg.norm(graph.poses(range(5))[:, :2] - reference.poses(range(5))[:, :2], axis=1).max()
    assert shift < 1.0


def test_robust_weights() -> None:
    assert robust_weight(RobustKernel.HUBER, 1.0, 0.5) == 1.0
    assert robust_weight(RobustKernel.HUBER, 1.0, 4.0) == pytest.approx(0.25)
    assert robust_weight(RobustKernel.CAUCHY, 1.0, 1.0) == pytest.approx(0.5)
    np.testing.assert_allclose(robust_weight(RobustKernel.CAUCHY, 2.0, np.array([0.0, 2.0])), [1.0, 0.5])


def test_mean_covariance_of_one_key_is_its_marginal() -> None:
    graph = drifting_square(Solver.LM)
    graph.optimise()
    np.testing.assert_allclose(graph.mean_world_covariance([3]), graph.world_covariances([3])[0])
    mean = graph.mean_world_covariance([2, 3])
    assert np.all(np.linalg.eigvalsh(mean) > 0)


def test_pending_pose_reads_its_initial_guess() -> None:
    graph = PoseGraph(solver=Solver.ISAM2)
    graph.add_pose(0, np.array([1.0, 2.0, 0.3]))
    np.testing.assert_allclose(graph.pose(0), [1.0, 2.0, 0.3])
    np.testing.assert_allclose(graph.poses([0]), [[1.0, 2.0, 0.3]])


class TestChecks:
    def test_duplicate_key(self) -> None:
        graph = PoseGraph()
        graph.add_pose(0, np.zeros(3))
        with pytest.raises(ShapeError, match="already exists"):
            graph.add_pose(0, np.zeros(3))

    def test_unknown_key(self) -> None:
        graph = PoseGraph()
        graph.add_pose(0, np.zeros(3))
        with pytest.raises(ShapeError, match="not added"):
            graph.add_odometry(0, 1, np.zeros(3), ODO_COV)

    def test_covariance_not_positive_definite(self) -> None:
        graph = PoseGraph()
        graph.add_pose(0, np.zeros(3))
        graph.add_pose(1, np.zeros(3))
        with pytest.raises(ShapeError, match="positive definite"):
            graph.add_loop(0, 1, np.zeros(3), np.diag([1.0, 0.0, 1.0]))
        with pytest.raises(ShapeError, match=r"\(3, 3\)"):
            graph.add_odometry(0, 1, np.zeros(3), np.eye(2))
