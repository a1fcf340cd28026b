"""Compiled (numba) kernel of the solver's hottest constraint term: 2D points.

:func:`points2d` is :meth:`core.geometry.camera.PinholeCamera.project_with_jacobian` followed by
the chain rule through the body points' Jacobians and the per-point weights, fused
into one loop (the numpy version spends its time in a dozen tiny array operations per
call, twice or more per Levenberg-Marquardt iteration). The numpy path in
:class:`core.solve.terms.Points2DTerm` is the reference the tests compare it against.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from core.util.numba_cache import ensure_numba_cache

ensure_numba_cache(__file__)  # before the kernels: numba picks its cache as it compiles


@njit(cache=True, error_model="numpy")
def points2d(P, J, idx, R, t, f, c, targets, w, min_depth, jac, r, Jr):
    """Weighted residuals ``r[2i:2i+2] = (project(P[idx[i]]) - targets[i]) * w[i]`` and,
    with ``jac``, their Jacobian rows ``Jr[2i:2i+2] = w[i] dpix/dP J[idx[i]]``.

    ``R``, ``t``: world -> camera (``Xc = R P + t``); ``f``, ``c``: focal lengths and
    principal point (2,). As the camera: the depth is clamped at ``min_depth`` and the
    depth column of ``dpix/dP`` vanishes behind it."""
    n = J.shape[2]
    for i in range(idx.shape[0]):
        k = idx[i]
        p0, p1, p2 = P[k, 0], P[k, 1], P[k, 2]
        X = R[0, 0] * p0 + R[0, 1] * p1 + R[0, 2] * p2 + t[0]
        Y = R[1, 0] * p0 + R[1, 1] * p1 + R[1, 2] * p2 + t[1]
        Z = R[2, 0] * p0 + R[2, 1] * p1 + R[2, 2] * p2 + t[2]
        front = Z > min_depth
        iz = 1.0 / (Z if front else min_depth)
        x = X * iz
        y = Y * iz
        wi = w[i]
        r[2 * i] = (x * f[0] + c[0] - targets[i, 0]) * wi
        r[2 * i + 1] = (y * f[1] + c[1] - targets[i, 1]) * wi
        if not jac:
            continue
        if not front:
            x = 0.0
            y = 0.0
        sx = f[0] * iz * wi
        sy = f[1] * iz * wi
        a0 = (R[0, 0] - x * R[2, 0]) * sx
        a1 = (R[0, 1] - x * R[2, 1]) * sx
        a2 = (R[0, 2] - x * R[2, 2]) * sx
        b0 = (R[1, 0] - y * R[2, 0]) * sy
        b1 = (R[1, 1] - y * R[2, 1]) * sy
        b2 = (R[1, 2] - y * R[2, 2]) * sy
        for j in range(n):
            j0, j1, j2 = J[k, 0, j], J[k, 1, j], J[k, 2, j]
            Jr[2 * i, j] = a0 * j0 + a1 * j1 + a2 * j2
            Jr[2 * i + 1, j] = b0 * j0 + b1 * j1 + b2 * j2


@njit(cache=True, error_model="numpy")
def cholesky_solve(A, g, x):
    """``x = A^-1 g`` for a symmetric positive definite ``A`` by Cholesky, ``A``'s lower
    triangle overwritten by the factor; returns 0, or ``k + 1`` where the leading
    minor of order ``k + 1`` is not positive (LAPACK's ``dpotrf`` convention; ``x`` is
    then undefined).

    The Levenberg-Marquardt step's solve (:func:`core.solve.lm.damped_step`). It was
    LAPACK's ``dpotrf``/``dpotrs`` through ``scipy.linalg``, whose import is 0.13 to
    0.2 s of a one-photo ``posetrace solve``; this loop takes the same time on the
    solver's matrices (44 to 70 variables)."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        if not s > 0.0:  # also NaN
            return j + 1
        d = np.sqrt(s)
        A[j, j] = d
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t -= A[i, k] * A[j, k]
            A[i, j] = t / d
    for i in range(n):  # L y = g
        t = g[i]
        for k in range(i):
            t -= A[i, k] * x[k]
        x[i] = t / A[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        t = x[i]
        for k in range(i + 1, n):
            t -= A[k, i] * x[k]
        x[i] = t / A[i, i]
    return 0
