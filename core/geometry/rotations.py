"""Small, vectorised rotation helpers for the hot paths (FK, Jacobians).

scipy.spatial.transform.Rotation is used everywhere speed does not matter; these
functions exist because the solver calls FK thousands of times a second on one
pose, where scipy's per-call overhead dominates, and because the Jacobian needs
the SO(3) left Jacobian, which scipy does not provide.
"""

from __future__ import annotations

import math

import numpy as np

_EPS = 1e-8


def skew(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) cross-product matrices."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def rotvec_to_matrix(v: np.ndarray) -> np.ndarray:
    """Rodrigues' formula, batched: (..., 3) -> (..., 3, 3); exact near zero (Taylor).

    Written as R = cos(t) I + sin(t)/t [v]x + (1 - cos t)/t^2 v v^T, element by
    element: batched 3x3 matmuls are the slow part of database-sized FK.
    """
    v = np.asarray(v, dtype=float)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    theta2 = x * x + y * y + z * z
    theta = np.sqrt(theta2)
    small = theta < 1e-4
    safe = np.where(small, 1.0, theta)
    c = np.where(small, 1.0 - theta2 / 2.0, np.cos(safe))
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - c) / (safe * safe))
    out = np.empty(v.shape[:-1] + (3, 3))
    bx, by, bz = b * x, b * y, b * z
    ax, ay, az = a * x, a * y, a * z
    out[..., 0, 0] = c + bx * x
    out[..., 1, 1] = c + by * y
    out[..., 2, 2] = c + bz * z
    bxy, bxz, byz = bx * y, bx * z, by * z
    out[..., 0, 1] = bxy - az
    out[..., 1, 0] = bxy + az
    out[..., 0, 2] = bxz + ay
    out[..., 2, 0] = bxz - ay
    out[..., 1, 2] = byz - ax
    out[..., 2, 1] = byz + ax
    return out


def left_jacobian(v: np.ndarray) -> np.ndarray:
    """SO(3) left Jacobian J_l(v), batched: d exp(v) = [J_l(v) dv]x exp(v).

    J_l = I + (1 - cos t)/t^2 K + (t - sin t)/t^3 K^2 with K = [v]x.
    """
    v = np.asarray(v, dtype=float)
    theta2 = np.einsum("...i,...i->...", v, v)
    theta = np.sqrt(theta2)
    small = theta < 1e-4
    safe = np.where(small, 1.0, theta)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    c = np.where(small, 1.0 / 6.0 - theta2 / 120.0, (safe - np.sin(safe)) / (safe**3))
    K = skew(v)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + b[..., None, None] * K + c[..., None, None] * (K @ K)


def axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    """Rotation about a coordinate axis (0=x, 1=y, 2=z) by ``angle`` radians, batched."""
    angle = np.asarray(angle, dtype=float)
    c = np.cos(angle)
    s = np.sin(angle)
    out = np.zeros(angle.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def euler_to_matrix(angles: np.ndarray, axes: str) -> np.ndarray:
    """Intrinsic Euler angles (radians) applied in ``axes`` order: 'ZYX' -> Rz @ Ry @ Rx.

    This is BVH's channel convention and, with axes 'ZYX' for values listed as
    (rx, ry, rz), the ASF/AMC convention R = Rz Ry Rx.
    """
    angles = np.asarray(angles, dtype=float)
    out = None
    for k, ax in enumerate(axes.upper()):
        R = axis_rotation("XYZ".index(ax), angles[..., k])
        out = R if out is None else out @ R
    return out


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 3) rotation vectors with angle in [0, pi].

    Matrices away from pi take a closed form (the solver calls this per cold-start
    candidate, where scipy's per-call overhead is 100+ us; and scipy.spatial costs 0.3 s
    to import, which a one-photo ``posetrace solve`` would pay); angles near pi go
    through scipy.
    """
    R = np.asarray(R, dtype=float)
    if R.shape == (3, 3):
        c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
        if c > -0.99:
            w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
            theta = math.acos(min(1.0, c))
            s = math.sin(theta)
            k = 0.5 + theta * theta / 12.0 if s < 1e-6 else theta / (2.0 * s)
            return k * w
    shape = R.shape[:-2]
    M = R.reshape(-1, 3, 3)
    c = 0.5 * (M[:, 0, 0] + M[:, 1, 1] + M[:, 2, 2] - 1.0)
    w = np.stack([M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]], 1)
    theta = np.arccos(np.clip(c, -1.0, 1.0))
    sin = np.sin(theta)
    small = sin < 1e-6
    k = np.where(small, 0.5 + theta * theta / 12.0, theta / (2.0 * np.where(small, 1.0, sin)))
    rv = k[:, None] * w
    far = c <= -0.99
    if far.any():
        from scipy.spatial.transform import Rotation

        rv[far] = Rotation.from_matrix(M[far]).as_rotvec()
    return rv.reshape(shape + (3,))


def nearest_rotation(M: np.ndarray) -> np.ndarray:
    """Project (..., 3, 3) matrices onto SO(3) (polar decomposition via SVD)."""
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    U = U.copy()
    U[..., :, -1] *= d[..., None]
    return U @ Vt


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation taking unit vectors a to b, batched (..., 3) -> (..., 3, 3)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1)
    c = np.einsum("...i,...i->...", a, b)
    angle = np.arctan2(s, c)
    # antiparallel: any axis perpendicular to a
    anti = (s < _EPS) & (c < 0)
    if np.any(anti):
        perp = np.cross(a, np.array([1.0, 0.0, 0.0]))
        bad = np.linalg.norm(perp, axis=-1) < 1e-6
        perp = np.where(bad[..., None], np.cross(a, np.array([0.0, 1.0, 0.0])), perp)
        axis = np.where(anti[..., None], perp, axis)
        s = np.where(anti, np.linalg.norm(axis, axis=-1), s)
    unit = axis / np.where(s < _EPS, 1.0, s)[..., None]
    return rotvec_to_matrix(unit * angle[..., None])
