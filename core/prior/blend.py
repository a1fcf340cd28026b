"""A mixture of pose priors as one Gaussian mixture (e.g. the MFA and the GMM together).

Both the MFA and the GMM are mixtures of Gaussians: an MFA component is the Gaussian
``N(mu_k, L_k L_k^T + Psi_k)``. :func:`blend` puts the components of several such
priors, with their weights scaled by each prior's share, into one full-covariance
:class:`~core.prior.gmm.GMM`, so ``p(q) = sum_m w_m p_m(q)`` exactly, and it is
saved, loaded and solved with like any GMM.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.linalg import cholesky, solve_triangular

from core.errors import PriorError
from core.prior.gmm import GMM


def _components(model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(weights, means, upper precision Cholesky factors) of a mixture prior."""
    kind = getattr(model, "kind", "")
    if kind == "gmm":
        return model.weights_, model.means_, model.precisions_cholesky_
    if kind == "mfa":
        K, D, _ = model.loadings_.shape
        psi = model.psi_ if model.psi_.ndim == 2 else np.broadcast_to(model.psi_, (K, D))
        U = np.empty((K, D, D))
        for k in range(K):
            cov = model.loadings_[k] @ model.loadings_[k].T + np.diag(psi[k])
            c = cholesky(cov, lower=True)
            U[k] = solve_triangular(c, np.eye(D), lower=True).T  # Sigma^-1 = U U^T
        return model.weights_, model.means_, U
    raise PriorError(f"blend: a {kind or type(model).__name__} prior is not a Gaussian mixture")


def blend(models: Sequence, shares: Sequence[float]) -> GMM:
    """One GMM equal to ``sum_m shares[m] p_m`` (shares normalised to sum to 1)."""
    if len(models) != len(shares) or not models:
        raise PriorError("blend: give one share per prior, at least one prior")
    s = np.asarray(shares, dtype=float)
    if np.any(~np.isfinite(s)) or np.any(s < 0) or s.sum() <= 0:
        raise PriorError(f"blend: shares must be >= 0 and not all 0, got {list(shares)}")
    s = s / s.sum()
    W, M, U = [], [], []
    D = None
    for m, share in zip(models, s, strict=True):
        w, mu, u = _components(m)
        if D is not None and mu.shape[1] != D:
            raise PriorError("blend: the priors model poses of different sizes")
        D = mu.shape[1]
        if share > 0:
            W.append(share * w)
            M.append(mu)
            U.append(u)
    return GMM.from_parameters(np.concatenate(W), np.concatenate(M), np.concatenate(U))


__all__ = ["blend"]
