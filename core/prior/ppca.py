"""Probabilistic PCA (Tipping & Bishop 1999): a Gaussian ``N(mu, W W^T + sigma^2 I)``.

Closed form from the eigen-decomposition of the sample covariance: ``mu`` the
mean, ``sigma^2`` the mean of the discarded eigenvalues, ``W = U_m (Lambda_m -
sigma^2 I)^(1/2)``. The covariance is then ``U_m Lambda_m U_m^T + sigma^2 (I - U_m
U_m^T)``, so its precision and log-determinant need no D x D inverse.

This is the paper's PPCA baseline: ``subspace_`` lets the solver optimise the
``m`` principal coefficients with this Gaussian as the prior (inside the subspace
the energy is ``sum_j c_j^2 / (2 lambda_j)`` plus a constant), or the full pose.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from core.errors import PriorError
from core.prior.base import (
    LOG_2PI,
    ModelReader,
    PosePrior,
    check_n_samples,
    check_poses,
    register_kind,
)
from core.prior.base import random_state as _rng
from core.prior.pca import check_orthonormal, principal_axes, resolve_n_components


@register_kind
class PPCA(PosePrior):
    """Probabilistic PCA prior.

    ``n_components``: an int (1 to D-1) or a fraction of variance to explain
    (default 0.95; capped at D-1 so that a noise variance exists).
    ``var_floor``: lower bound on ``sigma^2`` (squared coordinate units), for data
    whose discarded directions have (almost) no variance.

    Fitted: ``mean_`` (D,), ``components_`` (m, D) orthonormal rows,
    ``explained_variance_`` (m,), ``noise_variance_``, ``loadings_`` = W (D, m),
    ``n_components_``, ``subspace_`` = (mean_, components_.T), ``precision_``.
    """

    kind = "ppca"

    def __init__(self, n_components: int | float = 0.95, *, var_floor: float = 1e-8):
        self.n_components = n_components
        self.var_floor = var_floor

    def fit(self, Q: Any) -> PPCA:
        Q = check_poses(Q, what="training poses")
        N, D = Q.shape
        if D < 2:
            raise PriorError("training poses: PPCA needs at least 2 coordinates")
        if N < 2:
            raise PriorError(f"training poses: PPCA needs at least 2 poses, got {N}")
        floor = self.var_floor
        if not isinstance(floor, int | float) or not math.isfinite(floor) or floor <= 0:
            raise PriorError(f"PPCA: var_floor must be a finite number > 0, got {floor!r}")
        mean, lam, U = principal_axes(Q)
        m = resolve_n_components(self.n_components, lam, D - 1, "PPCA")
        sigma2 = max(float(lam[m:].mean()), float(floor))
        self._set(mean, U[:m], np.maximum(lam[:m], sigma2), sigma2)
        return self

    def _set(self, mean: np.ndarray, U: np.ndarray, lam: np.ndarray, sigma2: float) -> None:
        D, m = mean.shape[0], U.shape[0]
        self.mean_ = mean
        self.components_ = U
        self.explained_variance_ = lam
        self.noise_variance_ = float(sigma2)
        self.n_components_ = m
        self.n_features_in_ = D
        self.loadings_ = U.T * np.sqrt(np.maximum(lam - sigma2, 0.0))
        self.subspace_ = (mean, U.T)
        precision = (U.T * (1.0 / lam - 1.0 / sigma2)) @ U + np.eye(D) / sigma2
        self.precision_ = 0.5 * (precision + precision.T)
        self.logdet_ = float(np.log(lam).sum() + (D - m) * math.log(sigma2))
        self._const = 0.5 * (D * LOG_2PI + self.logdet_)
        self.energy_lower_bound_ = self._const

    def _half_mahalanobis(self, X: np.ndarray) -> np.ndarray:
        P = X @ self.components_.T
        r2 = (X * X).sum(axis=1) - (P * P).sum(axis=1)
        return 0.5 * (
            (P * P) @ (1.0 / self.explained_variance_) + np.maximum(r2, 0.0) / self.noise_variance_
        )

    def score_samples(self, Q: Any) -> np.ndarray:
        Q = check_poses(Q, self._fitted_dim())
        out = np.empty(Q.shape[0])
        for lo in range(0, Q.shape[0], 65536):
            X = np.asarray(Q[lo : lo + 65536], dtype=np.float64) - self.mean_
            out[lo : lo + 65536] = -self._const - self._half_mahalanobis(X)
        return out

    def sample(self, n: int, random_state: Any = None) -> np.ndarray:
        """``mu + W s + sigma e`` with ``s``, ``e`` standard normal."""
        n = check_n_samples(n)
        D = self._fitted_dim()
        rng = _rng(random_state)
        s = rng.standard_normal((n, self.n_components_))
        e = rng.standard_normal((n, D))
        return self.mean_ + s @ self.loadings_.T + math.sqrt(self.noise_variance_) * e

    def _energy(self, q: np.ndarray, order: int) -> tuple:
        """Exact: ``H`` is the precision matrix (constant)."""
        x = q - self.mean_
        g = self.precision_ @ x
        E = self._const + 0.5 * float(x @ g)
        return (E, g, self.precision_.copy())[: order + 1]

    def _to_arrays(self) -> dict[str, np.ndarray]:
        return {
            "mean": self.mean_,
            "components": self.components_,
            "explained_variance": self.explained_variance_,
            "noise_variance": np.array(self.noise_variance_),
        }

    def _set_from_arrays(self, r: ModelReader) -> None:
        mean = r.get("mean", (None,))
        D = mean.shape[0]
        U = r.get("components", (None, D))
        m = U.shape[0]
        if not 1 <= m < D:
            raise r.fail("components", f"has {m} rows, expected 1 to {D - 1}")
        check_orthonormal(r, "components", U)
        lam = r.get("explained_variance", (m,), positive=True)
        sigma2 = float(r.get("noise_variance", (), positive=True))
        self._set(mean, U, lam, sigma2)
