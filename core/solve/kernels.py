"""The solver's compiled kernels (:mod:`core.solve._kernels`): ahead of time where they
can be (:mod:`core.util.aot`: a one-photo process then imports neither numba nor
scipy.linalg), numba's just in time otherwise."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.util.aot import Kernels


def _jit():
    from core.solve import _kernels

    return _kernels


#: points2d (the 2D points' residuals and Jacobian; the camera's small arrays in any
#: layout) and cholesky_solve (the Levenberg-Marquardt step).
KERNELS = Kernels(
    Path(__file__).with_name("_kernels.py"),
    _jit,
    {
        "points2d": "void(f8[:,::1], f8[:,:,::1], i8[::1], f8[:,:], f8[:], f8[:], f8[:], "
        "f8[:,::1], f8[::1], f8, b1, f8[::1], f8[:,::1])",
        "cholesky_solve": "i8(f8[:,::1], f8[::1], f8[::1])",
    },
)


def warm_up() -> None:
    """Load (or compile) the kernels before a solve starts its clock."""
    P = np.zeros((1, 3))
    P[0, 2] = 1.0
    J = np.zeros((1, 3, 1))
    r, Jr = np.empty(2), np.empty((2, 1))
    KERNELS.points2d(
        P, J, np.zeros(1, np.int64), np.eye(3), np.zeros(3), np.ones(2), np.zeros(2),
        np.zeros((1, 2)), np.ones(1), 1e-6, True, r, Jr,
    )  # fmt: skip
    KERNELS.cholesky_solve(np.eye(2), np.ones(2), np.empty(2))
