"""Distances between point sets: MPJPE and PA-MPJPE, in one place for the model code and
the evaluations alike."""

from __future__ import annotations

import numpy as np

from core.geometry.alignment import similarity_aligned


def mpjpe(P: np.ndarray, Q: np.ndarray) -> float:
    """Mean per-joint position error: the mean Euclidean distance between matching rows."""
    return float(np.linalg.norm(np.asarray(P) - np.asarray(Q), axis=-1).mean())


def pa_mpjpe(P: np.ndarray, Q: np.ndarray) -> float:
    """MPJPE after the similarity transform (rotation, translation, scale) that best
    maps P onto Q (Umeyama)."""
    return mpjpe(similarity_aligned(P, Q), Q)
