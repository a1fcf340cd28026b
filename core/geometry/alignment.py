"""The similarity (rotation, translation, scale) that best maps one point set onto
another (Umeyama 1991): PA-MPJPE's alignment, and the solver's for averaging poses."""

from __future__ import annotations

import numpy as np


def similarity_aligned(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A`` (n, 3) mapped by the similarity that best maps it onto ``B`` (n, 3), in the
    least-squares sense, without reflection."""
    ma, mb = A.mean(0), B.mean(0)
    A0, B0 = A - ma, B - mb
    U, S, Vt = np.linalg.svd(A0.T @ B0)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.diag([1.0, 1.0, d])
    R = (U @ D @ Vt).T
    s = (S * np.diag(D)).sum() / (A0 * A0).sum()
    return s * A0 @ R.T + mb
