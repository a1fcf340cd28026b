"""The energy's constraint terms, and one builder per constraint type that makes them.

A term holds the constraints of one type (and one camera) compiled to index arrays,
and gives their stacked weighted residuals with the analytic Jacobian from the body
points' (:mod:`core.body.kinematics`), so its energy is the sum of its squared rows.
:data:`TERM_BUILDERS` maps each constraint class (:mod:`core.solve.constraints`) to
the function that makes its term from the constraints of that class;
:meth:`core.solve.problem.Problem.compile` groups a set's constraints by class and
camera and calls them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from core.body.skeleton import Character
from core.geometry.camera import MIN_DEPTH, PinholeCamera
from core.solve.constraints import (
    Constraint,
    Direction3D,
    Distance2D,
    Distance3D,
    Fixed,
    Orientation2D,
    Orientation3D,
    Point2D,
    Point3D,
)
from core.solve.kernels import KERNELS

#: Length (m) of the arms along a joint frame's axes whose ends an orientation3d term
#: follows (any length gives the same residual; this one keeps the numbers of order 1).
FRAME_ARM = 0.1

_EPS_LEN = 1e-9
_LOSS_CODE = {"l2": 0, "cauchy": 1, "geman-mcclure": 2}
_NO_ROWS = np.empty((0, 0))  # the kernel's Jacobian argument when none is wanted


class Term:
    """Rows of the energy: ``evaluate(P, J, jac)`` gives the residuals (rows,) and, with
    ``jac``, their Jacobian (rows, variables) from the body points ``P`` (n, 3) and
    their Jacobian ``J`` (n, 3, variables). ``kind`` names the term in the energies;
    ``ids`` the constraints (or scene prior) its rows belong to, in order."""

    kind: str
    rows: int
    ids: list[str]

    def evaluate(self, P, J, jac: bool):  # pragma: no cover - interface
        raise NotImplementedError

    def without_robust(self) -> Term:
        """This term under least squares (itself when it has no robust loss)."""
        return self


def robust_kernel(s: np.ndarray, code: np.ndarray, c: np.ndarray):
    """``g = sqrt(rho(s) / s)`` and ``dg/ds`` of the losses of :data:`core.solve.constraints.
    LOSSES` (code 0 l2, 1 cauchy, 2 geman-mcclure; ``c`` the scale in sigmas), so that
    the residual ``g(s) e`` of a whitened 2D residual ``e`` (``s = |e|^2``) has the
    squared norm ``rho(s)``: the energy stays the exact robust energy and its exact
    Jacobian follows from the same analytic point Jacobians."""
    u = s / (c * c)
    g = np.ones_like(s)
    gp = np.zeros_like(s)
    cau = code == 1
    if cau.any():
        uc = u[cau]
        small = uc < 1e-6
        safe = np.where(small, 1.0, uc)
        h = np.where(small, 1.0 - 0.5 * uc + uc * uc / 3.0, np.log1p(safe) / safe)
        dh = np.where(small, -0.5 + 2.0 * uc / 3.0, (safe / (1 + safe) - np.log1p(safe)) / safe**2)
        gc = np.sqrt(h)
        g[cau] = gc
        gp[cau] = dh / (2.0 * gc * c[cau] ** 2)
    gm = code == 2
    if gm.any():
        ug = u[gm]
        g[gm] = (1.0 + ug) ** -0.5
        gp[gm] = -0.5 * (1.0 + ug) ** -1.5 / c[gm] ** 2
    return g, gp


# --- the terms --------------------------------------------------------------------------


class Points3DTerm(Term):
    """point3d and fixed: ``(F(x; p) - target) / sigma`` in world metres."""

    def __init__(self, kind, ids, idx, targets, w):
        self.kind, self.ids = kind, ids
        self.idx, self.targets, self.w = np.array(idx), np.array(targets), np.array(w)
        self.rows = 3 * len(ids)

    def evaluate(self, P, J, jac):
        r = ((P[self.idx] - self.targets) * self.w[:, None]).reshape(-1)
        if not jac:
            return r, None
        Jr = (J[self.idx] * self.w[:, None, None]).reshape(self.rows, -1)
        return r, Jr


class Points2DTerm(Term):
    """point2d: ``(project(F(x; p)) - target) / sigma`` in one camera's pixels, or its
    robust loss (:func:`robust_kernel`); the plain pinhole case in a compiled kernel
    (:mod:`core.solve._kernels`), which the numpy path here is the reference for."""

    kind = "point2d"

    def __init__(self, ids, cam, idx, targets, w, loss=None, scale=None):
        self.ids, self.cam = ids, cam
        self.idx, self.targets, self.w = np.array(idx), np.array(targets), np.array(w)
        self.rows = 2 * len(ids)
        self.code = np.array([_LOSS_CODE[v] for v in loss]) if loss else np.zeros(len(ids), int)
        self.scale = np.array(scale, dtype=float) if scale else np.ones(len(ids))
        self.robust = bool(np.any(self.code))
        self.idx = self.idx.astype(np.int64)
        self.targets = np.ascontiguousarray(self.targets, dtype=float)
        self.w = np.ascontiguousarray(self.w, dtype=float)

    def without_robust(self) -> Term:
        if not self.robust:
            return self
        return Points2DTerm(self.ids, self.cam, self.idx, self.targets, self.w)

    def evaluate(self, P, J, jac):
        if not self.robust and type(self.cam) is PinholeCamera:  # the compiled kernel
            cam = self.cam
            r = np.empty(self.rows)
            Jr = np.empty((self.rows, J.shape[2])) if jac else _NO_ROWS
            KERNELS.points2d(
                P, J, self.idx, cam.R, cam.t, cam.focal_xy, cam.principal_point, self.targets, self.w,
                MIN_DEPTH, jac, r, Jr,
            )  # fmt: skip
            return r, (Jr if jac else None)
        pix, dpix, _ = self.cam.project_with_jacobian(P[self.idx])
        e = (pix - self.targets) * self.w[:, None]
        if not self.robust:
            r = e.reshape(-1)
            if not jac:
                return r, None
            Jr = np.einsum("kab,kbn->kan", dpix * self.w[:, None, None], J[self.idx])
            return r, Jr.reshape(self.rows, -1)
        g, gp = robust_kernel((e * e).sum(1), self.code, self.scale)
        r = (g[:, None] * e).reshape(-1)
        if not jac:
            return r, None
        Je = np.einsum("kab,kbn->kan", dpix * self.w[:, None, None], J[self.idx])
        # d(g e)/dx = g Je + 2 g' e (e^T Je)
        Jr = (
            g[:, None, None] * Je
            + 2.0 * gp[:, None, None] * e[:, :, None] * np.einsum("ka,kan->kn", e, Je)[:, None, :]
        )
        return r, Jr.reshape(self.rows, -1)


class DistanceTerm(Term):
    """distance3d (``cam`` None: metres) and distance2d (in ``cam``'s pixels):
    ``(|a - b| - D) / sigma``."""

    def __init__(self, kind, ids, cam, ia, ib, dist, w):
        self.kind, self.ids, self.cam = kind, ids, cam
        self.ia, self.ib = np.array(ia), np.array(ib)
        self.dist, self.w = np.array(dist), np.array(w)
        self.rows = len(ids)

    def evaluate(self, P, J, jac):
        if self.cam is None:
            va, vb = P[self.ia], P[self.ib]
            Ja, Jb = J[self.ia], J[self.ib]
        else:
            va, da, _ = self.cam.project_with_jacobian(P[self.ia])
            vb, db, _ = self.cam.project_with_jacobian(P[self.ib])
            if jac:
                Ja = np.einsum("kab,kbn->kan", da, J[self.ia])
                Jb = np.einsum("kab,kbn->kan", db, J[self.ib])
        v = va - vb
        n = np.sqrt((v * v).sum(1) + _EPS_LEN**2)
        r = (n - self.dist) * self.w
        if not jac:
            return r, None
        u = v / n[:, None]
        Jr = np.einsum("ka,kan->kn", u * self.w[:, None], Ja - Jb)
        return r, Jr


class Orientation2DTerm(Term):
    """orientation2d: ``(1 - u . a) / sigma``, ``u`` the unit projected bone direction."""

    kind = "orientation2d"

    def __init__(self, ids, cam, ia, ib, dirs, w):
        self.ids, self.cam = ids, cam
        self.ia, self.ib = np.array(ia), np.array(ib)
        self.dirs, self.w = np.array(dirs), np.array(w)
        self.rows = len(ids)

    def evaluate(self, P, J, jac):
        pa, da, _ = self.cam.project_with_jacobian(P[self.ia])
        pb, db, _ = self.cam.project_with_jacobian(P[self.ib])
        v = pb - pa
        n = np.sqrt((v * v).sum(1) + _EPS_LEN**2)
        u = v / n[:, None]
        c = (u * self.dirs).sum(1)
        r = (1.0 - c) * self.w
        if not jac:
            return r, None
        # d(1 - u.a)/dv = -(a - (u.a) u) / |v|
        g = -(self.dirs - c[:, None] * u) / n[:, None] * self.w[:, None]
        Jv = np.einsum("kab,kbn->kan", db, J[self.ib]) - np.einsum("kab,kbn->kan", da, J[self.ia])
        return r, np.einsum("ka,kan->kn", g, Jv)


class FrameTerm(Term):
    """orientation3d: ``(W_j - R) / (sqrt(2) sigma)`` with the frame's columns read off
    body points, ``W_j e_k = a_k / |a_k|`` for the arm ``a_k = F(x; j + L e_k) - F(x;
    j)`` (a rigid offset in the joint's rest frame), so the Jacobian comes from the
    points' analytic one; normalised, so a bone scaled by Fit proportions (which
    scales the points on it) changes nothing."""

    kind = "orientation3d"

    def __init__(self, ids, i0, i1, i2, i3, rotations, w):
        self.ids = ids
        self.i0 = np.array(i0)
        self.ik = np.stack([np.array(i1), np.array(i2), np.array(i3)], axis=1)  # (n, 3)
        # row k of R^T is column k of R: where axis k of the frame should point
        self.cols = np.transpose(np.array(rotations), (0, 2, 1))  # (n, k, xyz)
        self.w = np.array(w) / math.sqrt(2.0)
        self.rows = 9 * len(ids)

    def evaluate(self, P, J, jac):
        arm = P[self.ik] - P[self.i0][:, None, :]  # (n, k, xyz)
        length = np.linalg.norm(arm, axis=2, keepdims=True)
        u = arm / length
        r = ((u - self.cols) * self.w[:, None, None]).reshape(-1)
        if not jac:
            return r, None
        # d u / d arm = (I - u u^T) / |arm|
        D = (np.eye(3) - u[..., :, None] * u[..., None, :]) / length[..., None]
        Jarm = J[self.ik] - J[self.i0][:, None]  # (n, k, xyz, vars)
        Jr = np.einsum("nkab,nkbm->nkam", D * self.w[:, None, None, None], Jarm)
        return r, Jr.reshape(self.rows, -1)


class Direction3DTerm(Term):
    """direction3d: ``(1 - u . a) / sigma`` with ``u`` the unit bone direction in the
    camera's axes."""

    kind = "direction3d"

    def __init__(self, ids, cam, ia, ib, dirs, w):
        self.ids, self.R = ids, np.asarray(cam.R, dtype=float)
        self.ia, self.ib = np.array(ia), np.array(ib)
        self.dirs, self.w = np.array(dirs), np.array(w)
        self.rows = len(ids)

    def evaluate(self, P, J, jac):
        v = (P[self.ib] - P[self.ia]) @ self.R.T
        n = np.sqrt((v * v).sum(1) + _EPS_LEN**2)
        u = v / n[:, None]
        c = (u * self.dirs).sum(1)
        r = (1.0 - c) * self.w
        if not jac:
            return r, None
        g = -(self.dirs - c[:, None] * u) / n[:, None] * self.w[:, None]
        Jv = np.einsum("ab,kbn->kan", self.R, J[self.ib] - J[self.ia])
        return r, np.einsum("ka,kan->kn", g, Jv)


# --- one builder per constraint type ---------------------------------------------------

#: A body point (name, (joint, offset), ...) and the constraint's label -> its index in
#: the problem's compiled points (:class:`core.solve.problem.PointIndex`).
PointIndex = Callable[[Any, str], int]
#: (character, the enabled constraints of one class and one camera, their point
#: index, the set's cameras) -> the term of those constraints.
TermBuilder = Callable[[Character, Sequence[Any], PointIndex, dict], Term]

#: The builder of each constraint class (a subclass not listed uses its nearest base's).
TERM_BUILDERS: dict[type[Constraint], TermBuilder] = {}


def builds(*classes: type[Constraint]) -> Callable[[TermBuilder], TermBuilder]:
    """Register a term builder for these constraint classes."""

    def register(fn: TermBuilder) -> TermBuilder:
        for cls in classes:
            TERM_BUILDERS[cls] = fn
        return fn

    return register


def builder_class(c: Constraint) -> type[Constraint] | None:
    """The class whose builder makes ``c``'s term (its own, else its nearest base's);
    None when no builder takes it."""
    for cls in type(c).__mro__:
        if cls in TERM_BUILDERS:
            return cls
    return None


def _weights(cons) -> list[float]:
    return [1.0 / c.sigma_value for c in cons]


@builds(Point2D)
def point2d_term(ch, cons: Sequence[Point2D], point: PointIndex, cameras) -> Term:
    return Points2DTerm(
        [c.id for c in cons],
        cameras[cons[0].camera],
        [point(c.point, c.label) for c in cons],
        [c.target for c in cons],
        _weights(cons),
        [c.loss for c in cons],
        [c.loss_scale for c in cons],
    )


@builds(Point3D, Fixed)
def point3d_term(ch, cons: Sequence[Point3D], point: PointIndex, cameras) -> Term:
    return Points3DTerm(
        cons[0].kind,
        [c.id for c in cons],
        [point(c.point, c.label) for c in cons],
        [c.target for c in cons],
        _weights(cons),
    )


@builds(Distance3D, Distance2D)
def distance_term(ch, cons: Sequence[Distance3D], point: PointIndex, cameras) -> Term:
    c0 = cons[0]
    return DistanceTerm(
        c0.kind,
        [c.id for c in cons],
        cameras.get(c0.camera) if c0.screen else None,
        *_bones(cons, point),
        [c.distance for c in cons],
        _weights(cons),
    )


@builds(Orientation2D)
def orientation2d_term(ch, cons: Sequence[Orientation2D], point: PointIndex, cameras) -> Term:
    return Orientation2DTerm(
        [c.id for c in cons],
        cameras[cons[0].camera],
        *_bones(cons, point),
        [c.direction for c in cons],
        _weights(cons),
    )


@builds(Direction3D)
def direction3d_term(ch, cons: Sequence[Direction3D], point: PointIndex, cameras) -> Term:
    return Direction3DTerm(
        [c.id for c in cons],
        cameras[cons[0].camera],
        *_bones(cons, point),
        [c.direction for c in cons],
        _weights(cons),
    )


@builds(Orientation3D)
def orientation3d_term(ch, cons: Sequence[Orientation3D], point: PointIndex, cameras) -> Term:
    origins, arms = [], []
    for c in cons:
        jn = ch.names[c.joint_index(ch)]
        arms.append([point((jn, FRAME_ARM * e), c.label) for e in np.eye(3)])
        origins.append(point((jn, np.zeros(3)), c.label))
    i1, i2, i3 = (list(col) for col in zip(*arms, strict=True))
    return FrameTerm(
        [c.id for c in cons], origins, i1, i2, i3, [c.rotation for c in cons], _weights(cons)
    )


def _bones(cons, point: PointIndex) -> tuple[list[int], list[int]]:
    """The indices of each constraint's two points ``a`` and ``b``."""
    ia, ib = [], []
    for c in cons:
        ia.append(point(c.a, c.label))
        ib.append(point(c.b, c.label))
    return ia, ib
