"""What a pose prior sees of a pose: the joint coordinates q, optionally with the
pelvis' tilt.

The paper's prior models q only (root excluded), which leaves the pelvis free to
tilt at no cost; with a few constraints the pelvis then slides and tilts while the
spine and legs compensate, the largest error left in the six-point test. ``q+up``
appends the world's up direction seen from the pelvis, ``u = R(r)^T e_y`` (3
numbers, heading-invariant), so the prior also learns how upright people stand.
A prior's layout follows from its dimension: D -> ``q``, D + 3 -> ``q+up``.
"""

from __future__ import annotations

import numpy as np

from core.body.skeleton import Character
from core.geometry.rotations import left_jacobian, rotvec_to_matrix

UP = np.array([0.0, 1.0, 0.0])


def layout_for(ch: Character, n_features: int) -> str:
    if n_features == ch.n_coords:
        return "q"
    if n_features == ch.n_coords + 3:
        return "q+up"
    raise ValueError(
        f"a prior over {n_features} numbers does not fit this character "
        f"({ch.n_coords} joint coordinates, or {ch.n_coords + 3} with the pelvis tilt)"
    )


def pose_features(X: np.ndarray, layout: str) -> np.ndarray:
    """Prior inputs (N, nf) from full pose vectors (N, 6+D)."""
    X = np.atleast_2d(X)
    if layout == "q":
        return X[:, 6:].copy()
    R = rotvec_to_matrix(X[:, 3:6])
    up = np.einsum("nji,j->ni", R, UP)  # R^T e_y
    return np.concatenate([X[:, 6:], up], axis=1)


def features_and_jacobian(x: np.ndarray, layout: str) -> tuple[np.ndarray, np.ndarray]:
    """f (nf,) and df/dx (nf, 6+D) for one pose."""
    n = x.shape[0]
    D = n - 6
    if layout == "q":
        J = np.zeros((D, n))
        J[:, 6:] = np.eye(D)
        return x[6:].copy(), J
    R = rotvec_to_matrix(x[3:6])
    up = R.T @ UP
    J = np.zeros((D + 3, n))
    J[:D, 6:] = np.eye(D)
    # dR = [w]x R with w = J_l(r) dr  =>  d(R^T e_y) = -R^T [w]x e_y = R^T (e_y x w)
    Jl = left_jacobian(x[3:6])
    for i in range(3):
        J[D:, 3 + i] = R.T @ np.cross(UP, Jl[:, i])
    return np.concatenate([x[6:], up]), J
