"""Compiled (numba) kernels for the two hot paths of kinematics.

* :func:`fk_batch` - joint positions of millions of poses (database building,
  evaluation, LPCA features), parallel over poses;
* :func:`points_jacobian` - positions and Jacobians of a few body points for one
  pose, called once per solver iteration.

The math is the one documented in :mod:`core.body.kinematics`, whose numpy
implementation (:func:`core.body.kinematics.forward`) is the reference the tests
compare these kernels against. Joint kinds: 0 root, 1 rigid, 2 ball, 3 hinge,
4 saddle.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from core.util.numba_cache import ensure_numba_cache

ensure_numba_cache(__file__)  # before the kernels: numba picks its cache as it compiles


@njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _rod(vx, vy, vz, R):
    t2 = vx * vx + vy * vy + vz * vz
    t = np.sqrt(t2)
    if t < 1e-12:
        t = 1e-12
    h = 0.5 * t
    sh = np.sin(h)
    a = 2.0 * sh * np.cos(h) / t
    b = 2.0 * sh * sh / (t * t)
    c = 1.0 - 2.0 * sh * sh
    R[0, 0] = c + b * vx * vx
    R[1, 1] = c + b * vy * vy
    R[2, 2] = c + b * vz * vz
    R[0, 1] = b * vx * vy - a * vz
    R[1, 0] = b * vx * vy + a * vz
    R[0, 2] = b * vx * vz + a * vy
    R[2, 0] = b * vx * vz - a * vy
    R[1, 2] = b * vy * vz - a * vx
    R[2, 1] = b * vy * vz + a * vx


@njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _left_jac(vx, vy, vz, Jl):
    t2 = vx * vx + vy * vy + vz * vz
    if t2 < 1e-8:
        b = 0.5 - t2 / 24.0
        c = 1.0 / 6.0 - t2 / 120.0
    else:
        t = np.sqrt(t2)
        b = (1.0 - np.cos(t)) / t2
        c = (t - np.sin(t)) / (t2 * t)
    # J = I + b K + c K^2,  K^2 = v v^T - t2 I
    Jl[0, 0] = 1.0 + c * (vx * vx - t2)
    Jl[1, 1] = 1.0 + c * (vy * vy - t2)
    Jl[2, 2] = 1.0 + c * (vz * vz - t2)
    Jl[0, 1] = -b * vz + c * vx * vy
    Jl[1, 0] = b * vz + c * vx * vy
    Jl[0, 2] = b * vy + c * vx * vz
    Jl[2, 0] = -b * vy + c * vx * vz
    Jl[1, 2] = -b * vx + c * vy * vz
    Jl[2, 1] = b * vx + c * vy * vz


@njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _local(x, j, kind, cstart, frames, zeros, ax1, ax2, A, tmp1, tmp2):
    """Local rotation A of joint j for pose x; tmp1/tmp2 are 3x3 scratch."""
    k = kind[j]
    s = cstart[j]
    if k == 0:
        _rod(x[3], x[4], x[5], A)
    elif k == 1:
        for a in range(3):
            for b in range(3):
                A[a, b] = 1.0 if a == b else 0.0
    elif k == 2:
        v0, v1, v2 = x[s], x[s + 1], x[s + 2]
        ux = frames[j, 0, 0] * v0 + frames[j, 0, 1] * v1 + frames[j, 0, 2] * v2
        uy = frames[j, 1, 0] * v0 + frames[j, 1, 1] * v1 + frames[j, 1, 2] * v2
        uz = frames[j, 2, 0] * v0 + frames[j, 2, 1] * v1 + frames[j, 2, 2] * v2
        _rod(ux, uy, uz, tmp1)
        for a in range(3):
            for b in range(3):
                A[a, b] = (
                    tmp1[a, 0] * zeros[j, 0, b]
                    + tmp1[a, 1] * zeros[j, 1, b]
                    + tmp1[a, 2] * zeros[j, 2, b]
                )
    elif k == 3:
        th = x[s]
        _rod(ax1[j, 0] * th, ax1[j, 1] * th, ax1[j, 2] * th, A)
    else:
        t1 = x[s]
        t2 = x[s + 1]
        _rod(ax1[j, 0] * t1, ax1[j, 1] * t1, ax1[j, 2] * t1, tmp1)
        _rod(ax2[j, 0] * t2, ax2[j, 1] * t2, ax2[j, 2] * t2, tmp2)
        for a in range(3):
            for b in range(3):
                A[a, b] = (
                    tmp2[a, 0] * tmp1[0, b] + tmp2[a, 1] * tmp1[1, b] + tmp2[a, 2] * tmp1[2, b]
                )


@njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _fk_one(x, parents, offsets, kind, cstart, frames, zeros, ax1, ax2, W, P, A, tmp1, tmp2):
    J = parents.shape[0]
    for j in range(J):
        _local(x, j, kind, cstart, frames, zeros, ax1, ax2, A, tmp1, tmp2)
        p = parents[j]
        if p < 0:
            for a in range(3):
                P[j, a] = x[a]
                for b in range(3):
                    W[j, a, b] = A[a, b]
            continue
        for a in range(3):
            P[j, a] = (
                P[p, a]
                + W[p, a, 0] * offsets[j, 0]
                + W[p, a, 1] * offsets[j, 1]
                + W[p, a, 2] * offsets[j, 2]
            )
        if kind[j] == 1:
            for a in range(3):
                for b in range(3):
                    W[j, a, b] = W[p, a, b]
        else:
            for a in range(3):
                for b in range(3):
                    W[j, a, b] = W[p, a, 0] * A[0, b] + W[p, a, 1] * A[1, b] + W[p, a, 2] * A[2, b]


@njit(cache=True, parallel=True, fastmath=True, error_model="numpy")
def fk_batch(X, parents, offsets, kind, cstart, frames, zeros, ax1, ax2, P_out):
    """Joint positions P_out (N,J,3) of poses X (N, 6+D)."""
    N = X.shape[0]
    J = parents.shape[0]
    block = 256
    n_blocks = (N + block - 1) // block
    for bi in prange(n_blocks):
        W = np.empty((J, 3, 3))
        A = np.empty((3, 3))
        t1 = np.empty((3, 3))
        t2 = np.empty((3, 3))
        P = np.empty((J, 3))
        for i in range(bi * block, min(N, (bi + 1) * block)):
            _fk_one(X[i], parents, offsets, kind, cstart, frames, zeros, ax1, ax2, W, P, A, t1, t2)
            P_out[i] = P


@njit(cache=True, fastmath=True, error_model="numpy")
def points_jacobian(
    x, parents, offsets, kind, cstart, frames, zeros, ax1, ax2, pj, poff, mask, P_out, J_out
):
    """Positions P_out (M,3) and Jacobians J_out (M,3,6+D) of body points (joint pj, offset
    poff) for one pose; mask (M, 3+D) says which rotational coordinates move each point."""
    nJ = parents.shape[0]
    n_pose = x.shape[0]
    W = np.empty((nJ, 3, 3))
    P = np.empty((nJ, 3))
    A = np.empty((3, 3))
    t1 = np.empty((3, 3))
    t2 = np.empty((3, 3))
    _fk_one(x, parents, offsets, kind, cstart, frames, zeros, ax1, ax2, W, P, A, t1, t2)
    M = pj.shape[0]
    for m in range(M):
        j = pj[m]
        for a in range(3):
            P_out[m, a] = (
                P[j, a]
                + W[j, a, 0] * poff[m, 0]
                + W[j, a, 1] * poff[m, 1]
                + W[j, a, 2] * poff[m, 2]
            )
    # world axes and pivots of every rotational coordinate (x[3:])
    nrot = n_pose - 3
    axes = np.zeros((nrot, 3))
    piv = np.zeros((nrot, 3))
    Jl = np.empty((3, 3))
    tmp = np.empty((3, 3))
    for j in range(nJ):
        k = kind[j]
        if k == 1:
            continue
        p = parents[j]
        if k == 0:
            _left_jac(x[3], x[4], x[5], Jl)
            for c in range(3):
                for a in range(3):
                    axes[c, a] = Jl[a, c]
                    piv[c, a] = P[j, a]
            continue
        c0 = cstart[j] - 3
        if k == 2:
            C = frames[j]
            s = cstart[j]
            v0, v1, v2 = x[s], x[s + 1], x[s + 2]
            ux = C[0, 0] * v0 + C[0, 1] * v1 + C[0, 2] * v2
            uy = C[1, 0] * v0 + C[1, 1] * v1 + C[1, 2] * v2
            uz = C[2, 0] * v0 + C[2, 1] * v1 + C[2, 2] * v2
            _left_jac(ux, uy, uz, Jl)
            # tmp = W_p @ Jl @ C
            for a in range(3):
                for b in range(3):
                    t1[a, b] = Jl[a, 0] * C[0, b] + Jl[a, 1] * C[1, b] + Jl[a, 2] * C[2, b]
            for a in range(3):
                for b in range(3):
                    tmp[a, b] = (
                        W[p, a, 0] * t1[0, b] + W[p, a, 1] * t1[1, b] + W[p, a, 2] * t1[2, b]
                    )
            for c in range(3):
                for a in range(3):
                    axes[c0 + c, a] = tmp[a, c]
                    piv[c0 + c, a] = P[j, a]
        elif k == 3:
            for a in range(3):
                axes[c0, a] = (
                    W[p, a, 0] * ax1[j, 0] + W[p, a, 1] * ax1[j, 1] + W[p, a, 2] * ax1[j, 2]
                )
                piv[c0, a] = P[j, a]
        else:
            th2 = x[cstart[j] + 1]
            _rod(ax2[j, 0] * th2, ax2[j, 1] * th2, ax2[j, 2] * th2, t2)
            d0 = t2[0, 0] * ax1[j, 0] + t2[0, 1] * ax1[j, 1] + t2[0, 2] * ax1[j, 2]
            d1 = t2[1, 0] * ax1[j, 0] + t2[1, 1] * ax1[j, 1] + t2[1, 2] * ax1[j, 2]
            d2 = t2[2, 0] * ax1[j, 0] + t2[2, 1] * ax1[j, 1] + t2[2, 2] * ax1[j, 2]
            for a in range(3):
                axes[c0, a] = W[p, a, 0] * d0 + W[p, a, 1] * d1 + W[p, a, 2] * d2
                axes[c0 + 1, a] = (
                    W[p, a, 0] * ax2[j, 0] + W[p, a, 1] * ax2[j, 1] + W[p, a, 2] * ax2[j, 2]
                )
                piv[c0, a] = P[j, a]
                piv[c0 + 1, a] = P[j, a]
    for m in range(M):
        for a in range(3):
            for c in range(n_pose):
                J_out[m, a, c] = 0.0
            J_out[m, a, a] = 1.0
        for c in range(nrot):
            if mask[m, c] == 0.0:
                continue
            dx = P_out[m, 0] - piv[c, 0]
            dy = P_out[m, 1] - piv[c, 1]
            dz = P_out[m, 2] - piv[c, 2]
            wx, wy, wz = axes[c, 0], axes[c, 1], axes[c, 2]
            J_out[m, 0, 3 + c] = wy * dz - wz * dy
            J_out[m, 1, 3 + c] = wz * dx - wx * dz
            J_out[m, 2, 3 + c] = wx * dy - wy * dx


@njit(cache=True, fastmath=True, error_model="numpy")
def fk_single(x, parents, offsets, kind, cstart, frames, zeros, ax1, ax2, W, P):
    """World rotations W (J,3,3) and positions P (J,3) of one pose."""
    A = np.empty((3, 3))
    t1 = np.empty((3, 3))
    t2 = np.empty((3, 3))
    _fk_one(x, parents, offsets, kind, cstart, frames, zeros, ax1, ax2, W, P, A, t1, t2)
