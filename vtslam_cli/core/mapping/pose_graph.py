"""A GTSAM ``Pose2`` pose graph: prior on the first pose, odometry factors, robust loop-closure factors.

Variables are planar poses keyed by integers. Odometry factors are ``BetweenFactorPose2`` with the
covariance dead reckoning propagated; loop closures are ``BetweenFactorPose2`` whose Gaussian noise
is wrapped in a robust (Huber or Cauchy) M-estimator, so that one wrong closure is down-weighted
instead of bending the whole map.

Three ways of keeping the estimate current while the map grows:

- ``Solver.LM``: every :meth:`PoseGraph.update` runs batch Levenberg–Marquardt over all factors,
  warm-started from the last estimate. Exact, but its cost grows with the map.
- ``Solver.ISAM2``: every update is an incremental iSAM2 step (Bayes-tree re-elimination of the
  affected cliques). Cheap for short loops, but a closure onto a pose from long ago re-eliminates
  everything since then.
- ``Solver.WINDOW``: every update runs Levenberg–Marquardt over the given ``free`` keys only (the
  recent ones), the poses their factors reach outside the window held where they are. The cost is
  bounded by the window, and when the window covers the whole graph it is the batch solution.

Whichever, :meth:`PoseGraph.optimise` runs a final batch Levenberg–Marquardt over every factor from
the current estimate, and marginal covariances come from the factor graph at the estimate.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Sequence

import gtsam
import numpy as np

from vtslam_cli.core.geometry import pose_rotation
from vtslam_cli.errors import ShapeError

__all__ = ["LoopResidual", "PoseGraph", "RobustKernel", "Solver", "robust_weight"]


class RobustKernel(str, enum.Enum):
    """The M-estimator wrapped around loop-closure noise."""

    HUBER = "huber"
    CAUCHY = "cauchy"


class Solver(str, enum.Enum):
    """How the estimate is refreshed after each update."""

    LM = "lm"
    ISAM2 = "isam2"
    WINDOW = "window"


@dataclasses.dataclass(frozen=True)
class LoopResidual:
    """A loop factor at the current estimate: its Mahalanobis residual and robust weight in [0, 1]."""

    key_i: int
    key_j: int
    residual: float  # sqrt(eᵀ Σ⁻¹ e) of the Gaussian part
    weight: float  # weight the M-estimator gives the factor (1 = fully trusted)


#: iteration limit of a window update (warm-started, it converges in a few; the final batch
#: optimisation runs to convergence)
_WINDOW_ITERATIONS = 10


def robust_weight(kernel: RobustKernel, k: float, residual: np.ndarray | float) -> np.ndarray | float:
    """Weight of an M-estimator at Mahalanobis residual ``residual`` (threshold ``k``, whitened units)."""
    r = np.abs(np.asarray(residual, dtype=float))
    huber = np.where(r <= k, 1.0, k / np.maximum(r, 1e-300))
    w = huber if kernel is RobustKernel.HUBER else 1.0 / (1.0 + (r / k) ** 2)
    return float(w) if np.ndim(w) == 0 else w


def _pose2(pose: np.ndarray) -> gtsam.Pose2:
    return gtsam.Pose2(float(pose[0]), float(pose[1]), float(pose[2]))


def _check_cov(cov: np.ndarray, what: str) -> np.ndarray:
    cov = np.asarray(cov, dtype=np.float64)
    if cov.shape != (3, 3):
        raise ShapeError(f"{what} covariance must be (3, 3), got {cov.shape}")
    if not np.all(np.isfinite(cov)) or np.min(np.linalg.eigvalsh(0.5 * (cov + cov.T))) <= 0:
        raise ShapeError(f"{what} covariance must be finite and positive definite, got {cov.tolist()}")
    return 0.5 * (cov + cov.T)


class PoseGraph:
    """A growing pose graph; keys are added in any order, the first one added gets the prior."""

    def __init__(
        self,
        *,
        prior_sigma: tuple[float, float, float] = (1e-3, 1e-3, 1e-3),
        kernel: RobustKernel = RobustKernel.CAUCHY,
        kernel_k: float = 1.0,
        solver: Solver = Solver.ISAM2,
        max_iterations: int = 100,
    ) -> None:
        self.kernel = RobustKernel(kernel)
        self.kernel_k = float(kernel_k)
        self.solver = Solver(solver)
        self.max_iterations = int(max_iterations)
        self._prior_noise = gtsam.noiseModel.Diagonal.Sigmas(np.asarray(prior_sigma, dtype=float))
        self._held_noise = gtsam.noiseModel.Diagonal.Sigmas(np.full(3, 1e-6))  # poses outside a window
        self._graph = gtsam.NonlinearFactorGraph()
        self._estimate = gtsam.Values()
        self._pending_graph = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        self._loops: dict[int, tuple[int, int, gtsam.Pose2, np.ndarray]] = {}  # factor id → loop
        self._isam: gtsam.ISAM2 | None = None
        self._marginals: gtsam.Marginals | None = None
        self._keys: list[int] = []
        self._factors: list[gtsam.NonlinearFactor] = []  # between factors, in the order added
        self._factor_keys: list[tuple[int, int]] = []  # the two keys of each between factor
        self._graph_index: list[int] = []  # where each between factor sits in _graph (-1: pending)
        self._pending_ids: list[int] = []  # factor ids of the pending graph, in order (-1: the prior)
        self._by_key: dict[int, list[int]] = {}  # key → indices into _factors
        self._prior: gtsam.NonlinearFactor | None = None
        self._local: tuple[gtsam.NonlinearFactorGraph, gtsam.Values, set[int]] | None = None
        self._array: tuple[np.ndarray, np.ndarray] | None = None  # (sorted keys, poses) of the estimate
        if self.solver is Solver.ISAM2:
            params = gtsam.ISAM2Params()
            params.setRelinearizeThreshold(0.01)
            params.relinearizeSkip = 1
            self._isam = gtsam.ISAM2(params)

    # -- building -------------------------------------------------------------------------------
    @property
    def keys(self) -> list[int]:
        """Keys in the order they were added."""
        return list(self._keys)

    def has(self, key: int) -> bool:
        return self._estimate.exists(int(key)) or self._pending_values.exists(int(key))

    def add_pose(self, key: int, initial: np.ndarray) -> None:
        """Add a pose variable with an initial guess (x_m, y_m, theta_rad); the first one is anchored."""
        key = int(key)
        if self.has(key):
            raise ShapeError(f"pose key {key} already exists")
        self._pending_values.insert(key, _pose2(initial))
        if not self._keys:
            self._prior = gtsam.PriorFactorPose2(key, _pose2(initial), self._prior_noise)
            self._pending_graph.add(self._prior)
            self._pending_ids.append(-1)
        self._keys.append(key)

    def _between(self, i: int, j: int, rel: np.ndarray, noise: gtsam.noiseModel.Base) -> int:
        for key in (i, j):
            if not self.has(key):
                raise ShapeError(f"pose key {key} was not added")
        factor = gtsam.BetweenFactorPose2(int(i), int(j), _pose2(rel), noise)
        fid = len(self._factors)
        self._pending_graph.add(factor)
        self._pending_ids.append(fid)
        for key in {int(i), int(j)}:
            self._by_key.setdefault(key, []).append(fid)
        self._factors.append(factor)
        self._factor_keys.append((int(i), int(j)))
        self._graph_index.append(-1)
        return fid

    def add_odometry(self, i: int, j: int, rel: np.ndarray, cov: np.ndarray) -> None:
        """Odometry factor: pose j seen from pose i is ``rel`` (3,) with covariance ``cov`` (3, 3)."""
        self._between(i, j, rel, gtsam.noiseModel.Gaussian.Covariance(_check_cov(cov, "odometry")))

    def add_loop(self, i: int, j: int, rel: np.ndarray, cov: np.ndarray) -> int:
        """Robust loop-closure factor between poses i and j (relative pose ``rel``, covariance ``cov``).

        Returns the factor's id, for :meth:`loop_weight` and :meth:`remove_loop`.
        """
        cov = _check_cov(cov, "loop")
        base = gtsam.noiseModel.Gaussian.Covariance(cov)
        estimator = (gtsam.noiseModel.mEstimator.Huber.Create(self.kernel_k) if self.kernel is RobustKernel.HUBER
                     else gtsam.noiseModel.mEstimator.Cauchy.Create(self.kernel_k))
        fid = self._between(i, j, rel, gtsam.noiseModel.Robust.Create(estimator, base))
        self._loops[fid] = (int(i), int(j), _pose2(rel), np.linalg.inv(cov))
        return fid

    def loop_weight(self, fid: int) -> LoopResidual:
        """The residual and robust weight of loop factor ``fid`` at the current estimate."""
        i, j, rel, info = self._loops[fid]
        predicted = self._estimate.atPose2(i).between(self._estimate.atPose2(j))
        err = gtsam.Pose2.Logmap(rel.between(predicted))
        r = float(np.sqrt(max(err @ info @ err, 0.0)))
        return LoopResidual(i, j, r, float(robust_weight(self.kernel, self.kernel_k, r)))

    def remove_loop(self, fid: int, restore: dict[int, np.ndarray] | None = None) -> None:
        """Take loop factor ``fid`` out again (after :meth:`update`) and put ``restore`` poses back."""
        index = self._graph_index[fid]
        if index < 0:
            raise ShapeError(f"loop factor {fid} is still pending; call update() first")
        self._graph.remove(index)
        for key in self._factor_keys[fid]:
            self._by_key[key].remove(fid)
        del self._loops[fid]
        for key, pose in (restore or {}).items():
            self._estimate.update(int(key), _pose2(pose))
        self._marginals = None
        self._array = None
        self._local = None
        self._restart_isam()

    # -- solving --------------------------------------------------------------------------------
    def update(self, free: Sequence[int] | None = None) -> None:
        """Fold the pending variables and factors into the estimate (iSAM2 step, batch or windowed LM).

        ``free`` are the keys a ``Solver.WINDOW`` update may move (ignored by the other solvers);
        without them the window solver only adds the pending variables at their initial guesses.
        """
        self._marginals = None
        self._array = None
        self._local = None
        if self.solver is Solver.WINDOW:
            self._push_pending()
            self._estimate = self._with_pending()
            if free is not None:
                self._optimise_window({int(k) for k in free})
        elif self._isam is not None:
            try:
                self._isam.update(self._pending_graph, self._pending_values)
                self._push_pending()
                self._estimate = self._isam.calculateEstimate()
            except RuntimeError:  # a nearly indeterminate step for iSAM2; batch LM copes, then iSAM2 restarts
                self._push_pending()
                self._estimate = self._lm(self._with_pending())
                self._restart_isam()
        else:
            self._push_pending()
            self._estimate = self._lm(self._with_pending())
        self._pending_graph = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()

    def _push_pending(self) -> None:
        """Append the pending factors to the full graph, remembering where each one went."""
        base = self._graph.size()
        for offset, fid in enumerate(self._pending_ids):
            if fid >= 0:
                self._graph_index[fid] = base + offset
        self._pending_ids = []
        self._graph.push_back(self._pending_graph)

    def _optimise_window(self, free: set[int]) -> None:
        """Levenberg–Marquardt over the ``free`` keys; keys their factors reach outside are held fixed."""
        ids = sorted({i for key in free for i in self._by_key.get(key, ())})
        graph = gtsam.NonlinearFactorGraph()
        touched: set[int] = set(free)
        for i in ids:
            graph.add(self._factors[i])
            touched.update(self._factor_keys[i])
        if self._keys and self._keys[0] in free:  # the anchored first pose
            graph.add(self._prior)
        values = gtsam.Values()
        for key in sorted(touched):
            values.insert(key, self._estimate.atPose2(key))
            if key not in free:
                graph.add(gtsam.PriorFactorPose2(key, self._estimate.atPose2(key), self._held_noise))
        if not graph.size():
            return
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(min(self.max_iterations, _WINDOW_ITERATIONS))
        result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
        for key in free:
            if result.exists(key):
                self._estimate.update(key, result.atPose2(key))
        self._local = (graph, result, free)

    def _with_pending(self) -> gtsam.Values:
        """The estimate with the pending variables inserted at their initial guesses (in place)."""
        pending = self._pending_values.keys()  # a gtsam KeyVector
        for key in pending:
            if not self._estimate.exists(key):
                self._estimate.insert(key, self._pending_values.atPose2(key))
        return self._estimate

    def _restart_isam(self) -> None:
        """A fresh iSAM2 linearised at the current estimate, holding every factor so far."""
        if self._isam is not None:
            self._isam = gtsam.ISAM2(self._isam.params())
            self._isam.update(self._graph, self._estimate)

    def _lm(self, values: gtsam.Values) -> gtsam.Values:
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(self.max_iterations)
        return gtsam.LevenbergMarquardtOptimizer(self._graph, values, params).optimize()

    def optimise(self) -> None:
        """Update, then run batch Levenberg–Marquardt over every factor from the current estimate."""
        self.update()
        if self._keys:
            self._estimate = self._lm(self._estimate)
        self._marginals = None
        self._array = None
        self._local = None
        self._restart_isam()  # so that later updates build on the batch solution

    # -- reading --------------------------------------------------------------------------------
    def pose(self, key: int) -> np.ndarray:
        """Current estimate (3,) of a key (its initial guess while it is still pending)."""
        key = int(key)
        values = self._estimate if self._estimate.exists(key) else self._pending_values
        p = values.atPose2(key)
        return np.array([p.x(), p.y(), p.theta()])

    def poses(self, keys: list[int] | np.ndarray) -> np.ndarray:
        """Current estimates (K, 3) of updated ``keys`` (pending ones: their initial guess)."""
        if self._array is None:
            self._array = (np.asarray(self._estimate.keys(), dtype=np.int64),
                           np.asarray(gtsam.utilities.extractPose2(self._estimate), dtype=np.float64).reshape(-1, 3))
        known, table = self._array
        keys = np.asarray(keys, dtype=np.int64).reshape(-1)
        rows = np.searchsorted(known, keys)
        found = (rows < len(known)) & (known[np.minimum(rows, max(len(known) - 1, 0))] == keys) if len(known) \
            else np.zeros(len(keys), dtype=bool)
        out = np.empty((len(keys), 3))
        out[found] = table[rows[found]]
        for i in np.flatnonzero(~found):
            out[i] = self.pose(int(keys[i]))
        return out

    def covariance(self, key: int) -> np.ndarray:
        """Marginal covariance (3, 3) of an updated key, in the key's own (body) frame, as GTSAM returns it."""
        key = int(key)
        if self._isam is not None:
            return np.asarray(self._isam.marginalCovariance(key))
        if self._local is not None and key in self._local[2]:  # relative to the poses held outside the window
            graph, result, _ = self._local
            return np.asarray(gtsam.Marginals(graph, result).marginalCovariance(key))
        if self._marginals is None:
            self._marginals = gtsam.Marginals(self._graph, self._estimate)
        return np.asarray(self._marginals.marginalCovariance(key))

    def joint_world_covariances(self, keys: list[int] | np.ndarray) -> np.ndarray:
        """World-frame marginal covariances (K, 3, 3) of several keys from one joint marginal.

        One joint query over the factor graph at the estimate is much cheaper on a long chain
        than one marginal query per key; the blocks on the diagonal are each key's marginal.
        """
        keys = [int(k) for k in keys]
        if not keys:
            return np.zeros((0, 3, 3))
        unique = sorted(set(keys))
        if self._marginals is None:
            self._marginals = gtsam.Marginals(self._graph, self._estimate)
        joint = self._marginals.jointMarginalCovariance(gtsam.KeyVector(unique))
        blocks = {k: np.asarray(joint.at(k, k)) for k in unique}
        out = np.zeros((len(keys), 3, 3))
        for row, key in enumerate(keys):
            rot = pose_rotation(self.pose(key)[2])
            out[row] = rot @ blocks[key] @ rot.T
        return out

    def world_covariances(self, keys: list[int] | np.ndarray) -> np.ndarray:
        """Marginal covariances (K, 3, 3) rotated into the world frame (GTSAM's are body-frame)."""
        out = np.zeros((len(keys), 3, 3))
        for row, key in enumerate(keys):
            cov = self.covariance(int(key))
            rot = pose_rotation(self.pose(int(key))[2])
            out[row] = rot @ cov @ rot.T
        return out

    def mean_world_covariance(self, keys: list[int]) -> np.ndarray:
        """World-frame covariance (3, 3) of the mean of several poses, from their joint marginal.

        The mean of correlated poses is less certain than the average of their covariances
        suggests when they are correlated, and more certain when they are independent; the joint
        marginal captures both. A single key gives its own marginal.
        """
        keys = sorted(int(k) for k in keys)
        if len(keys) == 1:
            return self.world_covariances(keys)[0]
        if self._marginals is None:
            self._marginals = gtsam.Marginals(self._graph, self._estimate)
        joint = np.asarray(self._marginals.jointMarginalCovariance(gtsam.KeyVector(keys))
                           .fullMatrix())  # (3m, 3m) body-frame blocks in key order
        m = len(keys)
        jac = np.zeros((3, 3 * m))  # d(mean, world) / d(body perturbations)
        for row, key in enumerate(keys):
            jac[:, 3 * row: 3 * row + 3] = pose_rotation(self.pose(int(key))[2]) / m
        cov = jac @ joint @ jac.T
        return 0.5 * (cov + cov.T)

    def loop_residuals(self) -> list[LoopResidual]:
        """Every loop factor's residual and robust weight at the current estimate."""
        return [self.loop_weight(fid) for fid in sorted(self._loops)]

    def total_error(self) -> float:
        """Total (robust) factor-graph error at the current estimate."""
        return float(self._graph.error(self._estimate))
