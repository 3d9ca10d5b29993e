"""The guard after the joint optimisation: a fusion that bends a recording's own odometry is undone."""

import numpy as np

from vtslam_cli.core.mapping.align import AlignConfig
from vtslam_cli.core.mapping.align.associate import _Between, _optimise
from vtslam_cli.core.mapping.align.guard import PlaceTie, guard_fusions, whitened_squares


def _corridors(n: int = 6) -> tuple[np.ndarray, list[list[_Between]]]:
    """Two recordings of one corridor, n places 1 m apart, exact odometry; B's variables follow A's."""
    init = np.array([[float(i), 0.0, 0.0] for i in range(n)] + [[float(i), 0.2, 0.0] for i in range(n)])
    step = np.array([1.0, 0.0, 0.0])
    own = [[_Between(o + i, o + i + 1, step, 0.05, 0.05, robust=False) for i in range(n - 1)] for o in (0, n)]
    return init, own


def _guard(members: list[list[tuple[int, int]]], config: AlignConfig, n: int = 6):
    init, own = _corridors(n)

    def ties_of(groups):
        out = []
        for c, group in enumerate(groups):
            head = group[0][0] * n + group[0][1]
            for k, r in group[1:]:
                out.append(PlaceTie(_Between(head, k * n + r, np.zeros(3), 0.5, 1.0, robust=True), c, (k, r),
                                    group[0]))
        return out

    def optimise(start, ties):
        return _optimise(start, [f for o in own for f in o] + [t.factor for t in ties], config, covariances=False)[0]

    opt = optimise(init, ties_of(members))
    return guard_fusions(members, own, ties_of, optimise, init, opt, config), own


def test_a_false_fusion_is_undone_and_the_true_ones_kept():
    """B's place 5 fused into A's place 1 (4 m apart along both odometries): B's odometry cannot allow it."""
    members = [[(0, 0), (1, 0)], [(0, 1), (1, 5)], [(0, 3), (1, 3)], [(0, 2)], [(0, 4)], [(0, 5)], [(1, 1)],
               [(1, 2)], [(1, 4)]]
    (guarded, opt, steps), own = _guard(members, AlignConfig())
    assert [(s.member, s.reason) for s in steps] == [((1, 5), "apart")]
    assert [(0, 0), (1, 0)] in guarded and [(0, 3), (1, 3)] in guarded and [(1, 5)] in guarded
    assert steps[0].value > steps[0].limit
    # after the undo the recordings' odometry holds again
    assert whitened_squares(own[1], opt).sum() < 1.0


def test_correct_fusions_pass_the_guard():
    members = [[(0, r), (1, r)] for r in range(6)]
    (guarded, _, steps), _ = _guard(members, AlignConfig())
    assert steps == [] and guarded == members


def test_the_guard_can_be_switched_off():
    members = [[(0, 0), (1, 0)], [(0, 1), (1, 5)]] + [[(0, r)] for r in range(2, 6)] + [[(1, r)] for r in range(1, 5)]
    (guarded, _, steps), _ = _guard(members, AlignConfig(guard_max_rounds=0))
    assert steps == [] and guarded == members
