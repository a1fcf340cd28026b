"""One joint's coordinates for a wanted local rotation: what turning a joint by hand
(:meth:`core.annotate.posing.Posing.rotate_joint`) and mirroring (:mod:`core.body.mirror`) need.

A joint's local rotation ``A`` (its frame relative to its parent's, :mod:`core.body.skeleton`)
has as many degrees of freedom as the joint has coordinates: a ball joint any rotation
(``A = exp(C v) Z``), a hinge one angle about its axis, a saddle two (``A = R(a2, t2)
R(a1, t1)``). :func:`fit_coordinates` finds the coordinates whose rotation is nearest the
wanted one (Frobenius norm): in closed form for a ball joint and a hinge, and for a
saddle with perpendicular axes (every CMU saddle) a closed-form start polished by a
bounded least-squares fit; exact whenever the wanted rotation is one the joint can make.
"""

from __future__ import annotations

import numpy as np

from core.body.skeleton import Character
from core.geometry.rotations import matrix_to_rotvec, rotvec_to_matrix

_XYZ = "xyz"


def _axes(ch: Character, j: int) -> list[np.ndarray]:
    jt = ch.joints[j]
    return [jt.frame[:, _XYZ.index(a)] for a in jt.axes]


def local_rotation(ch: Character, j: int, q: np.ndarray) -> np.ndarray:
    """The local rotation (3,3) joint ``j`` makes with its coordinates ``q``."""
    jt = ch.joints[j]
    q = np.asarray(q, dtype=float).reshape(-1)
    if jt.kind == "ball":
        return rotvec_to_matrix(jt.frame @ q) @ jt.zero
    if jt.kind == "hinge":
        (a,) = _axes(ch, j)
        return rotvec_to_matrix(a * q[0])
    if jt.kind == "saddle":
        a1, a2 = _axes(ch, j)
        return rotvec_to_matrix(a2 * q[1]) @ rotvec_to_matrix(a1 * q[0])
    if jt.kind == "free":
        return rotvec_to_matrix(q)
    return np.eye(3)


def _hinge_angle(a: np.ndarray, M: np.ndarray) -> float:
    """argmax over t of tr(R(a, t)^T M): the angle about unit ``a`` nearest M."""
    w = np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
    return float(np.arctan2(a @ w, np.trace(M) - a @ M @ a))


def fit_coordinates(
    ch: Character,
    j: int,
    A: np.ndarray,
    q0: np.ndarray | None = None,
    *,
    limits: bool = True,
) -> np.ndarray:
    """Coordinates of joint ``j`` whose local rotation is nearest ``A`` (3,3), inside
    the joint's limits when ``limits`` (clipped per coordinate; a saddle is fitted
    within the box). ``q0``: the current coordinates (a saddle's fit starts there
    when the closed form does not apply). A rigid joint has none: returns ``[]``."""
    jt = ch.joints[j]
    A = np.asarray(A, dtype=float)
    if jt.n_coords == 0:
        return np.zeros(0)
    s = ch.coords_of(jt.name)
    lo, hi = ch.lower[s], ch.upper[s]
    if jt.kind == "ball":
        q = jt.frame.T @ matrix_to_rotvec(A @ jt.zero.T)
    elif jt.kind == "hinge":
        (a,) = _axes(ch, j)
        q = np.array([_hinge_angle(a, A)])
        if limits:  # the nearer end of the range (angles wrap)
            q = np.array([_wrap_into(q[0], lo[0], hi[0])])
    else:
        q = _fit_saddle(ch, j, A, q0, lo if limits else None, hi if limits else None)
    return np.clip(q, lo, hi) if limits else q


def _wrap_into(t: float, lo: float, hi: float) -> float:
    """The angle t + 2 pi k nearest [lo, hi]."""
    best, dist = t, np.inf
    for k in (-1, 0, 1):
        u = t + 2.0 * np.pi * k
        d = max(lo - u, 0.0, u - hi)
        if d < dist:
            best, dist = u, d
    return best


def _fit_saddle(ch, j, A, q0, lo, hi) -> np.ndarray:
    a1, a2 = _axes(ch, j)
    start = []
    if abs(a1 @ a2) < 1e-9:
        # R(a2, t2) R(a1, t1) a1 = R(a2, t2) a1: t2 from where a1 went, then t1 about a1
        v = A @ a1
        t2 = float(np.arctan2(np.cross(a1, v) @ a2 / 1.0, v @ a1))
        # a1 x v is along a2 when v stays in the plane normal to a2
        t1 = _hinge_angle(a1, rotvec_to_matrix(-a2 * t2) @ A)
        start.append(np.array([t1, t2]))
    if q0 is not None:
        start.append(np.asarray(q0, dtype=float).reshape(2))
    start.append(np.zeros(2))

    def err(q):
        return (local_rotation(ch, j, q) - A).reshape(-1)

    best = min(start, key=lambda q: float(err(q) @ err(q)))
    inside = lo is None or (np.all(best >= lo) and np.all(best <= hi))
    if float(err(best) @ err(best)) < 1e-20 and inside:
        return best
    from scipy.optimize import least_squares

    x0 = best if lo is None else np.clip(best, lo, hi)
    bounds = (-np.inf, np.inf) if lo is None else (lo, hi)
    sol = least_squares(err, x0, bounds=bounds, xtol=1e-14, ftol=1e-14, gtol=1e-14)
    return sol.x
