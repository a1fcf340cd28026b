"""The minimised energy ``E(y) = |r(y)|^2 + w E_prior(q)`` as a function of the solver's
variables ``y``, with its gradient and Gauss-Newton-style Hessian.

The prior enters exactly, through its gradient and a positive definite Hessian (for a
mixture ``sum_k gamma_k Sigma_k^-1``), so the energy a step is judged on is the real one
(no surrogate). The variables are the full pose vector, or the root and a subspace's
coordinates (subspace priors), or the pose and the log-scales of Fit proportions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from core.body.proportions import ScaleFit
from core.body.skeleton import Character
from core.prior.features import features_and_jacobian, layout_for
from core.solve.problem import Problem

#: Priors without a density: the solver only restricts poses to their subspace.
ZERO_ENERGY = ("pca",)


class PriorEnergy:
    """``E_prior`` of a fitted prior (None: plain IK, no prior term) on a character's
    full pose vectors."""

    def __init__(self, ch: Character, model: Any = None):
        self.ch = ch
        self.model = model

    @property
    def layout(self) -> str:
        """The prior's input features (:func:`core.prior.features.layout_for`)."""
        if self.model is None:
            return "q"
        return layout_for(self.ch, int(self.model.n_features_in_))

    @property
    def has_density(self) -> bool:
        """False for no prior and for the subspace-only PCA baseline."""
        return self.model is not None and getattr(self.model, "kind", "") not in ZERO_ENERGY

    @property
    def subspace(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(mean, basis) of a subspace prior, whose poses the solver keeps in it."""
        return getattr(self.model, "subspace_", None) if self.model is not None else None

    def energy(self, x: np.ndarray) -> float:
        """E_prior at full pose x (0 without a density)."""
        if not self.has_density:
            return 0.0
        layout = self.layout
        f = x[6:] if layout == "q" else features_and_jacobian(x, layout)[0]
        return float(self.model.energy(f))

    def grad_hess(self, x: np.ndarray):
        """E_prior, its gradient (6+D,) and Gauss-Newton Hessian (6+D, 6+D) at x."""
        n = self.ch.n_pose
        layout = self.layout
        if layout == "q":
            E, g, H = self.model.energy_grad_hess(x[6:])
            G = np.zeros(n)
            G[6:] = g
            HH = np.zeros((n, n))
            HH[6:, 6:] = H
            return E, G, HH
        f, Jf = features_and_jacobian(x, layout)
        E, g, H = self.model.energy_grad_hess(f)
        return E, Jf.T @ g, Jf.T @ H @ Jf


class Variables:
    """y = full pose vector directly, or (t, r, z) with q = mean + B z (subspace priors);
    with a scale ``fit`` block, y = (x, log-scales) (full pose vectors only)."""

    def __init__(
        self,
        ch: Character,
        subspace: tuple[np.ndarray, np.ndarray] | None,
        fit: ScaleFit | None = None,
    ):
        self.ch = ch
        self.subspace = subspace
        self.fit = fit if subspace is None else None
        if subspace is None:
            self.n = ch.n_pose + (fit.n if self.fit is not None else 0)
        else:
            self.mean, self.B = subspace
            self.n = 6 + self.B.shape[1]

    def to_full(self, y: np.ndarray) -> np.ndarray:
        if self.subspace is None:
            return y if self.fit is None else y[: self.ch.n_pose]
        return np.concatenate([y[:6], self.mean + self.B @ y[6:]])

    def from_full(self, x: np.ndarray) -> np.ndarray:
        if self.subspace is None:
            return x.copy() if self.fit is None else np.concatenate([x, self.fit.z0])
        return np.concatenate([x[:6], self.B.T @ (x[6:] - self.mean)])

    def residuals(self, pb: Problem, y: np.ndarray, jac: bool):
        """The problem's residuals at y; with a scale block, also the proportion
        prior's rows (their squares sum to its energy)."""
        if self.fit is None:
            return pb.residuals(self.to_full(y), jac)
        n = self.ch.n_pose
        z = y[n:]
        r, J = pb.residuals(y[:n], jac, self.fit, z)
        rz, Jz = self.fit.residuals(z)
        r = np.concatenate([r, rz])
        if jac:
            J = np.vstack([J, np.hstack([np.zeros((len(rz), n)), Jz])])
        return r, J

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.concatenate([np.full(6, -np.inf), self.ch.lower])
        hi = np.concatenate([np.full(6, np.inf), self.ch.upper])
        if self.fit is not None:
            lo, hi = np.concatenate([lo, self.fit.lower]), np.concatenate([hi, self.fit.upper])
        return lo, hi

    def chain(self, Jx: np.ndarray) -> np.ndarray:
        """A Jacobian in the full pose vector's coordinates, in these variables'."""
        if self.subspace is None:
            return Jx
        return np.concatenate([Jx[:, :6], Jx[:, 6:] @ self.B], axis=1)

    def gradient(self, g: np.ndarray) -> np.ndarray:
        """A gradient in the full pose vector's coordinates, in these variables'."""
        if self.subspace is None:
            return g
        return np.concatenate([g[:6], self.B.T @ g[6:]])


class Objective:
    """The energy of a problem under a prior of weight ``weight``, in variables ``y``."""

    def __init__(self, pb: Problem, variables: Variables, prior: PriorEnergy, weight: float):
        self.pb, self.variables, self.prior, self.weight = pb, variables, prior, weight
        self.use_prior = prior.has_density and weight > 0

    def value(self, y: np.ndarray) -> float:
        """E at y."""
        v, w = self.variables, self.weight
        x = v.to_full(y)
        r, _ = v.residuals(self.pb, y, False)
        E = float(r @ r)
        if self.use_prior:
            E += w * self.prior.energy(x)
        return E

    def derivatives(self, y: np.ndarray):
        """E, its gradient and Gauss-Newton Hessian at y (a scale block has no pose
        prior terms)."""
        v, w = self.variables, self.weight
        x = v.to_full(y)
        r, Jx = v.residuals(self.pb, y, True)
        E = float(r @ r)
        J = v.chain(Jx)
        g = 2.0 * (J.T @ r)
        H = 2.0 * (J.T @ J)
        if self.use_prior:
            Ep, gp, Hp = self.prior.grad_hess(x)
            E += w * float(Ep)
            if v.subspace is None:
                g[: len(gp)] += w * gp
                H[: len(gp), : len(gp)] += w * Hp
            else:
                Hs = np.empty((v.n, v.n))
                Hs[:6, :6] = Hp[:6, :6]
                Hs[:6, 6:] = Hp[:6, 6:] @ v.B
                Hs[6:, :6] = Hs[:6, 6:].T
                Hs[6:, 6:] = v.B.T @ Hp[6:, 6:] @ v.B
                g += w * v.gradient(gp)
                H += w * Hs
        return E, g, H
