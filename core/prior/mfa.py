"""Mixture of factor analyzers, the pose prior of Wei & Chai (2011).

``p(q) = sum_k pi_k N(q; mu_k, L_k L_k^T + Psi)`` with ``K`` components, ``d``
factors each and a diagonal ``Psi`` shared by all components (as in the paper) or
one per component. Fitted by EM (Ghahramani & Hinton 1997) as restated in
``DESIGN.md``.

How the EM stays O(N K D d) and memory-bounded:

* Woodbury: with ``C_k C_k^T = M_k = I + L_k^T Psi^-1 L_k`` (d x d) and
  ``B_k = Psi^-1 L_k C_k^-T`` (D x d), ``Sigma_k^-1 = Psi^-1 - B_k B_k^T`` and
  ``log det Sigma_k = 2 log det C_k + sum log Psi``. Nothing D x D is inverted.
* One matmul per chunk gives everything the E-step needs for all components at
  once: ``[x, 1] @ W`` with ``W`` stacking ``Psi^-1 mu_k`` (plus the constant) and
  ``B_k`` (minus ``B_k^T mu_k``) yields ``x . Psi^-1 mu_k`` and
  ``z_k = B_k^T (x - mu_k)``; then ``log N_k = const_k + x . Psi^-1 mu_k -
  x . Psi^-1 x / 2 + |z_k|^2 / 2`` and ``E[s | x, k] = C_k^-T z_k``.
* The M-step statistics are ``sum_i h_ik``, ``sum_i h_ik z_ik``,
  ``sum_i h_ik z_ik z_ik^T`` (d x d) and ``X^T [h, h z]`` (one matmul); the
  ``C_k`` factors are applied once per component afterwards, and
  ``sum_i h_ik E[s s^T | x_i] = N_k M_k^-1 + C_k^-T (sum h z z^T) C_k^-1``.
* Data is processed in chunks of ``chunk_size`` rows (memory is bounded by the
  chunk, not N: a few MB per thread), centred on the training mean for accuracy,
  in ``n_jobs`` threads each running single-threaded BLAS. On this project's
  2-core machine (shared with other work) ``posetrace bench train --sizes 200000``
  took 3.7 s per million poses per iteration with 2 threads against 7.9-12.1 s
  with ``--jobs 1`` (one thread, 2-thread BLAS); 1-2k-row chunks were 10-30%
  faster than 4-8k-row ones.
* Log responsibilities are floored at ``e^-64`` of the best component before
  ``exp``: without it the tails underflow to subnormal numbers, whose arithmetic
  made the E-step about 5x slower (24 against 4.3 s per million poses, one thread,
  E-step alone on ``core.evaluation.prior_bench.synthetic_poses``). The floor is far below
  rounding of the responsibilities' sum (>= 1).
"""

from __future__ import annotations

import math
import os
import sys
import time
import warnings
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.errors import PriorError
from core.prior.base import (
    LOG_2PI,
    ModelReader,
    PosePrior,
    check_n_samples,
    check_poses,
    mixture_lower_bound,
    register_kind,
)
from core.prior.base import random_state as _rng

try:  # scikit-learn depends on threadpoolctl, so it is normally present
    from threadpoolctl import threadpool_limits
except ImportError:  # pragma: no cover
    threadpool_limits = None

_INITS = ("paper", "kmeans++")
#: Rows sampled for k-means++ seeding (the seeding is O(n K) per trial).
_KMEANS_SAMPLE = 20_000
#: Lloyd iterations after the k-means++ seeding.
_KMEANS_ITER = 10
#: Each component may be re-seeded this many times; then it is left as it is.
_MAX_RESEEDS = 5
#: Floor of log responsibilities relative to the best component in the E-step.
_LOG_H_FLOOR = -64.0
#: Components below this responsibility share of the heaviest one are left out of H.
_HESS_GAMMA_CUTOFF = 1e-14


@dataclass
class _Params:
    """Model parameters in the coordinates the EM works in (centred on the data mean)."""

    weights: np.ndarray  # (K,)
    means: np.ndarray  # (K, D)
    loadings: np.ndarray  # (K, D, d)
    psi: np.ndarray  # (D,) shared or (K, D)


class _Terms:
    """Everything the E-step and the energy need, precomputed from parameters."""

    def __init__(self, p: _Params):
        K, D, d = p.loadings.shape
        self.K, self.D, self.d = K, D, d
        self.shared = p.psi.ndim == 1
        inv_psi = 1.0 / p.psi
        self.inv_psi = inv_psi
        ip = inv_psi[:, None] if self.shared else inv_psi[:, :, None]
        LP = p.loadings * ip  # Psi^-1 L, (K, D, d)
        M = np.einsum("kda,kdb->kab", p.loadings, LP)
        M[:, np.arange(d), np.arange(d)] += 1.0
        C = np.linalg.cholesky(M)
        Ci = np.linalg.inv(C)
        self.Ci = Ci
        self.Minv = np.einsum("kba,kbc->kac", Ci, Ci)  # C^-T C^-1
        B = np.einsum("kda,kba->kdb", LP, Ci)  # Psi^-1 L C^-T, (K, D, d)
        Bmu = np.einsum("kdb,kd->kb", B, p.means)
        mu_psi = p.means * inv_psi
        c0 = np.einsum("kd,kd->k", p.means, mu_psi)
        logdet_psi = np.log(p.psi).sum(axis=-1)
        self.logdet = 2.0 * np.log(np.diagonal(C, axis1=1, axis2=2)).sum(axis=1) + logdet_psi
        with np.errstate(divide="ignore"):
            logw = np.log(p.weights)
        self.logw = logw
        logc = logw - 0.5 * (D * LOG_2PI + self.logdet)
        WT = np.empty((K + K * d, D + 1))
        WT[:K, :D] = mu_psi
        WT[:K, D] = logc - 0.5 * c0
        WT[K:, :D] = B.transpose(0, 2, 1).reshape(K * d, D)
        WT[K:, D] = -Bmu.reshape(K * d)
        self.WT = WT
        self.WTq = np.ascontiguousarray(WT[:, :D])
        self.wt0 = np.ascontiguousarray(WT[:, D])
        self.mu_psi = mu_psi
        self.Bk3 = self.WTq[K:].reshape(K, d, D)  # [k, a] is column a of B_k


@dataclass
class _Stats:
    """Sufficient statistics of one E-step pass (summed over chunks)."""

    loglik: float
    Nk: np.ndarray  # (K,)
    sz: np.ndarray  # (K, d)          sum h z
    szz: np.ndarray  # (K, d, d)      sum h z z^T
    ax: np.ndarray  # (K + K d, D)    [h, h z]^T X (with a column of sums while summing)
    x2: np.ndarray  # (D,) sum x^2, or (K, D) sum h x^2
    worst_ll: np.ndarray  # lowest per-row log-likelihoods seen (for re-seeding)
    worst_idx: np.ndarray  # their row numbers

    def __iadd__(self, o: _Stats) -> _Stats:
        self.loglik += o.loglik
        self.Nk += o.Nk
        self.sz += o.sz
        self.szz += o.szz
        self.ax += o.ax
        self.x2 += o.x2
        self.keep_worst(o.worst_ll, o.worst_idx, max(len(self.worst_ll), len(o.worst_ll)))
        return self

    def keep_worst(self, ll: np.ndarray, idx: np.ndarray, m: int) -> None:
        ll = np.concatenate([self.worst_ll, ll])
        idx = np.concatenate([self.worst_idx, idx])
        keep = np.argsort(ll, kind="stable")[:m]
        self.worst_ll, self.worst_idx = ll[keep], idx[keep]


def _e_step_rows(
    Q: np.ndarray,
    start: int,
    stop: int,
    center: np.ndarray,
    T: _Terms,
    chunk: int,
    out: np.ndarray | None,
    n_worst: int,
) -> _Stats | None:
    """E-step over rows ``start:stop`` of ``Q``; with ``out`` only the log-likelihoods.

    Buffers are allocated once per call and reused for every chunk (fresh large
    arrays cost page faults that were measured to dominate on this machine).
    """
    K, D, d = T.K, T.D, T.d
    n0 = min(chunk, stop - start)
    X1 = np.empty((n0, D + 1))
    X1[:, D] = 1.0
    PT = np.empty((K + K * d, n0))
    zz = np.empty((K, n0))
    want = out is None
    if want:
        HT = np.empty((K + K * d, n0))
        stats = _Stats(
            0.0,
            np.zeros(K),
            np.zeros((K, d)),
            np.zeros((K, d, d)),
            np.zeros((K + K * d, D + 1)),
            np.zeros(D) if T.shared else np.zeros((K, D)),
            np.empty(0),
            np.empty(0, dtype=np.int64),
        )
    for lo in range(start, stop, chunk):
        hi = min(lo + chunk, stop)
        n = hi - lo
        X = X1[:n, :D]
        np.subtract(Q[lo:hi], center, out=X)
        x1 = X1[:n]
        P = PT[:, :n]
        np.matmul(T.WT, x1.T, out=P)
        XX = X * X
        Z = P[K:].reshape(K, d, n)
        zzn = zz[:, :n]
        np.einsum("kan,kan->kn", Z, Z, out=zzn)
        logp = P[:K]
        zzn *= 0.5
        logp += zzn
        if T.shared:
            half_xx = 0.5 * (XX @ T.inv_psi)
        else:
            logp -= 0.5 * (T.inv_psi @ XX.T)
            half_xx = 0.0
        mx = logp.max(axis=0)
        logp -= mx
        # Clamp so exp never yields subnormals (arithmetic on them was measured ~10x
        # slower); a component's share below e^-64 of the best one is below rounding.
        np.maximum(logp, _LOG_H_FLOOR, out=logp)
        h = np.exp(logp, out=logp)
        s = h.sum(axis=0)
        ll = np.log(s) + mx - half_xx
        if not want:
            out[lo:hi] = ll
            continue
        h *= 1.0 / s
        H = HT[:, :n]
        H[:K] = h
        hz = H[K:].reshape(K, d, n)
        np.multiply(h[:, None, :], Z, out=hz)
        stats.loglik += float(ll.sum())
        stats.szz += np.matmul(hz, Z.transpose(0, 2, 1))
        stats.ax += H @ x1  # the column of ones gives sum h and sum h z
        if T.shared:
            stats.x2 += XX.sum(axis=0)
        else:
            stats.x2 += h @ XX
        if n_worst:
            m = min(n_worst, n)
            sel = np.argpartition(ll, m - 1)[:m] if m < n else np.arange(n)
            stats.keep_worst(ll[sel], (sel + lo).astype(np.int64), n_worst)
    if not want:
        return None
    D1 = stats.ax.shape[1] - 1
    stats.Nk = stats.ax[:K, D1].copy()
    stats.sz = stats.ax[K:, D1].reshape(K, d).copy()
    stats.ax = stats.ax[:, :D1]
    return stats


@register_kind
class MFA(PosePrior):
    """Mixture of factor analyzers pose prior (Wei & Chai 2011), fitted by EM.

    Parameters
    ----------
    n_components, n_factors
        ``K`` and ``d`` (paper: 70 and 5).
    max_iter, tol
        EM stops after ``max_iter`` iterations or when the mean per-pose training
        log-likelihood changes by less than ``tol`` between iterations (and no
        component was re-seeded in the last one).
    init
        ``"kmeans++"`` (default): k-means (k-means++ seeds, 10 Lloyd steps) on a
        20,000-pose subsample, a PPCA per cluster for ``L_k``, the pooled residual
        variance for ``Psi``, cluster sizes for the weights. ``"paper"``:
        ``mu_k = mean + chol(Cov) s_k``, ``s_k ~ N(0, I)``, ``L_k`` small random,
        ``Psi = diag(Cov)``, equal weights. Measured on real CMU poses (core.data.dataset
        at 30 fps, D = 42; trained on 123,864 poses, scored on the 12,024 poses of the
        held-out subjects 02 13 17 86 131; K = 70, d = 5, 100 EM iterations, seeds
        0-2): held-out log-likelihood per pose 21.66 (21.48 / 21.67 / 21.83) for
        k-means++ against 21.46 (21.43 / 21.26 / 21.70) for the paper's, training
        49.54 against 48.73, and k-means++ needs fewer iterations to get there (it
        starts at 36.9 instead of 13.2). Measured with ``posetrace bench
        mfa-options --what init --poses <database>``.
    shared_psi
        One diagonal ``Psi`` for all components (the paper, the default) or one per
        component. Per-component measured much better on the same data and protocol
        as ``init`` (k-means++, seeds 0-2): held-out log-likelihood per pose 31.46
        (30.91 / 32.34 / 31.14) against 21.66, training 57.69 against 49.54
        (``posetrace bench mfa-options --what psi``).
    psi_floor
        Lower bound on every entry of ``Psi`` (a variance, in squared coordinate
        units: radians^2 for poses; 1e-4 is a standard deviation of 0.57 degrees).
        Keeps coordinates that barely vary in the data (the CMU clavicles are
        constant: 4 of the 42 coordinates) from making the density arbitrarily
        sharp. Held-out log-likelihood per pose (seed 0, same protocol as ``init``,
        ``--what floor``): 28.21 at 1e-5, 21.48 at 1e-4, 12.06 at 1e-3, 10.47 at 1e-2;
        but each constant coordinate alone adds ``0.5 log(1 / (2 pi floor))`` to it
        (4.6 of the 6.7 nats between 1e-5 and 1e-4), so this measure favours tiny
        floors for a reason the solver does not care about; 1e-4 is kept.
    chunk_size
        Rows per E-step chunk; memory is O(chunk_size K d) per thread, not O(N)
        (2048 rows: about 14 MB per thread for K = 70, d = 5).
    n_jobs
        Threads for the E-step (``None``: all CPUs). With more than one, BLAS is
        limited to one thread per worker for the duration of ``fit``.
    random_state
        Seed for initialisation and re-seeding.
    verbose
        Print one line per iteration to stderr.
    callback
        ``callback(iteration, loglik, seconds)`` after every iteration (1-based
        iteration, mean per-pose training log-likelihood from that iteration's
        E-step, wall seconds of the iteration). Returning ``False`` stops training
        (``interrupted_`` is then True).

    Fitted attributes
    -----------------
    ``weights_`` (K,), ``means_`` (K, D), ``loadings_`` (K, D, d), ``psi_`` (D,) or
    (K, D), ``n_features_in_``, ``n_iter_``, ``converged_``, ``interrupted_``,
    ``log_likelihood_history_`` (mean per-pose training log-likelihood of the
    parameters at the start of each iteration, i.e. entry ``i`` belongs to the
    parameters after ``i`` M-steps), ``lower_bound_`` (its last entry),
    ``reseed_history_`` (components re-seeded in each iteration's M-step; the
    log-likelihood may drop after a re-seed, never otherwise), and
    ``energy_lower_bound_``.

    Hot path (K = 70, d = 5, D = 42, 20 held-out CMU poses, timeit, 2-core machine
    under load): ``energy`` 13 us, ``energy_grad`` 22 us, ``energy_grad_hess`` 38 us
    (medians; about 15 components are active in ``H`` per pose).

    Interrupting ``fit`` with Ctrl-C (``KeyboardInterrupt``) keeps the parameters
    of the last completed iteration, sets ``interrupted_ = True`` and re-raises, so
    a caller can catch it and ``save`` what was learnt.
    """

    kind = "mfa"
    _info_keys = (
        "n_iter_",
        "converged_",
        "interrupted_",
        "log_likelihood_history_",
        "lower_bound_",
        "reseed_history_",
    )

    def __init__(
        self,
        n_components: int = 70,
        n_factors: int = 5,
        *,
        max_iter: int = 100,
        tol: float = 1e-3,
        init: str = "kmeans++",
        shared_psi: bool = True,
        psi_floor: float = 1e-4,
        chunk_size: int = 2048,
        n_jobs: int | None = None,
        random_state: Any = None,
        verbose: bool = False,
        callback: Callable[[int, float, float], Any] | None = None,
    ):
        self.n_components = n_components
        self.n_factors = n_factors
        self.max_iter = max_iter
        self.tol = tol
        self.init = init
        self.shared_psi = shared_psi
        self.psi_floor = psi_floor
        self.chunk_size = chunk_size
        self.n_jobs = n_jobs
        self.random_state = random_state
        self.verbose = verbose
        self.callback = callback

    # ----------------------------------------------------------------- checks
    def _check_params(self, D: int) -> None:
        def integer(name: str, lo: int, hi: int | None = None) -> int:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
                raise PriorError(f"MFA: {name} must be an integer >= {lo}, got {v!r}")
            if hi is not None and v > hi:
                raise PriorError(f"MFA: {name} must be at most {hi} for {D} coordinates, got {v}")
            return int(v)

        integer("n_components", 1)
        integer("n_factors", 1, D - 1)
        integer("max_iter", 1)
        integer("chunk_size", 1)
        if self.n_jobs is not None:
            integer("n_jobs", 1)
        if self.init not in _INITS:
            raise PriorError(f"MFA: init must be one of {', '.join(_INITS)}, got {self.init!r}")
        for name in ("tol", "psi_floor"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise PriorError(f"MFA: {name} must be a finite number >= 0, got {v!r}")
        if not self.psi_floor > 0:
            raise PriorError(f"MFA: psi_floor must be > 0, got {self.psi_floor!r}")

    # -------------------------------------------------------------------- fit
    def fit(self, Q: Any) -> MFA:
        """Fit by EM. ``Q``: (N, D) poses; float32 is used as is, converted per chunk."""
        Q = check_poses(Q, what="training poses")
        N, D = Q.shape
        self._check_params(D)
        K = int(self.n_components)
        if N < K:
            raise PriorError(f"training poses: {K} components need at least {K} poses, got {N}")
        rng = _rng(self.random_state)
        n_jobs = self._n_jobs(N)
        center = Q.mean(axis=0, dtype=np.float64)
        self.interrupted_ = False
        self.converged_ = False
        self.n_iter_ = 0
        self.log_likelihood_history_: list[float] = []
        self.reseed_history_: list[int] = []
        limit = (
            threadpool_limits(limits=1, user_api="blas")
            if n_jobs > 1 and threadpool_limits is not None
            else _nullcontext()
        )
        # (params, iteration, log-likelihood, re-seeded) of the last completed iteration,
        # replaced by one assignment so that Ctrl-C anywhere leaves a consistent model
        state: tuple | None = None
        reseeds = np.zeros(K, dtype=np.int64)
        try:
            with limit:
                state = (self._initialise(Q, center, rng, n_jobs), 0, None, 0)
                self._commit_iteration(state, center)
                prev = -np.inf
                for it in range(1, int(self.max_iter) + 1):
                    t0 = time.perf_counter()
                    done = state[0]
                    T = _Terms(done)
                    stats = self._e_step(Q, center, T, n_jobs, n_worst=K)
                    ll = stats.loglik / N
                    new, n_reseeded = self._m_step(stats, done, T, N, Q, center, rng, reseeds)
                    state = (new, it, ll, n_reseeded)
                    self._commit_iteration(state, center)
                    seconds = time.perf_counter() - t0
                    if self.verbose:
                        print(
                            f"MFA iteration {it}: mean log-likelihood {ll:.6f} "
                            f"({seconds:.2f} s, {n_reseeded} re-seeded)",
                            file=sys.stderr,
                        )
                    if self.callback is not None and self.callback(it, ll, seconds) is False:
                        self.interrupted_ = True
                        break
                    last_reseed = len(self.reseed_history_) > 1 and self.reseed_history_[-2]
                    if abs(ll - prev) < self.tol and not last_reseed and not n_reseeded:
                        self.converged_ = True
                        break
                    prev = ll
        except KeyboardInterrupt:
            self.interrupted_ = True
            if state is not None:
                self._commit_iteration(state, center)
            raise
        return self

    def _commit_iteration(self, state: tuple, center: np.ndarray) -> None:
        """Make the fitted attributes those of ``state`` (idempotent, so it can be
        repeated after an interrupt that cut it short)."""
        params, it, ll, n_reseeded = state
        self._set_params(params, center)
        del self.log_likelihood_history_[max(it - 1, 0) :]
        del self.reseed_history_[max(it - 1, 0) :]
        if it > 0:
            self.log_likelihood_history_.append(ll)
            self.reseed_history_.append(n_reseeded)
            self.lower_bound_ = ll
        self.n_iter_ = it

    def _n_jobs(self, N: int) -> int:
        n = self.n_jobs if self.n_jobs is not None else (os.cpu_count() or 1)
        return max(1, min(int(n), -(-N // int(self.chunk_size))))

    def _e_step(
        self, Q: np.ndarray, center: np.ndarray, T: _Terms, n_jobs: int, n_worst: int = 0
    ) -> _Stats:
        N = Q.shape[0]
        chunk = int(self.chunk_size)
        if n_jobs == 1:
            return _e_step_rows(Q, 0, N, center, T, chunk, None, n_worst)
        bounds = _split(N, n_jobs, chunk)
        with ThreadPoolExecutor(n_jobs) as pool:
            parts = list(
                pool.map(
                    lambda b: _e_step_rows(Q, b[0], b[1], center, T, chunk, None, n_worst), bounds
                )
            )
        total = parts[0]
        for part in parts[1:]:
            total += part
        return total

    def _m_step(
        self,
        S: _Stats,
        old: _Params,
        T: _Terms,
        N: int,
        Q: np.ndarray,
        center: np.ndarray,
        rng: np.random.Generator,
        reseeds: np.ndarray,
    ) -> tuple[_Params, int]:
        """Closed-form M-step (DESIGN.md) from the statistics, then re-seed starved
        components. Returns new parameters (``old`` is not modified)."""
        K, D, d = T.K, T.D, T.d
        Nk = S.Nk
        min_count = max(2.0 * (d + 1), 1e-4 * N)
        ok = Nk > 1e-100 * N  # M-step is well defined (statistics are not all zero)
        CiT = T.Ci.transpose(0, 2, 1)
        ax_h = S.ax[:K]  # (K, D): sum h x
        ax_z = S.ax[K:].reshape(K, d, D)  # sum h z x^T
        sEx = CiT @ ax_z  # sum h E[s] x^T, (K, d, D)
        sEs = np.einsum("kab,kb->ka", CiT, S.sz)
        sEss = CiT @ S.szz @ T.Ci + Nk[:, None, None] * T.Minv
        St = np.empty((K, d + 1, d + 1))
        St[:, :d, :d] = sEss
        St[:, :d, d] = sEs
        St[:, d, :d] = sEs
        St[:, d, d] = Nk
        At = np.concatenate([sEx, ax_h[:, None, :]], axis=1)  # (K, d+1, D)
        Lt = np.empty_like(At)
        Lt[~ok] = np.concatenate([old.loadings, old.means[:, :, None]], axis=2).transpose(0, 2, 1)[
            ~ok
        ]
        if ok.any():
            Lt[ok] = np.linalg.solve(St[ok], At[ok])
        rowdot = np.einsum("kad,kad->kd", Lt, At)  # diag(Ltilde_k sum_i h E[s~] x^T)
        floor = float(self.psi_floor)
        if T.shared:
            psi = (S.x2 - rowdot.sum(axis=0)) / N
            psi = np.maximum(psi, floor)
        else:
            psi = old.psi.copy()
            psi[ok] = np.maximum((S.x2[ok] - rowdot[ok]) / Nk[ok, None], floor)
        loadings = np.ascontiguousarray(Lt[:, :d, :].transpose(0, 2, 1))
        means = np.ascontiguousarray(Lt[:, d, :])
        weights = np.maximum(Nk, 1e-300 * N) / N
        new = _Params(weights / weights.sum(), means, loadings, psi)
        starved = np.flatnonzero((Nk < min_count) & (reseeds < _MAX_RESEEDS))
        if starved.size:
            self._reseed(new, starved, S, Q, center, rng)
            reseeds[starved] += 1
        return new, int(starved.size)

    def _reseed(
        self,
        p: _Params,
        ks: np.ndarray,
        S: _Stats,
        Q: np.ndarray,
        center: np.ndarray,
        rng: np.random.Generator,
    ) -> None:
        """Move starved components onto the worst-explained training poses, with
        the median weight, the shared (or median) Psi and small random loadings."""
        K, D, d = p.loadings.shape
        order = S.worst_idx[np.argsort(S.worst_ll, kind="stable")]
        picks = order[: ks.size] if order.size >= ks.size else rng.integers(0, Q.shape[0], ks.size)
        scale = np.sqrt(np.median(p.psi, axis=0) if p.psi.ndim == 2 else p.psi)
        healthy = np.setdiff1d(np.arange(K), ks)
        w = float(np.median(p.weights[healthy])) if healthy.size else 1.0 / K
        for k, i in zip(ks, picks, strict=True):
            p.means[k] = np.asarray(Q[i], dtype=np.float64) - center
            p.loadings[k] = 0.1 * scale[:, None] * rng.standard_normal((D, d))
            if p.psi.ndim == 2:
                p.psi[k] = np.median(p.psi[healthy], axis=0) if healthy.size else p.psi[k]
            p.weights[k] = w
        p.weights /= p.weights.sum()

    # ---------------------------------------------------------- initialisation
    def _initialise(
        self, Q: np.ndarray, center: np.ndarray, rng: np.random.Generator, n_jobs: int
    ) -> _Params:
        K, d = int(self.n_components), int(self.n_factors)
        N, D = Q.shape
        floor = float(self.psi_floor)
        if self.init == "paper":
            cov = _covariance(Q, center, int(self.chunk_size))
            var = np.maximum(np.diag(cov), floor)
            chol = np.linalg.cholesky(cov + floor * np.eye(D))
            means = rng.standard_normal((K, D)) @ chol.T
            loadings = 0.1 * np.sqrt(var)[None, :, None] * rng.standard_normal((K, D, d))
            psi = var.copy() if self.shared_psi else np.tile(var, (K, 1))
            return _Params(np.full(K, 1.0 / K), means, loadings, psi)
        return _kmeanspp_init(Q, center, K, d, floor, bool(self.shared_psi), rng)

    def _set_params(self, p: _Params, center: np.ndarray) -> None:
        self.weights_ = p.weights.copy()
        self.means_ = p.means + center
        self.loadings_ = p.loadings.copy()
        self.psi_ = p.psi.copy()
        self.n_features_in_ = p.means.shape[1]
        self._precompute()

    def _precompute(self) -> None:
        p = _Params(self.weights_, self.means_, self.loadings_, self.psi_)
        self._terms = _Terms(p)
        self.energy_lower_bound_ = mixture_lower_bound(
            self._terms.logw, self._terms.logdet, self.n_features_in_
        )

    # ------------------------------------------------------------- evaluation
    def score_samples(self, Q: Any) -> np.ndarray:
        """Log density of each pose (chunked; nothing larger than a chunk is formed)."""
        D = self._fitted_dim()
        Q = check_poses(Q, D)
        out = np.empty(Q.shape[0])
        _e_step_rows(Q, 0, Q.shape[0], np.zeros(D), self._terms, int(self.chunk_size), out, 0)
        return out

    def predict_proba(self, Q: Any) -> np.ndarray:
        """Responsibilities ``gamma_k(q)`` (N, K): which component explains each pose."""
        D = self._fitted_dim()
        Q = check_poses(Q, D)
        out = np.empty((Q.shape[0], self._terms.K))
        step = int(self.chunk_size)
        for lo in range(0, Q.shape[0], step):
            logp = self._log_joint(np.asarray(Q[lo : lo + step], dtype=np.float64))
            logp -= logp.max(axis=1, keepdims=True)
            g = np.exp(logp)
            out[lo : lo + step] = g / g.sum(axis=1, keepdims=True)
        return out

    def _log_joint(self, Q: np.ndarray) -> np.ndarray:
        """``log pi_k + log N_k(q)`` for every row and component, (N, K)."""
        T = self._terms
        K, d = T.K, T.d
        P = Q @ T.WTq.T + T.wt0
        z = P[:, K:].reshape(-1, K, d)
        logp = P[:, :K] + 0.5 * np.einsum("nka,nka->nk", z, z)
        if T.shared:
            logp -= 0.5 * ((Q * Q) @ T.inv_psi)[:, None]
        else:
            logp -= 0.5 * ((Q * Q) @ T.inv_psi.T)
        return logp

    def sample(self, n: int, random_state: Any = None) -> np.ndarray:
        """Draw ``n`` poses: a component by weight, then ``mu_k + L_k s + e``."""
        n = check_n_samples(n)
        D = self._fitted_dim()
        rng = _rng(random_state)
        K, _, d = self.loadings_.shape
        counts = rng.multinomial(n, self.weights_)
        out = np.empty((n, D))
        row = 0
        for k in np.flatnonzero(counts):
            c = int(counts[k])
            psi = self.psi_ if self.psi_.ndim == 1 else self.psi_[k]
            s = rng.standard_normal((c, d))
            e = rng.standard_normal((c, D)) * np.sqrt(psi)
            out[row : row + c] = self.means_[k] + s @ self.loadings_[k].T + e
            row += c
        return out[rng.permutation(n)]

    # --------------------------------------------------------------- hot path
    def _energy(self, q: np.ndarray, order: int) -> tuple:
        """E, gradient and ``H = sum_k gamma_k(q) Sigma_k^-1``.

        ``H`` is the Gauss-Newton-style part of the Hessian: it omits the
        between-component term ``-Cov_gamma(Sigma_k^-1 (q - mu_k))`` (negative
        semidefinite), so ``H`` is positive definite and never smaller than the true
        Hessian. Components with ``gamma_k < 1e-14`` are left out of ``H``.
        """
        T = self._terms
        K, d = T.K, T.d
        p = T.WTq @ q  # [x . Psi^-1 mu_k + c_k ; z_k + B_k^T mu_k] for all k
        p += T.wt0
        z = p[K:].reshape(K, d)
        logp = p[:K] + 0.5 * np.einsum("ka,ka->k", z, z)
        if T.shared:
            logp -= 0.5 * float(q @ (T.inv_psi * q))
        else:
            logp -= 0.5 * (T.inv_psi @ (q * q))
        m = logp.max()
        g = np.exp(logp - m)
        s = g.sum()
        E = -(m + math.log(s))
        if order == 0:
            return (E,)
        g /= s
        # grad = sum_k g_k (Psi_k^-1 (q - mu_k) - B_k z_k); the stacked rows of WTq are
        # Psi^-1 mu_k and B_k^T, so both sums are one product with WTq^T.
        v = np.empty(K + K * d)
        v[:K] = g
        np.multiply(z, g[:, None], out=v[K:].reshape(K, d))
        prec_diag = T.inv_psi if T.shared else g @ T.inv_psi
        grad = prec_diag * q
        grad -= v @ T.WTq
        if order == 1:
            return E, grad
        active = np.flatnonzero(g > _HESS_GAMMA_CUTOFF)
        # sum_k g_k B_k B_k^T = A^T A with A the stacked sqrt(g_k) B_k^T; numpy computes
        # A^T A with a symmetric rank-k update, so H is exactly symmetric.
        A = T.Bk3[active] * np.sqrt(g[active])[:, None, None]
        A = A.reshape(-1, T.D)
        H = A.T @ A
        np.negative(H, out=H)
        H.flat[:: T.D + 1] += prec_diag
        return E, grad, H

    # ------------------------------------------------------------------ files
    def _to_arrays(self) -> dict[str, np.ndarray]:
        return {
            "weights": self.weights_,
            "means": self.means_,
            "loadings": self.loadings_,
            "psi": self.psi_,
        }

    def _set_from_arrays(self, r: ModelReader) -> None:
        L = r.get("loadings", (None, None, None))
        K, D, d = L.shape
        if K < 1 or D < 2 or not 1 <= d < D:
            raise r.fail("loadings", f"has shape {L.shape}: need K >= 1 and 1 <= d < D")
        self.weights_ = r.weights("weights", K)
        self.means_ = r.get("means", (K, D))
        psi = r.get("psi", (D,) if r.raw("psi").ndim == 1 else (K, D), positive=True)
        self.psi_ = psi
        self.shared_psi = psi.ndim == 1
        self.loadings_ = L
        self.n_components, self.n_factors = K, d
        self.n_features_in_ = D
        self._precompute()
        if not np.isfinite(self.energy_lower_bound_):
            raise r.fail("psi", "gives a non-finite density")


class _nullcontext:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> None:
        return None


def _split(N: int, parts: int, chunk: int) -> list[tuple[int, int]]:
    """Split ``range(N)`` into ``parts`` contiguous blocks of whole chunks."""
    n_chunks = -(-N // chunk)
    per = -(-n_chunks // parts)
    bounds = []
    for p in range(parts):
        lo, hi = p * per * chunk, min(N, (p + 1) * per * chunk)
        if lo < hi:
            bounds.append((lo, hi))
    return bounds


def _covariance(Q: np.ndarray, center: np.ndarray, chunk: int) -> np.ndarray:
    D = Q.shape[1]
    S = np.zeros((D, D))
    for lo in range(0, Q.shape[0], chunk):
        X = np.asarray(Q[lo : lo + chunk], dtype=np.float64) - center
        S += X.T @ X
    return S / Q.shape[0]


def _kmeanspp_init(
    Q: np.ndarray,
    center: np.ndarray,
    K: int,
    d: int,
    floor: float,
    shared: bool,
    rng: np.random.Generator,
) -> _Params:
    """k-means (k-means++ seeds, a few Lloyd steps) on a subsample, then a PPCA per
    cluster for the loadings and the pooled residual variance for ``Psi``."""
    from sklearn.cluster import KMeans

    N, D = Q.shape
    take = rng.choice(N, size=min(N, max(_KMEANS_SAMPLE, 20 * K)), replace=False)
    take.sort()
    X = np.asarray(Q[take], dtype=np.float64) - center
    km = KMeans(
        K,
        init="k-means++",
        n_init=1,
        max_iter=_KMEANS_ITER,
        tol=0.0,
        random_state=int(rng.integers(0, 2**31 - 1)),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ConvergenceWarning: a few steps are enough
        label = km.fit_predict(X)
    seeds = km.cluster_centers_
    glob_var = np.maximum(X.var(axis=0), floor)
    weights = np.empty(K)
    means = np.empty((K, D))
    loadings = np.empty((K, D, d))
    resid = np.empty((K, D))
    for k in range(K):
        Xk = X[label == k]
        n = len(Xk)
        weights[k] = max(n, 1)
        if n <= d + 1:
            means[k] = seeds[k]
            loadings[k] = 0.1 * np.sqrt(glob_var)[:, None] * rng.standard_normal((D, d))
            resid[k] = glob_var
            continue
        means[k] = Xk.mean(axis=0)
        C = np.cov(Xk, rowvar=False, bias=True)
        lam, U = np.linalg.eigh(C)
        lam, U = lam[::-1], U[:, ::-1]
        sigma2 = max(float(lam[d:].mean()), floor)
        loadings[k] = U[:, :d] * np.sqrt(np.maximum(lam[:d] - sigma2, 0.0))
        resid[k] = np.maximum(np.diag(C) - (loadings[k] ** 2).sum(axis=1), floor)
    weights /= weights.sum()
    psi = np.maximum(weights @ resid, floor) if shared else np.maximum(resid, floor)
    return _Params(weights, means, loadings, psi)
