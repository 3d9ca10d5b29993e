"""The algebraic connectivity λ2 of a sliding window of frames, for every frame (after Boal & Sánchez-Miralles).

For frame t the window holds the last n frames t−n+1 … t. Their affinities are the similarities of the
L2-normalised descriptors mapped to [0, 1] (zero diagonal); with degrees D the symmetric normalised
Laplacian is L = I − D^−½ A D^−½ and λ2 is its second-smallest eigenvalue. λ2 is high (at most
n/(n−1)) while the window shows one place and falls when a new place enters it; the valleys of the series
mark place changes. Frames before the window first fills (t < n−1) have no λ2 (NaN): the warm-up is
explicit.

The batch path computes λ2 for every frame without a Python loop per frame: the affinity band of all
frames comes from blocked float32 matrix products (each frame against its n−1 predecessors); the largest
eigenvalue of D^−½ A D^−½ is 1 with the known eigenvector D^½1 (deflated), so λ2 = 1 − μ2 with μ2 the
top of the rest. Seven float32 Lanczos steps from two different starts bound μ2 from below; a window is
accepted when one run's Ritz value has a residual bound under 5e-6 (an eigenvalue lies that close) and
both runs agree within 1e-6 (the same, top, eigenvalue: a start nearly orthogonal to the Fiedler vector
converges to a lower one). Any other window gets a float64 Cholesky factorisation of
(μ + ε)I − D^−½AD^−½ + 2vvᵀ that certifies μ2 ≤ μ + ε from above, and failing that the dense symmetric
eigensolver. λ2 is within ``LAMBDA2_TOLERANCE`` (1e-5) of the dense float64 eigensolver (tested on every
window of simulated and rendered sequences; measured errors are below 2e-6).
:func:`window_lambda2_reference` is the thesis's per-frame loop (``numpy.linalg.eig`` on each window),
kept for tests and the benchmark.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import enum
import functools
import itertools
import multiprocessing
import sys
from collections.abc import Iterator

import numpy as np
from numpy.lib.stride_tricks import as_strided
from threadpoolctl import threadpool_limits

from vtslam_cli.core.progress import ProgressFn, no_progress
from vtslam_cli.errors import ShapeError

__all__ = [
    "LAMBDA2_TOLERANCE",
    "Lambda2Stats",
    "SimilarityMapping",
    "affinity",
    "check_descriptors",
    "lambda2_max",
    "window_affinity",
    "window_lambda2",
    "window_lambda2_reference",
    "window_matrix_lambda2",
]

#: Affinities are kept at or above this so that every degree is positive.
AFFINITY_FLOOR = 1e-12
#: λ2 of every window is within this of NumPy's ``eigvalsh`` on the float64 window (absolute; λ2 ≤ n/(n−1)).
LAMBDA2_TOLERANCE = 1e-5
#: Lanczos steps per window (at most n−1).
_LANCZOS_STEPS = 7
#: Bisection steps refining the Laguerre bracket of the top Ritz value (where it is still wide).
_BISECTIONS = 30
#: A Lanczos residual below this ends the recurrence (the Krylov space is invariant to float32 precision).
_BREAKDOWN = 1e-6
#: Windows with λ2 below this (two places joined by floor affinities only) are solved densely in float64:
#: there λ2 is ~1e-12 and float32 rounding would scramble the order of such values (the valley minimum).
_DENSE_BELOW = 1e-6
#: A Ritz value whose residual bound is below this lies that close to an eigenvalue of S A S.
_RESIDUAL_BOUND = 5e-6
#: Windows whose two Lanczos runs agree on μ2 within this are accepted; the others go to the certificate.
_AGREEMENT = 1e-6
#: A Cholesky factorisation certifies that μ2 (the top of S A S on v⊥) lies at most this above its lower bound.
_CERTIFY_EPS = 5e-6
#: Windows per Lanczos block (larger blocks spend less on Python; its vectors (P, 2, n) stay small).
_BLOCK = 4096
#: Fewer windows are computed in one chunk by the calling thread (starting workers costs more).
_PARALLEL_FROM = 2048
#: Windows per certificate block (its float64 matrices stay in the L2 cache).
_CERTIFY_BLOCK = 64
#: Cosines closer than this to 0 are recomputed in float64 for the clipped mapping (float32 errs by ~3e-7).
_KINK = 1e-4
#: Frames per matrix product of the affinity band.
_GRAM_BLOCK = 8
#: Window rows whose degree (from a difference of prefix sums over the band, absolute error ~1e-14) falls
#: below this are summed directly: a frame whose affinities are all near the floor would otherwise get a
#: degree off by a few percent, and with it a wrong λ2.
_EXACT_DEGREE_BELOW = 1e-6
#: Diagonal entry standing in for Lanczos steps after a breakdown (below the spectrum of S A S, in [−1, 1]).
_INERT = -4.0


class SimilarityMapping(str, enum.Enum):
    """How a cosine similarity c ∈ [−1, 1] becomes an affinity in [0, 1]."""

    HALF_COSINE = "half_cosine"  # (1 + c) / 2
    CLIPPED_COSINE = "clipped_cosine"  # max(c, 0)
    GAUSSIAN = "gaussian"  # exp(−(1 − c) / kernel_width) = exp(−‖x − y‖² / (2·kernel_width))


def lambda2_max(window: int) -> float:
    """The largest λ2 a window of n frames can have, n/(n−1) (the complete graph with equal weights)."""
    return window / (window - 1)


def affinity(cosine: np.ndarray, mapping: SimilarityMapping, kernel_width: float = 0.1) -> np.ndarray:
    """Cosine similarities (any shape) → affinities in [AFFINITY_FLOOR, 1] (a new float64 array)."""
    c = np.clip(np.asarray(cosine, dtype=np.float64), -1.0, 1.0)
    if mapping is SimilarityMapping.HALF_COSINE:
        out = 0.5 * (1.0 + c)
    elif mapping is SimilarityMapping.CLIPPED_COSINE:
        out = np.maximum(c, 0.0)
    else:
        out = np.exp((c - 1.0) / kernel_width)
    return np.maximum(out, AFFINITY_FLOOR, out=out)


def check_descriptors(desc: np.ndarray) -> np.ndarray:
    """``desc`` as an array, checked to be (N, D) floats (else :class:`ShapeError`)."""
    desc = np.asarray(desc)
    if desc.ndim != 2 or desc.shape[1] < 1 or not np.issubdtype(desc.dtype, np.floating):
        raise ShapeError(f"descriptors must be a (N, D) float array, got {desc.shape} {desc.dtype}")
    return desc


# ---------------------------------------------------------------------------------------------------------
# λ2 of one window, and the thesis's per-frame loop


def window_affinity(window_desc: np.ndarray, mapping: SimilarityMapping, kernel_width: float) -> np.ndarray:
    """Affinity matrix (n, n) float64 of one window's descriptors (n, D), zero diagonal."""
    x = np.asarray(window_desc, dtype=np.float64)  # (n, D)
    a = affinity(x @ x.T, mapping, kernel_width)  # (n, n)
    np.fill_diagonal(a, 0.0)
    return a


def window_matrix_lambda2(a: np.ndarray) -> float:
    """λ2 of the symmetric normalised Laplacian of one affinity matrix ``a`` (n, n), zero diagonal."""
    s = 1.0 / np.sqrt(a.sum(axis=1))
    lap = np.eye(len(a)) - s[:, None] * a * s[None, :]
    return float(np.linalg.eigvalsh(lap)[1])


def window_lambda2_reference(
    desc: np.ndarray, window: int, mapping: SimilarityMapping = SimilarityMapping.HALF_COSINE,
    kernel_width: float = 0.1,
) -> np.ndarray:
    """λ2 per frame the way the thesis computed it: one window matrix and ``numpy.linalg.eig`` per frame.

    Returns (N,) float64, NaN for the warm-up frames t < n−1. Slow; for tests and the benchmark.
    """
    desc = check_descriptors(desc)
    out = np.full(len(desc), np.nan)
    for t in range(window - 1, len(desc)):
        a = window_affinity(desc[t - window + 1:t + 1], mapping, kernel_width)
        s = 1.0 / np.sqrt(a.sum(axis=1))
        lap = np.eye(window) - s[:, None] * a * s[None, :]
        out[t] = np.sort(np.linalg.eig(lap)[0].real)[1]
    return out


# ---------------------------------------------------------------------------------------------------------
# The vectorised batch path


@dataclasses.dataclass(frozen=True)
class Lambda2Stats:
    """How the batch λ2 was obtained: windows settled by Lanczos (with a Cholesky certificate where its own
    checks did not suffice), and those solved densely."""

    windows: int
    certified: int
    dense: int


def _affinity_rows(x: np.ndarray, n: int, mapping: SimilarityMapping, kernel_width: float) -> np.ndarray:
    """Affinity of every frame of ``x`` with its n−1 predecessors and successors inside ``x``.

    Returns R (F, 2n−1) float64 with R[f, n−1+k] = a(f, f+k) for |k| < n (0 at k = 0 and outside ``x``).
    The products run in float32 (a cosine of unit vectors loses about 3e-7 at D = 2688), small blocks of
    frames against their n−1 predecessors, so that little of each product falls outside the band.
    """
    f_count = len(x)
    width = 2 * n - 1
    x32 = np.asarray(x, dtype=np.float32)  # (F, D); a view when the descriptors are float32 already
    rows = np.zeros((f_count + n, width))  # n spare rows below keep the strided reads in bounds
    past = rows[:f_count, :n - 1]  # past[f, n−1−k] = a(f, f−k), k = 1 … n−1
    head = min(n - 1, f_count)  # frames with fewer than n−1 predecessors inside x
    for f in range(1, head):
        past[f, n - 1 - f:] = x32[:f] @ x32[f]
    block = _GRAM_BLOCK
    full = (f_count - head) // block
    # block i (first frame b = head + i·block): g[i, c, r] = x_{b−n+1+c}·x_{b+r}, one batched product over
    # overlapping views of the frames (no copy)
    d0, d1 = x32.strides
    dim = x32.shape[1]
    lhs = as_strided(x32[head - n + 1:], shape=(full, block + n - 1, dim), strides=(block * d0, d0, d1),
                     writeable=False)
    rhs = as_strided(x32[head:], shape=(full, dim, block), strides=(block * d0, d1, d0), writeable=False)
    g = np.matmul(lhs, rhs)
    # past[b+r, j] = a(b+r, b+r−(n−1−j)) = g[i, r + j, r]
    s0, s1, s2 = g.strides
    past[head:head + full * block] = as_strided(g, shape=(full, block, n - 1), strides=(s0, s1 + s2, s1),
                                                writeable=False).reshape(full * block, n - 1)
    b = head + full * block
    if b < f_count:
        last = x32[b - n + 1:] @ x32[b:].T  # (f_count − b + n − 1, f_count − b)
        past[b:] = as_strided(last, shape=(f_count - b, n - 1),
                              strides=(last.strides[0] + last.strides[1], last.strides[0]), writeable=False)
    if mapping is SimilarityMapping.CLIPPED_COSINE:
        # near its kink at 0 the float32 rounding decides between a tiny affinity and the floor, which sets λ2
        # of a window that spans two places: those few products are redone in float64
        f_idx, j_idx = np.nonzero(np.abs(past) < _KINK)
        keep = j_idx >= n - 1 - f_idx  # the partner exists
        f_idx, j_idx = f_idx[keep], j_idx[keep]
        if f_idx.size:
            partner = f_idx - (n - 1 - j_idx)
            past[f_idx, j_idx] = np.einsum("ij,ij->i", np.asarray(x[f_idx], np.float64),
                                           np.asarray(x[partner], np.float64))
    np.copyto(past, affinity(past, mapping, kernel_width))
    for f in range(head):
        past[f, :n - 1 - f] = 0.0  # no partner before the first frame
    item = rows.itemsize
    flat = rows.reshape(-1)
    # a(f, f+k) = past[f+k, n−1−k]: flat (f+k)(2n−1) + n−1−k = f(2n−1) + k(2n−2) + n−1
    future = as_strided(flat[n - 1 + (2 * n - 2):], shape=(f_count, n - 1),
                        strides=(width * item, (2 * n - 2) * item), writeable=False)
    rows[:f_count, n:] = future  # partners past the end read the zero spare rows
    return rows


def _windows(rows: np.ndarray, first: int, count: int, n: int) -> np.ndarray:
    """Affinity matrices (count, n, n) of the windows whose first frame is row ``first`` of ``rows`` (a view)."""
    width = 2 * n - 1
    item = rows.itemsize
    flat = rows.reshape(-1)
    # A[p, i, j] = rows[first + p + i, n−1 + j − i]
    start = (first * width) + n - 1
    return as_strided(flat[start:], shape=(count, n, n), strides=(width * item, (width - 1) * item, item),
                      writeable=False)


@functools.cache
def _start_vectors(n: int) -> np.ndarray:
    """Two Lanczos starts (2, n): a ramp (old frames against new ones, the typical Fiedler vector) plus even
    parts, and a fixed pseudo-random vector that no structure of the window can be orthogonal to by design.
    """
    i = np.arange(n, dtype=np.float64)
    r = (i - (n - 1) / 2.0) / n
    ramp = r + 0.3 * (r * r - np.mean(r * r)) + 0.05 * np.sin(2.3 * i + 0.7)
    return np.stack([ramp, np.random.default_rng(n).standard_normal(n)])


def _lanczos(a: np.ndarray, s: np.ndarray, v: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Lanczos on M = S A S restricted to v⊥ from both starts; returns alpha, beta (P, 2, steps).

    ``a`` (P, n, n) float32 are the window affinities (any strides) and ``s`` (P, n) float32 the diagonal of
    S = D^−½. M is applied as S (A (S q)): the overlapping windows of the band stay in the cache, where P
    formed matrices S A S would not. The three-term recurrence with v projected out at every step (M maps
    v to itself with eigenvalue 1, so rounding would otherwise let it grow). A window whose Krylov space
    becomes invariant (beta vanishes, at the latest after n−1 steps) keeps its exact leading block; its
    later entries are inert.
    """
    p_count, n, _ = a.shape
    starts = _start_vectors(n).astype(np.float32)
    q = np.broadcast_to(starts, (p_count, len(starts), n)).copy()  # (P, 2, n) float32
    v = v[:, None, :]  # (P, 1, n)
    s = s[:, None, :]
    q -= v * np.einsum("psi,psi->ps", v, q)[:, :, None]
    q /= np.sqrt(np.einsum("psi,psi->ps", q, q))[:, :, None]
    q_prev = np.zeros_like(q)
    alpha = np.empty((steps, p_count, len(starts)), dtype=np.float32)
    beta = np.empty_like(alpha)
    b = np.zeros((p_count, len(starts), 1), dtype=np.float32)
    w = np.empty_like(q)
    for j in range(steps):
        sq = q * s
        for k in range(len(starts)):  # one row vector times A each: NumPy's fastest small batched product
            np.matmul(sq[:, k:k + 1], a, out=w[:, k:k + 1])  # A is symmetric
        w *= s
        al = np.einsum("psi,psi->ps", w, q, out=alpha[j])[:, :, None]
        w -= al * q
        w -= b * q_prev
        w -= v * np.einsum("psi,psi->ps", v, w)[:, :, None]
        b = np.sqrt(np.einsum("psi,psi->ps", w, w, out=beta[j]), out=beta[j])[:, :, None]
        q_prev = q
        q = w / np.maximum(b, _BREAKDOWN)  # past a breakdown q is meaningless; its entries are replaced below
        w = np.empty_like(q)
    alpha = np.moveaxis(alpha, 0, -1).astype(np.float64)  # (P, 2, steps)
    beta = np.moveaxis(beta, 0, -1).astype(np.float64)
    broken = np.cumsum(beta <= _BREAKDOWN, axis=-1) > 0  # the residual vanished at or before this step
    beta[broken] = 0.0
    alpha[..., 1:][broken[..., :-1]] = _INERT
    return alpha, beta


def _top_tridiagonal(alpha: np.ndarray, beta: np.ndarray, iterations: int = 40) -> np.ndarray:
    """A lower bound, within 1e-8 once converged, of the largest eigenvalue of each tridiagonal.

    ``alpha`` (P, k) is the diagonal, ``beta[:, :k−1]`` the off-diagonal. Laguerre's method from a
    Gershgorin upper bound decreases monotonically onto the largest root of det(xI − T) (each window
    until its step vanishes); at the last iterate x, λmax ≥ x − min(k / Σ 1/(x − λi), √(k / Σ 1/(x − λi)²)),
    a bracket then halved by bisection on the signs of the pivots where it is wider than 1e-8, which
    unlike the bound does not mind ghost copies of the top root.
    """
    k = alpha.shape[1]
    diag = np.ascontiguousarray(alpha.T)  # (k, P)
    off = np.ascontiguousarray(np.abs(beta[:, :k - 1]).T)  # (k−1, P)
    radius = np.zeros_like(diag)
    radius[:-1] += off
    radius[1:] += off
    x = np.minimum(np.max(diag + radius, axis=0), 1.0)  # Ritz values of S A S lie in [−1, 1]
    x += 1e-6 * (1.0 + np.abs(x))  # above rounding of the float32 recurrence
    b2 = off * off
    with np.errstate(all="ignore"):  # a non-positive pivot ends that window's iteration; masked below
        active = np.arange(len(x))
        for _ in range(iterations):
            xa = x[active]
            g, h, positive = _pivot_sums(xa, diag[:, active], b2[:, active])
            step = k / (g + np.sqrt(np.maximum((k - 1) * (k * h - g * g), 0.0)))
            moving = positive & np.isfinite(step) & (step > 1e-10)
            x[active] = np.where(moving, xa - step, xa)
            active = active[moving]
            if not active.size:
                break
        g, h, positive = _pivot_sums(x, diag, b2)
        gap = np.where(positive & (g > 0) & (h > 0), np.minimum(k / g, np.sqrt(k / h)), 0.0)
    low, high = x - gap, x.copy()
    wide = np.flatnonzero(gap > 1e-8)
    if wide.size:
        lo, hi = low[wide], high[wide]
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            above = _above_spectrum(mid, diag[:, wide], b2[:, wide])
            hi = np.where(above, mid, hi)
            lo = np.where(above, lo, mid)
        low[wide] = lo
    return low


def _pivot_sums(x: np.ndarray, diag: np.ndarray, b2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pivots p_i of xI − T (all positive iff x > λmax), with G = Σ p_i'/p_i = Σ 1/(x − λi) and H = −G'."""
    p = x - diag[0]
    positive = p > 0
    inv = 1.0 / p
    d1 = np.ones_like(x)
    d2 = np.zeros_like(x)
    g = inv.copy()
    h = inv * inv
    for i in range(1, len(diag)):
        r = b2[i - 1] * inv
        t = r * inv
        d2 = t * (d2 - 2.0 * d1 * d1 * inv)
        d1 = 1.0 + t * d1
        p = (x - diag[i]) - r
        positive &= p > 0
        inv = 1.0 / p
        ratio = d1 * inv
        g += ratio
        h += ratio * ratio - d2 * inv
    return g, h, positive


def _above_spectrum(x: np.ndarray, diag: np.ndarray, b2: np.ndarray) -> np.ndarray:
    """Whether x exceeds every eigenvalue of each tridiagonal (all pivots of xI − T positive)."""
    p = x - diag[0]
    positive = p > 0
    with np.errstate(all="ignore"):  # once a pivot is non-positive the answer is known
        for i in range(1, len(diag)):
            p = (x - diag[i]) - b2[i - 1] / p
            positive &= p > 0
    return positive


def _ritz_residual(x: np.ndarray, alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Residual bound β_k |u_k| of the top Ritz value x (P,) of each tridiagonal (u its unit eigenvector).

    Some eigenvalue of M lies within this (plus rounding) of x, even once the float32 recurrence has lost
    orthogonality (Paige); it overestimates when T has a ghost copy of its top root, which only sends the
    window to the certificate. The eigenvector of T at its root x follows from the pivots p_i of xI − T:
    u_{i+1}/u_i = p_i/β_i, so with w_k = 1, w_i = w_{i+1} β_i/p_i and u_k² = 1/Σ w_i² (an overflow means
    u_k ≈ 0: a converged window, residual 0).
    """
    k = alpha.shape[1]
    diag = alpha.T  # (k, P)
    off = np.abs(beta[:, :k - 1]).T  # (k−1, P)
    with np.errstate(all="ignore"):
        pivots = [x - diag[0]]
        for i in range(1, k - 1):
            pivots.append((x - diag[i]) - off[i - 1] * off[i - 1] / pivots[-1])
        w = np.ones_like(x)
        total = np.ones_like(x)
        for i in range(k - 2, -1, -1):
            w = w * off[i] / pivots[i]
            total += w * w
        residual = np.abs(beta[:, -1]) / np.sqrt(total)
    return np.where(np.isnan(residual), np.inf, residual)


def _lambda2_windows(windows: np.ndarray, windows32: np.ndarray, degrees: np.ndarray) -> tuple[np.ndarray, int]:
    """λ2 of P windows (P, n, n) float64 (any strides); returns the values and how many needed the dense solver.

    ``windows32`` are the same windows in float32 and ``degrees`` (P, n) float64 their row sums.

    Per block a few float32 Lanczos steps from two starts run on S A S; the top Ritz values then come from
    all tridiagonals at once. A window whose runs have not converged to the same value goes to a float64
    Cholesky certificate that μ2 lies within ``_CERTIFY_EPS`` above the larger one, and failing that to the
    dense float64 eigensolver.
    """
    p_count, n, _ = windows.shape
    steps = min(_LANCZOS_STEPS, n - 1)
    alpha = np.empty((p_count, 2, steps))
    beta = np.empty((p_count, 2, steps))
    for b in range(0, p_count, _BLOCK):
        e = min(b + _BLOCK, p_count)
        d = degrees[b:e]
        s = (1.0 / np.sqrt(d)).astype(np.float32)
        v = np.sqrt(d / d.sum(axis=1, keepdims=True)).astype(np.float32)  # unit top eigenvector of S A S
        alpha[b:e], beta[b:e] = _lanczos(windows32[b:e], s, v, steps)
    mu2, accepted = _settle(alpha, beta, _RESIDUAL_BOUND, _AGREEMENT)
    lam2 = 1.0 - mu2
    accepted &= lam2 >= _DENSE_BELOW
    unsure = np.flatnonzero(~accepted)
    dense = 0
    for b in range(0, unsure.size, _CERTIFY_BLOCK):
        idx = unsure[b:b + _CERTIFY_BLOCK]
        a = np.asarray(windows[idx], dtype=np.float64)  # (U, n, n)
        bad = idx[~(_certify(a, degrees[idx], 1.0 - lam2[idx]) & (lam2[idx] >= _DENSE_BELOW))]
        if bad.size:
            lam2[bad] = [window_matrix_lambda2(np.asarray(windows[i], dtype=np.float64)) for i in bad]
            dense += bad.size
    return np.clip(lam2, 0.0, lambda2_max(n)), dense


def _settle(alpha: np.ndarray, beta: np.ndarray, residual_bound: float, agreement: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """μ2 estimate (P,) from the tridiagonals (P, 2, k) of both starts, and whether it is accepted.

    Accepted: one run's Ritz value is within ``residual_bound`` of an eigenvalue (converged) and the other
    agrees within ``agreement`` (the same, top, eigenvalue rather than a lower one a start was blind to).
    """
    p_count, starts, k = alpha.shape
    alpha, beta = alpha.reshape(p_count * starts, k), beta.reshape(p_count * starts, k)
    ritz = _top_tridiagonal(alpha, beta)  # (2P,) each ≤ μ2 up to rounding
    residual = _ritz_residual(ritz, alpha, beta).reshape(p_count, starts)
    ritz = ritz.reshape(p_count, starts)
    mu2 = ritz.max(axis=1)
    return mu2, (residual.min(axis=1) <= residual_bound) & (mu2 - ritz.min(axis=1) <= agreement)


def _certify(a: np.ndarray, d: np.ndarray, low: np.ndarray) -> np.ndarray:
    """Which windows satisfy μ2 < low + ε: (low + ε) D − A + 2 u uᵀ ≻ 0 with u = d / √Σd (float64).

    By congruence with D^½ this is (low + ε) I − S A S + 2 v vᵀ ≻ 0: every eigenvalue of S A S but the
    known top one (1, eigenvector v) lies below low + ε.
    """
    n = a.shape[1]
    u = d / np.sqrt(d.sum(axis=1, keepdims=True))
    c = np.multiply(u[:, :, None], 2.0 * u[:, None, :])  # (P, n, n) float64
    c -= a
    idx = np.arange(n)
    c[:, idx, idx] += (low + _CERTIFY_EPS)[:, None] * d
    return _positive_definite(c) & np.isfinite(low)


def _positive_definite(c: np.ndarray) -> np.ndarray:
    """Which of the symmetric matrices (P, n, n) a Cholesky factorisation accepts (halving on failure)."""
    try:
        np.linalg.cholesky(c)
        return np.ones(len(c), dtype=bool)
    except np.linalg.LinAlgError:
        if len(c) == 1:
            return np.zeros(1, dtype=bool)
        half = len(c) // 2
        return np.concatenate([_positive_definite(c[:half]), _positive_definite(c[half:])])


def _chunk_lambda2(x_chunk: np.ndarray, n: int, mapping: SimilarityMapping, kernel_width: float
                   ) -> tuple[np.ndarray, int]:
    """λ2 of every full window that ends inside the rows ``x_chunk[n−1:]`` (the first n−1 rows are history)."""
    rows = _affinity_rows(x_chunk, n, mapping, kernel_width)
    count = len(x_chunk) - n + 1
    return _lambda2_windows(_windows(rows, 0, count, n), _windows(rows.astype(np.float32), 0, count, n),
                            _degrees(rows, count, n))


def _degrees(rows: np.ndarray, count: int, n: int) -> np.ndarray:
    """Row sums (count, n) float64 of the windows of :func:`_windows` (first = 0), from prefix sums of the band.

    Row i of window p is rows[p + i, n−1−i : 2n−1−i], so its sum is C[p+i, 2n−1−i] − C[p+i, n−1−i] with C
    the prefix sums of each band row.
    """
    width = 2 * n - 1
    prefix = np.zeros((len(rows), width + 1))
    np.cumsum(rows, axis=1, out=prefix[:, 1:])
    item = prefix.itemsize
    flat = prefix.reshape(-1)
    stride = (width + 1) * item
    # C[p + i, c − i] sits at flat (p + i)(2n) + c − i = p(2n) + i(2n − 1) + c
    upper = as_strided(flat[2 * n - 1:], shape=(count, n), strides=(stride, stride - item), writeable=False)
    lower = as_strided(flat[n - 1:], shape=(count, n), strides=(stride, stride - item), writeable=False)
    degrees = upper - lower
    window, row = np.nonzero(degrees < _EXACT_DEGREE_BELOW)
    if window.size:
        first = n - 1 - row  # row i of window p is rows[p + i, n−1−i : 2n−1−i]
        degrees[window, row] = rows[(window + row)[:, None], first[:, None] + np.arange(n)].sum(axis=1)
    return degrees


@dataclasses.dataclass(frozen=True, eq=False)  # holds an array: identity, not value, comparison
class _ChunkTask:
    """λ2 of the windows ending at frames [start, end) of ``desc`` (the chunk reads n−1 frames of history)."""

    desc: np.ndarray
    window: int
    mapping: SimilarityMapping
    kernel_width: float

    def __call__(self, span: tuple[int, int]) -> tuple[np.ndarray, int]:
        start, end = span
        return _chunk_lambda2(self.desc[start - self.window + 1:end], self.window, self.mapping, self.kernel_width)


#: The task of a forked worker process, inherited from its parent (set by :func:`_adopt_task`).
_FORKED_TASK: _ChunkTask | None = None


def _adopt_task(task: _ChunkTask) -> None:
    global _FORKED_TASK
    _FORKED_TASK = task


def _forked_chunk(span: tuple[int, int]) -> tuple[np.ndarray, int]:
    if _FORKED_TASK is None:
        raise RuntimeError("λ2 worker used before its initialiser ran")
    return _FORKED_TASK(span)


def _can_fork() -> bool:
    """Whether the λ2 workers may be forked: on Linux (macOS's system libraries are not fork-safe, Windows
    has no fork)."""
    return sys.platform == "linux"


@contextlib.contextmanager
def _chunk_results(task: _ChunkTask, spans: list[tuple[int, int]], workers: int
                   ) -> Iterator[Iterator[tuple[np.ndarray, int]]]:
    """The chunks' results in order, computed on Linux by this process and ``workers`` − 1 forked ones, else
    by ``workers`` threads.

    NumPy holds the GIL between its many small kernels here, so threads share one core much of the time
    (two threads ran 1.15–1.3× one on a 2-core machine, two processes 2×). Forked workers read the
    descriptors their parent holds (copy-on-write, nothing is copied) and run NumPy only, so no lock another
    thread of the parent may hold is touched in them.
    """
    if workers == 1 or len(spans) == 1:
        yield map(task, spans)
    elif _can_fork():
        context = multiprocessing.get_context("fork")
        own = len(spans) // workers  # the calling process computes the first chunks itself
        with concurrent.futures.ProcessPoolExecutor(workers - 1, mp_context=context, initializer=_adopt_task,
                                                    initargs=(task,)) as pool:
            forked = [pool.submit(_forked_chunk, span) for span in spans[own:]]
            yield itertools.chain(map(task, spans[:own]), (future.result() for future in forked))
    else:
        with concurrent.futures.ThreadPoolExecutor(max_workers=workers) as pool:
            yield pool.map(task, spans)


def window_lambda2(
    desc: np.ndarray,
    window: int,
    mapping: SimilarityMapping = SimilarityMapping.HALF_COSINE,
    kernel_width: float = 0.1,
    *,
    chunk_frames: int = 8192,
    workers: int = 1,
    progress: ProgressFn = no_progress,
) -> tuple[np.ndarray, Lambda2Stats]:
    """λ2 of the window ending at every frame, vectorised; within ``LAMBDA2_TOLERANCE`` of the dense eigensolver.

    See the module docstring for how each window is settled (Lanczos from two starts, a Cholesky
    certificate, or the dense solver).

    Args:
        desc: (N, D) descriptors, L2-normalised (any float dtype; a memory map works: rows are read by chunk).
        window: frames n per window.
        mapping: how cosine similarities become affinities.
        kernel_width: width of the gaussian mapping.
        chunk_frames: frames per chunk; memory grows with this, not with N.
        workers: processes (forked, on Linux) or threads computing the chunks.
        progress: called with (frames done, N).

    Returns:
        (N,) float64 λ2, NaN for t < n−1, and how the windows were solved.
    """
    desc = check_descriptors(desc)
    n_frames = len(desc)
    out = np.full(n_frames, np.nan)
    if window < 3:
        raise ShapeError(f"window must be at least 3 frames, got {window}")
    if n_frames < window:
        progress(n_frames, n_frames)
        return out, Lambda2Stats(0, 0, 0)
    windows = n_frames - window + 1
    chunks = -(-windows // max(1, chunk_frames))
    if windows < _PARALLEL_FROM:
        workers = 1
    chunks = chunks if windows < _PARALLEL_FROM else max(chunks, 8)  # not cut by workers: same bytes for any count
    size = -(-windows // chunks)
    spans = [(start, min(start + size, n_frames)) for start in range(window - 1, n_frames, size)]
    task = _ChunkTask(desc, window, mapping, kernel_width)
    dense_total = 0
    done = window - 1
    # the products are small and many: BLAS threads would only contend with the workers (forked ones inherit the
    # limit) and spin on a busy machine
    with threadpool_limits(limits=1, user_api="blas"), _chunk_results(task, spans, workers) as results:
        for (start, _), (values, dense) in zip(spans, results, strict=True):
            out[start:start + len(values)] = values
            dense_total += dense
            done += len(values)
            progress(done, n_frames)
    return out, Lambda2Stats(windows, windows - dense_total, dense_total)


# ---------------------------------------------------------------------------------------------------------
# Valleys: the online detector and its batch equivalent, with a fixed or an adaptive depth

