"""PCA subspace "prior": the solver optimises inside the principal subspace only.

This is the linear-subspace baseline: it restricts poses to ``mean + U c`` and
says nothing about which ``c`` is likelier. Its honest density is the improper flat
one on that affine subspace (density 1 with respect to the m-dimensional volume
on the subspace, 0 off it), so

* ``score_samples`` is ``0`` for poses in the subspace (distance below
  ``residual_tolerance_``) and ``-inf`` for every other pose: on held-out data it is
  ``-inf`` almost always, which is the true statement that PCA gives zero density
  to poses off its subspace (do not read it as "0 is a good score");
* ``energy`` is ``0`` in the subspace (gradient and Hessian zero) and raises
  :class:`PriorError` off it: the solver must optimise the coefficients through
  ``subspace_``, not the full pose;
* ``sample`` cannot draw from a flat density, so it draws from the training data's
  Gaussian inside the subspace, ``mean + U diag(sqrt(explained_variance)) z``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from core.errors import PriorError
from core.prior.base import (
    ModelReader,
    PosePrior,
    check_n_samples,
    check_poses,
    register_kind,
)
from core.prior.base import random_state as _rng


def principal_axes(Q: np.ndarray, chunk: int = 65536) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean (D,), eigenvalues (D,) descending (clipped at 0) and eigenvectors as rows
    (D, D) of the maximum-likelihood covariance (divided by N), computed in chunks."""
    mean = Q.mean(axis=0, dtype=np.float64)
    D = Q.shape[1]
    S = np.zeros((D, D))
    for lo in range(0, Q.shape[0], chunk):
        X = np.asarray(Q[lo : lo + chunk], dtype=np.float64) - mean
        S += X.T @ X
    lam, U = np.linalg.eigh(S / Q.shape[0])
    order = np.argsort(lam)[::-1]
    lam = np.maximum(lam[order], 0.0)
    return mean, lam, np.ascontiguousarray(U[:, order].T)


def resolve_n_components(spec: Any, lam: np.ndarray, max_m: int, who: str) -> int:
    """``spec`` an int (that many axes) or a float in (0, 1] (the fewest axes whose
    explained variance reaches that fraction), capped at ``max_m``."""
    if isinstance(spec, bool):
        raise PriorError(f"{who}: n_components must be an int or a fraction, got {spec!r}")
    if isinstance(spec, int | np.integer):
        if not 1 <= spec <= max_m:
            raise PriorError(f"{who}: n_components must be between 1 and {max_m}, got {spec}")
        return int(spec)
    if isinstance(spec, float | np.floating) and 0.0 < spec <= 1.0:
        total = lam.sum()
        if total <= 0:
            return 1
        ratio = np.cumsum(lam) / total
        m = int(np.searchsorted(ratio, spec * (1 - 1e-12)) + 1)
        return max(1, min(m, max_m))
    raise PriorError(f"{who}: n_components must be an int or a fraction in (0, 1], got {spec!r}")


def check_orthonormal(r: ModelReader, name: str, U: np.ndarray) -> None:
    if np.abs(U @ U.T - np.eye(U.shape[0])).max() > 1e-6:
        raise r.fail(name, "rows are not orthonormal")


@register_kind
class PCA(PosePrior):
    """Principal subspace of the training poses; no density inside it (see module).

    ``n_components``: an int, or a fraction of variance to explain (default 0.95).
    ``subspace_tol``: poses closer to the subspace than ``subspace_tol`` times the
    data's total standard deviation count as in it.
    """

    kind = "pca"

    def __init__(self, n_components: int | float = 0.95, *, subspace_tol: float = 1e-6):
        self.n_components = n_components
        self.subspace_tol = subspace_tol

    def fit(self, Q: Any) -> PCA:
        Q = check_poses(Q, what="training poses")
        if Q.shape[0] < 2:
            raise PriorError(f"training poses: PCA needs at least 2 poses, got {Q.shape[0]}")
        mean, lam, U = principal_axes(Q)
        m = resolve_n_components(self.n_components, lam, Q.shape[1], "PCA")
        tol = float(self.subspace_tol)
        if not np.isfinite(tol) or tol < 0:
            raise PriorError(f"PCA: subspace_tol must be a finite number >= 0, got {tol!r}")
        self._set(mean, U[:m], lam[:m], lam.sum(), tol * float(np.sqrt(max(lam.sum(), 1e-300))))
        return self

    def _set(self, mean, components, variance, total, residual_tol) -> None:
        self.mean_ = mean
        self.components_ = components
        self.explained_variance_ = variance
        self.total_variance_ = float(total)
        self.explained_variance_ratio_ = variance / total if total > 0 else np.ones_like(variance)
        self.n_components_ = components.shape[0]
        self.residual_tolerance_ = float(residual_tol)
        self.n_features_in_ = mean.shape[0]
        self.subspace_ = (mean, components.T)
        self.energy_lower_bound_ = 0.0

    def residual(self, Q: Any) -> np.ndarray:
        """Distance of each pose to the subspace, (N,)."""
        Q = check_poses(Q, self._fitted_dim())
        X = np.asarray(Q, dtype=np.float64) - self.mean_
        R = X - (X @ self.components_.T) @ self.components_
        return np.sqrt((R * R).sum(axis=1))

    def score_samples(self, Q: Any) -> np.ndarray:
        """0 in the subspace, -inf off it (the improper flat density; see module)."""
        return np.where(self.residual(Q) <= self.residual_tolerance_, 0.0, -np.inf)

    def sample(self, n: int, random_state: Any = None) -> np.ndarray:
        """Draws from the data's Gaussian inside the subspace (see module)."""
        n = check_n_samples(n)
        self._fitted_dim()
        z = _rng(random_state).standard_normal((n, self.n_components_))
        return self.mean_ + (z * np.sqrt(self.explained_variance_)) @ self.components_

    def _energy(self, q: np.ndarray, order: int) -> tuple:
        x = q - self.mean_
        r = x - self.components_.T @ (self.components_ @ x)
        dist = float(np.sqrt(r @ r))
        if not dist <= self.residual_tolerance_:
            raise PriorError(
                f"pose: {dist:.3g} away from the PCA subspace (tolerance "
                f"{self.residual_tolerance_:.3g}); optimise through subspace_"
            )
        D = self.n_features_in_
        return (0.0, np.zeros(D), np.zeros((D, D)))[: order + 1]

    def _to_arrays(self) -> dict[str, np.ndarray]:
        return {
            "mean": self.mean_,
            "components": self.components_,
            "explained_variance": self.explained_variance_,
            "total_variance": np.array(self.total_variance_),
            "residual_tolerance": np.array(self.residual_tolerance_),
        }

    def _set_from_arrays(self, r: ModelReader) -> None:
        mean = r.get("mean", (None,))
        D = mean.shape[0]
        U = r.get("components", (None, D))
        m = U.shape[0]
        if not 1 <= m <= D:
            raise r.fail("components", f"has {m} rows, expected 1 to {D}")
        check_orthonormal(r, "components", U)
        var = r.get("explained_variance", (m,))
        if (var < 0).any():
            raise r.fail("explained_variance", "must be >= 0")
        total = r.get("total_variance", ())
        if total < 0:  # 0: PCA of identical poses, which fit allows
            raise r.fail("total_variance", "must be >= 0")
        tol = r.get("residual_tolerance", ())
        if tol < 0:
            raise r.fail("residual_tolerance", "must be >= 0")
        self._set(mean, U, var, float(total), float(tol))
