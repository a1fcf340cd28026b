"""Pose priors behind one estimator API (see :mod:`core.prior.base`).

``MFA`` is the paper's prior; ``PCA``, ``PPCA`` and ``GMM`` are the baselines.
``load_prior(path)`` reads any of them from its ``.npz`` file.
"""

from core.prior.base import PosePrior, load_prior
from core.prior.gmm import GMM
from core.prior.mfa import MFA
from core.prior.pca import PCA
from core.prior.ppca import PPCA

__all__ = ["GMM", "MFA", "PCA", "PPCA", "PosePrior", "load_prior"]
