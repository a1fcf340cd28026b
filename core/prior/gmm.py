"""Full-covariance Gaussian mixture, the SMPLify-style pose prior (baseline).

Training is scikit-learn's ``GaussianMixture``; evaluation, the hot path and the
model file use only the fitted ``weights_``, ``means_`` and
``precisions_cholesky_`` (upper-triangular ``U_k`` with ``Sigma_k^-1 = U_k
U_k^T``), so a loaded prior does not depend on scikit-learn's pickles or
internals.
"""

from __future__ import annotations

import math
import warnings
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

_HESS_GAMMA_CUTOFF = 1e-14


@register_kind
class GMM(PosePrior):
    """Gaussian mixture with full covariances.

    ``n_components`` defaults to 8 as in SMPLify. ``reg_covar`` is added to every
    covariance diagonal (squared coordinate units); its default 1e-4 matches the
    MFA's ``psi_floor`` so coordinates that never vary in the data (CMU clavicles)
    get the same treatment. The other arguments go to
    ``sklearn.mixture.GaussianMixture``.
    """

    kind = "gmm"
    _info_keys = ("n_iter_", "converged_", "lower_bound_")

    def __init__(
        self,
        n_components: int = 8,
        *,
        reg_covar: float = 1e-4,
        max_iter: int = 100,
        tol: float = 1e-3,
        n_init: int = 1,
        init_params: str = "kmeans",
        random_state: Any = None,
        verbose: int = 0,
    ):
        self.n_components = n_components
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.tol = tol
        self.n_init = n_init
        self.init_params = init_params
        self.random_state = random_state
        self.verbose = verbose

    def fit(self, Q: Any) -> GMM:
        from sklearn.mixture import GaussianMixture

        Q = check_poses(Q, what="training poses")
        K = self.n_components
        if isinstance(K, bool) or not isinstance(K, int | np.integer) or K < 1:
            raise PriorError(f"GMM: n_components must be an integer >= 1, got {K!r}")
        if Q.shape[0] < max(K, 2):
            raise PriorError(
                f"training poses: {K} components need at least {max(K, 2)} poses, got {Q.shape[0]}"
            )
        seed = self.random_state
        if isinstance(seed, np.random.Generator):
            seed = int(seed.integers(0, 2**31 - 1))
        gm = GaussianMixture(
            n_components=int(K),
            covariance_type="full",
            reg_covar=self.reg_covar,
            max_iter=self.max_iter,
            tol=self.tol,
            n_init=self.n_init,
            init_params=self.init_params,
            random_state=seed,
            verbose=self.verbose,
        )
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", category=UserWarning)
                gm.fit(np.asarray(Q, dtype=np.float64))
        except ValueError as exc:  # bad hyperparameters or a singular covariance
            raise PriorError(f"GMM: {exc}") from None
        self.n_iter_ = int(gm.n_iter_)
        self.converged_ = bool(gm.converged_)
        self.lower_bound_ = float(gm.lower_bound_)
        self._set(gm.weights_, gm.means_, gm.precisions_cholesky_)
        return self

    @classmethod
    def from_parameters(cls, weights: np.ndarray, means: np.ndarray, prec_chol: np.ndarray) -> GMM:
        """A fitted mixture from its parameters (weights (K,), means (K, D), upper
        Cholesky factors of the precisions (K, D, D)): e.g. a blend of priors."""
        g = cls(n_components=len(weights))
        g._set(weights, means, prec_chol)
        return g

    def _set(self, weights: np.ndarray, means: np.ndarray, prec_chol: np.ndarray) -> None:
        K, D = means.shape
        self.weights_ = np.asarray(weights, dtype=np.float64)
        self.means_ = np.asarray(means, dtype=np.float64)
        self.precisions_cholesky_ = np.asarray(prec_chol, dtype=np.float64)
        self.n_features_in_ = D
        U = self.precisions_cholesky_
        self.precisions_ = U @ U.transpose(0, 2, 1)
        log_diag = np.log(np.diagonal(U, axis1=1, axis2=2)).sum(axis=1)
        self._logc = np.log(self.weights_) + log_diag - 0.5 * D * LOG_2PI
        # y_k = U_k^T (q - mu_k) for all k at once: (K D, D) @ q - offsets
        self._UT = np.ascontiguousarray(U.transpose(0, 2, 1).reshape(K * D, D))
        self._UTmu = np.einsum("kji,kj->ki", U, self.means_).reshape(K * D)
        self.energy_lower_bound_ = mixture_lower_bound(np.log(self.weights_), -2.0 * log_diag, D)

    @property
    def covariances_(self) -> np.ndarray:
        return np.linalg.inv(self.precisions_)

    def _log_joint(self, X: np.ndarray) -> np.ndarray:
        K = self.weights_.shape[0]
        out = np.empty((X.shape[0], K))
        for k in range(K):
            Y = (X - self.means_[k]) @ self.precisions_cholesky_[k]
            out[:, k] = self._logc[k] - 0.5 * np.einsum("nd,nd->n", Y, Y)
        return out

    def score_samples(self, Q: Any) -> np.ndarray:
        Q = check_poses(Q, self._fitted_dim())
        out = np.empty(Q.shape[0])
        for lo in range(0, Q.shape[0], 16384):
            L = self._log_joint(np.asarray(Q[lo : lo + 16384], dtype=np.float64))
            m = L.max(axis=1)
            out[lo : lo + 16384] = m + np.log(np.exp(L - m[:, None]).sum(axis=1))
        return out

    def predict_proba(self, Q: Any) -> np.ndarray:
        Q = np.asarray(check_poses(Q, self._fitted_dim()), dtype=np.float64)
        L = self._log_joint(Q)
        L -= L.max(axis=1, keepdims=True)
        g = np.exp(L)
        return g / g.sum(axis=1, keepdims=True)

    def sample(self, n: int, random_state: Any = None) -> np.ndarray:
        """A component by weight, then ``mu_k + U_k^-T z``."""
        from scipy.linalg import solve_triangular

        n = check_n_samples(n)
        D = self._fitted_dim()
        rng = _rng(random_state)
        counts = rng.multinomial(n, self.weights_)
        out = np.empty((n, D))
        row = 0
        for k in np.flatnonzero(counts):
            c = int(counts[k])
            z = rng.standard_normal((D, c))
            x = solve_triangular(self.precisions_cholesky_[k].T, z, lower=True)
            out[row : row + c] = self.means_[k] + x.T
            row += c
        return out[rng.permutation(n)]

    def _energy(self, q: np.ndarray, order: int) -> tuple:
        """``H = sum_k gamma_k(q) Sigma_k^-1``: the Gauss-Newton-style part of the
        Hessian, omitting the (negative semidefinite) between-component term; PSD
        and never smaller than the true Hessian. Components with ``gamma_k < 1e-14``
        are left out of ``H``."""
        K, D = self.means_.shape
        y = (self._UT @ q - self._UTmu).reshape(K, D)
        logp = self._logc - 0.5 * np.einsum("kd,kd->k", y, y)
        m = logp.max()
        g = np.exp(logp - m)
        s = g.sum()
        E = -(m + math.log(s))
        if order == 0:
            return (E,)
        g /= s
        grad = np.einsum("kij,kj->i", self.precisions_cholesky_, y * g[:, None])
        if order == 1:
            return E, grad
        active = np.flatnonzero(g > _HESS_GAMMA_CUTOFF)
        H = np.tensordot(g[active], self.precisions_[active], axes=1)
        return E, grad, 0.5 * (H + H.T)

    def _to_arrays(self) -> dict[str, np.ndarray]:
        return {
            "weights": self.weights_,
            "means": self.means_,
            "precisions_cholesky": self.precisions_cholesky_,
        }

    def _set_from_arrays(self, r: ModelReader) -> None:
        means = r.get("means", (None, None))
        K, D = means.shape
        if K < 1 or D < 1:
            raise r.fail("means", f"has shape {means.shape}: need at least one component")
        weights = r.weights("weights", K)
        U = r.get("precisions_cholesky", (K, D, D))
        if np.any(np.tril(U, -1) != 0):
            raise r.fail("precisions_cholesky", "is not upper-triangular")
        if not (np.diagonal(U, axis1=1, axis2=2) > 0).all():
            raise r.fail("precisions_cholesky", "must have a positive diagonal")
        self.n_components = K
        self._set(weights, means, U)
