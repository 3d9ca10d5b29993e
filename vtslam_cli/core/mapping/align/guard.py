"""The guard after the joint optimisation: fusions that bend a recording's own map beyond its covariances
are undone.

A correct fusion moves a recording's poses only as far as its odometry and closures allow: their whitened
residuals at the fused solution stay near those without the fusions. For every input the guard compares χ²
of its own factors (odometry steps and its own loop closures) at the joint optimum with χ² at a reference:
the joint optimum without the "same place" ties (the inputs' own factors and the appearance factors alone).
When the increase exceeds the ``guard_quantile`` of a χ² with three degrees of freedom per "same place" tie
touching the input (what the ties can explain), the tie of that input with the largest whitened residual is
undone — its member leaves the place. A tie whose two members stay farther apart than
``fusion_view_offset_m`` is undone too: the robust kernel let the recordings' odometry keep them apart (no
shared view could be that far off), so the fused place, their mean, would lie where neither recording was.
Then the map is optimised again, up to ``guard_max_rounds`` times.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np
from scipy.stats import chi2

from vtslam_cli.core.geometry import relative, wrap_angle
from vtslam_cli.core.mapping.align.associate import _Between
from vtslam_cli.core.mapping.align.types import AlignConfig

__all__ = ["GuardStep", "PlaceTie", "guard_fusions", "translation_residuals", "whitened_squares"]


@dataclasses.dataclass(frozen=True)
class PlaceTie:
    """A "same place" factor and what it ties: member ``member`` (input, row) to ``head``, the member it hangs from
    in its place's tree of shared views (else the place's first member)."""

    factor: _Between
    place: int  # index into the members list
    member: tuple[int, int]
    head: tuple[int, int]
    frames: tuple[int, int] = (-1, -1)  # (head's view, member's view) the factor ties; (−1, −1): the nodes


@dataclasses.dataclass(frozen=True)
class GuardStep:
    """One undone tie: which member left which place, and the numbers behind it."""

    member: tuple[int, int]  # (input, row), processing order
    place: tuple[tuple[int, int], ...]  # the place's remaining members
    input: int  # the input whose own factors disagreed
    value: float
    limit: float
    residual: float
    reason: str  # "odometry": the input's own factors disagreed (χ²); "apart": the tie's members stayed apart (m)


def _factor_errors(factors: Sequence[_Between], poses: np.ndarray) -> np.ndarray:
    """Error (F, 3) of each between factor at ``poses`` (V, 3): relative pose less measurement, angle wrapped."""
    i = np.array([f.i for f in factors], dtype=np.int64)
    j = np.array([f.j for f in factors], dtype=np.int64)
    error = relative(poses[i], poses[j]) - np.array([f.measured for f in factors], dtype=float).reshape(-1, 3)
    error[:, 2] = wrap_angle(error[:, 2])
    return error


def whitened_squares(factors: Sequence[_Between], poses: np.ndarray) -> np.ndarray:
    """Squared whitened residual (F,) of each between factor at ``poses`` (V, 3)."""
    if not factors:
        return np.zeros(0)
    sigma = np.array([[f.sigma_xy_m, f.sigma_xy_m, f.sigma_theta_rad] for f in factors], dtype=float)
    return np.sum((_factor_errors(factors, poses) / sigma) ** 2, axis=1)


def translation_residuals(factors: Sequence[_Between], poses: np.ndarray) -> np.ndarray:
    """Translation residual (F,) in metres of each between factor at ``poses`` (V, 3)."""
    if not factors:
        return np.zeros(0)
    return np.linalg.norm(_factor_errors(factors, poses)[:, :2], axis=1)


def _disagreeing(own: Sequence[Sequence[_Between]], ties: Sequence[PlaceTie], reference: np.ndarray,
                 opt: np.ndarray, quantile: float) -> list[tuple[int, float, float]]:
    """Inputs whose own χ² rose beyond what their ties allow: (input, increase, allowed)."""
    out = []
    for k, factors in enumerate(own):
        touching = sum(1 for t in ties if t.member[0] == k or t.head[0] == k)
        if not factors or not touching:
            continue
        increase = float(whitened_squares(factors, opt).sum() - whitened_squares(factors, reference).sum())
        allowed = float(chi2.ppf(quantile, 3 * touching))
        if increase > allowed:
            out.append((k, increase, allowed))
    return out


def _undo(members: list[list[tuple[int, int]]], tie: PlaceTie, k: int, increase: float, allowed: float,
          residual: float, reason: str) -> GuardStep:
    """Take the tie's member out of its place (it becomes a place of its own, appended)."""
    members[tie.place].remove(tie.member)
    members.append([tie.member])
    return GuardStep(tie.member, tuple(members[tie.place]), k, float(increase), float(allowed),
                     float(np.sqrt(residual)), reason)


def guard_fusions(
    members: list[list[tuple[int, int]]],
    own: Sequence[Sequence[_Between]],
    ties_of: Callable[[list[list[tuple[int, int]]]], list[PlaceTie]],
    optimise: Callable[[np.ndarray, list[PlaceTie]], np.ndarray],
    reference: np.ndarray,
    opt: np.ndarray,
    config: AlignConfig,
) -> tuple[list[list[tuple[int, int]]], np.ndarray, list[GuardStep]]:
    """Undo the ties that make a recording disagree with the fused map; returns (members, poses, steps).

    ``own[k]`` are input k's own factors (global variable indices), ``ties_of(members)`` the "same place"
    ties of a membership, ``optimise(start, ties)`` the joint optimum under the inputs' factors and those
    ties, ``reference`` the poses the χ² rise is measured from. A member that leaves a place becomes a place
    of its own (appended).
    """
    members = [list(group) for group in members]
    steps: list[GuardStep] = []
    for _ in range(config.guard_max_rounds):
        ties = ties_of(members)
        bad = _disagreeing(own, ties, reference, opt, config.guard_quantile)
        residual = whitened_squares([t.factor for t in ties], opt)
        gap = translation_residuals([t.factor for t in ties], opt)
        apart = [(e, t.member[0]) for e, t in enumerate(ties) if gap[e] > config.fusion_view_offset_m]
        if not bad and not apart:
            break
        undone: set[int] = set()
        for e, k in apart:
            undone.add(e)
            steps.append(_undo(members, ties[e], k, float(gap[e]), config.fusion_view_offset_m, residual[e], "apart"))
        for k, increase, allowed in bad:
            mine = [e for e, t in enumerate(ties) if (t.member[0] == k or t.head[0] == k) and e not in undone]
            if not mine:
                continue
            worst = max(mine, key=lambda e: residual[e])
            undone.add(worst)
            steps.append(_undo(members, ties[worst], k, increase, allowed, residual[worst], "odometry"))
        opt = optimise(opt, ties_of(members))
    members = [group for group in members if group]
    return members, opt, steps
