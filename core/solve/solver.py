"""MAP pose: minimise the constraint terms plus w_prior * E_prior, inside the joint limits.

    E(x) = sum_c |r_c(x)|^2 + w * E_prior(q),   x = (t, r, q),  lower <= q <= upper

Minimised by a bounded Levenberg-Marquardt (hand-written: it measured faster than
``scipy.optimize.least_squares`` at equal energy, see ``posetrace bench solve
--backend``). The constraint residuals come with analytic Jacobians
(:mod:`core.body.kinematics`, :mod:`core.solve.constraints`); the prior enters exactly, through
its gradient and a Gauss-Newton-style positive definite Hessian (for a mixture
``sum_k gamma_k Sigma_k^-1``), and every step is accepted or rejected on the real
energy, so the minimised energy is the real one (no surrogate). Bounds: variables at
a bound whose gradient points outwards are held (active set), steps are projected.

Starts. Cold: every component mean of the prior (the paper's initialisation),
each with its root aligned to the constraints (PnP for 2D points, Kabsch for 3D,
then a few root-only Gauss-Newton steps); the best ``candidates`` by energy are
refined. Warm: the previous pose (dragging). ``hypotheses=n`` also refines other
starts, including depth-flipped limbs (a limb pointing towards instead of away from
the camera gives the same 2D clicks), and returns the n best distinct local minima by
energy.

The search (cold starts, depth flips) is cheap where it only compares: its refines
stop at a looser relative energy decrease (``search_tol_energy``) and the poses it
keeps are refined to ``tol_energy``; a search for several hypotheses gives every start
``probe_iterations`` LM iterations and refines only the lowest distinct
``probe_keep_hypotheses`` (successive halving); each flip is a short pull of the limb
to its mirrored place (``flip_pull_iterations``), a short release, and only the
``flip_keep`` lowest flips go on. With Fit proportions a cold solve runs twice: first
on the preset's figure to find the figure (probed starts, the lowest one refined and
its proportions fitted), then the whole search on the fitted figure, whose
hypotheses are refined with their scales; the lower energy wins.
"""

from __future__ import annotations

import copy
import math
import time
import weakref
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.linalg.lapack import dpotrf as _potrf
from scipy.linalg.lapack import dpotrs as _potrs

from core.body import kinematics as K
from core.body.proportions import (
    Proportions,
    ScaleFit,
    prior_energy,
    proportions_of,
    scale_fit,
    scaled_character,
)
from core.body.skeleton import Character
from core.errors import ConstraintError
from core.geometry.alignment import similarity_aligned
from core.geometry.camera import MIN_DEPTH, PinholeCamera
from core.limits import MAX_COORDINATE
from core.prior.features import features_and_jacobian, layout_for
from core.solve import _kernels as _SK
from core.solve import click_sigma as CS
from core.solve.constraints import (
    Constraint,
    ConstraintSet,
    Direction3D,
    Distance3D,
    Fixed,
    Orientation2D,
    Orientation3D,
    Point2D,
    Point3D,
    resolve_point,
)

#: Priors without a density: the solver only restricts poses to their subspace.
ZERO_ENERGY = ("pca",)

#: What linear algebra raises on singular or overflowing systems: caught where it
#: happens, so a solve ends in the best finite pose found so far (with a warning in
#: :attr:`SolveResult.warnings`) or a ConstraintError naming the constraints.
NUMERICAL_ERRORS = (np.linalg.LinAlgError, FloatingPointError, OverflowError, ZeroDivisionError)

# --- compiled constraint terms ------------------------------------------------------------


class _Term:
    kind: str
    rows: int
    ids: list[str]

    def evaluate(self, P, J, jac: bool):  # pragma: no cover - interface
        raise NotImplementedError


class _Points3D(_Term):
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


_LOSS_CODE = {"l2": 0, "cauchy": 1, "geman-mcclure": 2}
_NO_ROWS = np.empty((0, 0))  # the kernel's Jacobian argument when none is wanted


class _Points2D(_Term):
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

    def evaluate(self, P, J, jac):
        if not self.robust and type(self.cam) is PinholeCamera:  # the compiled kernel
            cam = self.cam
            r = np.empty(self.rows)
            Jr = np.empty((self.rows, J.shape[2])) if jac else _NO_ROWS
            _SK.points2d(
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


_EPS_LEN = 1e-9


class _Distances(_Term):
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


class _Orientations(_Term):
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


#: Length (m) of the arms along a joint frame's axes whose ends an orientation3d term
#: follows (any length gives the same residual; this one keeps the numbers of order 1).
FRAME_ARM = 0.1


class _Frames(_Term):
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


class _Upright(_Term):
    """Prior on the pelvis' tilt against the camera's up: people mostly stand upright.

    ``a = W_root e_y`` (the pelvis' up axis, from two points on the root bone), seen in
    the camera, ``c = R_cam a``; whitened residual ``e = (c_x / side_sd, (c_z -
    depth_mean) / depth_sd) / sqrt(2)`` (sideways in the image; towards or away from
    the camera, where the camera's unknown pitch adds to the spread), energy
    ``rho(|e|^2)`` with a Cauchy loss, so a lying or rolling person stays possible."""

    kind = "upright"
    rows = 2

    def __init__(self, cfg, cam, i0: int, i1: int):
        self.ids = ["upright"]
        self.i0, self.i1 = i0, i1
        k = 1.0 / math.sqrt(2.0)
        self.A = np.array([cam.R[0] / cfg.side_sd, cam.R[2] / cfg.depth_sd]) * k
        self.b = np.array([0.0, cfg.depth_mean / cfg.depth_sd]) * k * math.sqrt(cfg.weight)
        self.A *= math.sqrt(cfg.weight)
        self.code, self.scale = np.array([1]), np.array([cfg.scale * math.sqrt(cfg.weight)])

    def evaluate(self, P, J, jac):
        e = self.A @ (P[self.i1] - P[self.i0]) - self.b
        g, gp = robust_kernel(np.array([e @ e]), self.code, self.scale)
        r = g[0] * e
        if not jac:
            return r, None
        Je = self.A @ (J[self.i1] - J[self.i0])
        return r, g[0] * Je + 2.0 * gp[0] * np.outer(e, e @ Je)


class _FeetLevel(_Term):
    """Prior that both feet rest on one floor: the height difference of the ankles
    along the world's up (the camera's up tilted by the mean pitch), ``e = dh / (sd
    sqrt(2))``, Cauchy loss (a lifted foot costs little)."""

    kind = "ground"
    rows = 1

    def __init__(self, cfg, up: np.ndarray, il: int, ir: int):
        self.ids = ["ground"]
        self.il, self.ir = il, ir
        self.u = np.asarray(up, float) * math.sqrt(cfg.weight) / (cfg.sd * math.sqrt(2.0))
        self.code, self.scale = np.array([1]), np.array([cfg.scale * math.sqrt(cfg.weight)])

    def evaluate(self, P, J, jac):
        e = np.array([self.u @ (P[self.il] - P[self.ir])])
        g, gp = robust_kernel(e * e, self.code, self.scale)
        r = g * e
        if not jac:
            return r, None
        Je = (self.u @ (J[self.il] - J[self.ir]))[None]
        return r, g[0] * Je + 2.0 * gp[0] * e[0] * e[0] * Je


@dataclass(frozen=True)
class UprightPrior:
    """Settings of the upright term (:class:`_Upright`). Defaults from the training
    poses (the pelvis' up axis has a 0.15 sd per horizontal component, median tilt 8
    degrees) and a camera from 10 degrees below to 30 above eye level (mean pitch 10
    degrees down, sd 12): ``depth_mean = -sin(10 deg)``, ``depth_sd`` both combined."""

    side_sd: float = 0.155
    depth_sd: float = 0.25
    depth_mean: float = -0.17
    scale: float = 2.0  # Cauchy scale, in units of the sds
    weight: float = 1.0


@dataclass(frozen=True)
class GroundPrior:
    """Settings of the both-feet-on-the-floor term (:class:`_FeetLevel`): the ankles'
    height difference has a median of 2.7 cm in the training poses (75%: 8.5 cm)."""

    sd: float = 0.03  # metres
    scale: float = 2.0  # Cauchy scale, in sds
    weight: float = 1.0
    pitch_mean: float = -0.17  # the camera's mean pitch as in UprightPrior.depth_mean


def scene_terms(options, cameras: dict, cons) -> list:
    """The switchable scene priors of ``options`` (upright, ground) for a constraint set
    seen by a camera: (points, builder) pairs for :meth:`Problem.compile`."""
    cams = [c.camera for c in cons if getattr(c, "screen", False) and c.camera in cameras]
    if not cams:
        return []
    cam = cameras[max(set(cams), key=cams.count)]
    out = []
    if options.upright is not None:
        cfg = options.upright
        out.append(
            (
                [("root", (0.0, 0.0, 0.0)), ("root", (0.0, 1.0, 0.0))],
                lambda idx, cfg=cfg: _Upright(cfg, cam, idx[0], idx[1]),
            )
        )
    if options.ground is not None:
        cfg = options.ground
        m = cfg.pitch_mean
        up = cam.R.T @ np.array([0.0, -math.sqrt(1.0 - m * m), m])
        out.append(
            (
                [("lfoot", (0.0, 0.0, 0.0)), ("rfoot", (0.0, 0.0, 0.0))],
                lambda idx, cfg=cfg, up=up: _FeetLevel(cfg, up, idx[0], idx[1]),
            )
        )
    return out


@dataclass
class Problem:
    """A constraint set compiled for fast repeated evaluation (rebuild when it changes)."""

    ch: Character
    points: K.PointSet
    terms: list[_Term]
    n_rows: int
    version: int = -1

    @classmethod
    def compile(
        cls,
        ch: Character,
        cons: Sequence[Constraint],
        cameras: dict,
        extra: Sequence = (),
        derived: Collection[str] = (),
    ) -> Problem:
        """``extra``: (body points, builder) pairs of energy terms that are not user
        constraints (:func:`scene_terms`); each builder gets its points' indices.
        ``derived``: ids of constraints the program made itself (not checked against
        the input limits, see :meth:`ConstraintSet.extend`)."""
        pts: list = []
        key_to_idx: dict[tuple, int] = {}

        def pidx(spec: Any, where: str) -> int:
            bp = resolve_point(ch, spec, where)
            key = (bp.joint, *np.round(bp.offset, 12).tolist())
            if key not in key_to_idx:
                key_to_idx[key] = len(pts)
                pts.append(bp)
            return key_to_idx[key]

        groups: dict[tuple, list] = {}
        for c in cons:
            if not c.enabled:
                continue
            if c.id not in derived:
                c.validate(ch, cameras)
            w = 1.0 / c.sigma_value
            cam = cameras.get(c.camera) if c.screen else None
            if isinstance(c, Point2D):
                groups.setdefault(("p2", c.camera), []).append(
                    (c.id, pidx(c.point, c.label), c.target, w, c.loss, c.loss_scale)
                )
            elif isinstance(c, Point3D):  # includes Fixed
                groups.setdefault(("p3", c.kind), []).append(
                    (c.id, pidx(c.point, c.label), c.target, w)
                )
            elif isinstance(c, Distance3D):  # includes Distance2D
                groups.setdefault(("d", c.kind, c.camera if cam else None), []).append(
                    (c.id, pidx(c.a, c.label), pidx(c.b, c.label), c.distance, w)
                )
            elif isinstance(c, Orientation2D):
                groups.setdefault(("o", c.camera), []).append(
                    (c.id, pidx(c.a, c.label), pidx(c.b, c.label), c.direction, w)
                )
            elif isinstance(c, Orientation3D):
                jn = ch.names[c.joint_index(ch)]
                arms = [pidx((jn, FRAME_ARM * e), c.label) for e in np.eye(3)]
                groups.setdefault(("r3",), []).append(
                    (c.id, pidx((jn, np.zeros(3)), c.label), *arms, c.rotation, w)
                )
            elif isinstance(c, Direction3D):
                groups.setdefault(("d3", c.camera), []).append(
                    (c.id, pidx(c.a, c.label), pidx(c.b, c.label), c.direction, w)
                )
            else:  # pragma: no cover
                raise ConstraintError(f"{c.label}: unsupported constraint type")
        terms: list[_Term] = []
        for key, items in groups.items():
            ids = [it[0] for it in items]
            cols = list(zip(*items, strict=True))
            if key[0] == "p2":
                terms.append(
                    _Points2D(ids, cameras[key[1]], cols[1], cols[2], cols[3], cols[4], cols[5])
                )
            elif key[0] == "p3":
                terms.append(_Points3D(key[1], ids, cols[1], cols[2], cols[3]))
            elif key[0] == "d":
                cam = cameras[key[2]] if key[2] is not None else None
                terms.append(_Distances(key[1], ids, cam, cols[1], cols[2], cols[3], cols[4]))
            elif key[0] == "r3":
                terms.append(_Frames(ids, *cols[1:]))
            elif key[0] == "d3":
                terms.append(
                    _Directions3D(ids, cameras[key[1]], cols[1], cols[2], cols[3], cols[4])
                )
            else:
                terms.append(
                    _Orientations(ids, cameras[key[1]], cols[1], cols[2], cols[3], cols[4])
                )
        for points, build in extra:
            terms.append(build([pidx(p, "scene prior") for p in points]))
        ps = K.compile_points(ch, pts) if pts else K.compile_points(ch, ["root"])
        return cls(ch, ps, terms, sum(t.rows for t in terms))

    def residuals(self, x: np.ndarray, jac: bool = True, fit: ScaleFit | None = None, z=None):
        """Stacked weighted residuals r (m,) [and Jacobian (m, 6+D)], plus each term's rows.
        With a scale ``fit`` block at ``z``: bones scaled, Jacobian (m, 6+D+G)."""
        if fit is None:
            P, J = K.point_jacobian(self.ch, x, self.points)
        else:
            P, J, Jz = K.point_scale_jacobian(
                self.ch, x, self.points, fit.bone_scale(z), self.scale_map(fit)
            )
            J = np.concatenate([J, Jz], axis=2)
        rs, Js = [], []
        for t in self.terms:
            r, Jr = t.evaluate(P, J, jac)
            rs.append(r)
            Js.append(Jr)
        if not rs:
            return np.zeros(0), (np.zeros((0, self.ch.n_pose)) if jac else None)
        r = np.concatenate(rs)
        return r, (np.concatenate(Js) if jac else None)

    def with_guides(self, targets: dict[str, np.ndarray], sigma: float) -> Problem:
        """This problem plus 3D point terms pulling joints (by name) to world targets,
        sigma ``sigma`` (the depth-flip search's guides; nothing recompiled)."""
        g = K.compile_points(self.ch, list(targets))
        m = len(self.points)
        ps = K.PointSet(
            np.concatenate([self.points.joints, g.joints]),
            np.concatenate([self.points.offsets, g.offsets]),
            np.concatenate([self.points.mask, g.mask]),
        )
        term = _Points3D(
            "point3d",
            [f"guide-{j}" for j in targets],
            list(range(m, m + len(targets))),
            [np.asarray(p, dtype=float) for p in targets.values()],
            [1.0 / sigma] * len(targets),
        )
        return replace(self, points=ps, terms=[*self.terms, term], n_rows=self.n_rows + term.rows)

    def scale_map(self, fit: ScaleFit):
        """:func:`core.body.kinematics.scale_map` of this problem's points (cached)."""
        cache = self.__dict__.setdefault("_scale_maps", {})
        key = (id(fit.A), fit.A.shape)
        if key not in cache:
            cache.clear()
            cache[key] = (fit.A, K.scale_map(self.ch, self.points, fit.A))
        return cache[key][1]

    def without_robust(self) -> Problem | None:
        """This problem with every robust 2D loss replaced by least squares (None when
        it has none): the first stage of a graduated robust solve."""
        if not any(isinstance(t, _Points2D) and t.robust for t in self.terms):
            return None
        terms = []
        for t in self.terms:
            if isinstance(t, _Points2D) and t.robust:
                t = copy.copy(t)
                t.code = np.zeros_like(t.code)
                t.robust = False
            terms.append(t)
        return replace(self, terms=terms)

    def nonfinite_ids(self, x: np.ndarray) -> list[str]:
        """Ids of the constraints (or scene priors) whose residuals are not finite at x."""
        P, J = K.point_jacobian(self.ch, x, self.points)
        bad: list[str] = []
        for t in self.terms:
            r, _ = t.evaluate(P, J, False)
            per = r.reshape(len(t.ids), -1) if t.ids else r.reshape(0, 1)
            bad += [i for i, row in zip(t.ids, per, strict=True) if not np.all(np.isfinite(row))]
        return bad

    def energies(self, x: np.ndarray) -> dict[str, float]:
        P, J = K.point_jacobian(self.ch, x, self.points)
        out: dict[str, float] = {}
        for t in self.terms:
            r, _ = t.evaluate(P, J, False)
            out[t.kind] = out.get(t.kind, 0.0) + float(r @ r)
        return out


# --- results and options ---------------------------------------------------------------


class _Directions3D(_Term):
    """``(1 - u . a) / sigma`` with ``u`` the unit bone direction in the camera's axes."""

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


@dataclass
class SolveOptions:
    max_iterations: int = 100
    max_seconds: float = 2.0
    tol_energy: float = 1e-9  # relative energy decrease that counts as converged
    tol_step: float = 1e-9
    respect_limits: bool = True
    root_align_iterations: int = 4
    candidates: int = 3  # cold start: refine this many best-aligned starts
    align_candidates: int = 10  # cold start: root-only Gauss-Newton for this many starts
    distinct_mpjpe: float = 0.05  # metres: hypotheses closer than this are the same minimum
    backend: str = "lm"  # "lm": the hand-written bounded LM; "scipy": least_squares (trf)
    #: fit the proportions with the pose when the constraint set asks for it (its
    #: ``proportions.fit``); False keeps them fixed (dragging: warm solves stay fast)
    fit_proportions: bool = True
    upright: UprightPrior | None = None  # the pelvis' tilt against the camera's up
    ground: GroundPrior | None = None  # both feet on one floor
    #: robust 2D losses: refine each cold start under least squares first, then under
    #: the robust energy (graduated non-convexity; the robust energy alone falls into
    #: worse minima from far starts)
    robust_from_l2: bool = True
    #: depth-flip search: LM iterations of the pull towards a flipped limb (only there to
    #: reach the other basin; 100 before measured the same, docs/evaluation.md)
    flip_pull_iterations: int = 10
    #: successive halving of the cold starts: each gets this many LM iterations, then
    #: only the lowest distinct ones go on (0: refine every start). ``probe_keep`` of
    #: them in the first pass of Fit proportions (on the preset's figure, only there to
    #: find the figure), ``probe_keep_hypotheses`` in a search for several hypotheses
    #: (the alternatives need more minima than the best); a search for one pose refines
    #: all of its ``candidates``
    probe_iterations: int = 5
    probe_keep: int = 1
    probe_keep_hypotheses: int = 6
    #: depth flips: LM iterations of the release before the flips are pruned (0: refine
    #: every flip fully); then only the ``flip_keep`` lowest go on
    flip_probe_iterations: int = 3
    flip_keep: int = 5
    #: Fit proportions, cold: search again on the fitted figure (its starts align better)
    refit_search: bool = True
    #: with ``refit_search``: the first search (on the preset's figure) also tries the
    #: depth flips (False: its starts only; the flips are searched on the fitted figure)
    first_pass_flips: bool = False
    #: the multi-start and depth-flip search's convergence test (relative energy
    #: decrease); the poses it keeps are then refined to ``tol_energy``
    search_tol_energy: float = 1e-4
    #: a cold solve looks for its minima with the 2D points' sigmas raised to at least
    #: this many pixels, then refines each minimum at the points' own sigmas (None:
    #: search at the own sigmas). Tight clicks (the window's 2 px) make the search bend
    #: the body to meet each click's few pixels of error and rank the minima by that; at
    #: 4 px it ranks them by the pose. Chosen on the validation subjects' honest photo
    #: case, docs/evaluation.md
    search_sigma_px: float | None = 4.0
    #: clicks without a sigma of their own: searched at the person's misfit, ranked there,
    #: the answer pulled onto them (:mod:`core.solve.click_sigma`; None: not, "refine")
    search_sigma_share: float | None = 0.01  # first: this share of the person's size
    search_sigma_misfit: float | None = 2.4  # then: this x the lowest minimum's residuals
    search_sigma_share_max: float = 0.03  # at most this share of the person's size
    search_answer: str = "pull"
    #: a search for several hypotheses answers first with their consensus: the
    #: lowest-energy minimum pulled (3D points on every joint, ``consensus_sigma_m``)
    #: towards the mean of the hypotheses' joints, each weighted by exp(-(E - E_min) /
    #: T). The clicks stay met; the depths the clicks leave open go to what the minima
    #: agree on, which is closer to the truth than the one minimum the prior prefers
    #: (honest photos: 0.45 and 0.38 cm on two validation samples, 0.78 on the test
    #: subjects; docs/evaluation.md). None or 0: the lowest-energy minimum first
    consensus_temperature: float | None = 10.0
    consensus_sigma_m: float = 0.03  # metres: the pull on each joint
    #: with one camera holding the 2D constraints, pull each joint only along that
    #: camera's ray through the minimum's pixel (the clicks keep the pixels: 2.6 px
    #: from 4 px clicks against 2.9 for the full 3D pull, at the same gain)
    consensus_depth_only: bool = True


@dataclass
class SolveResult:
    x: np.ndarray
    energy: float
    energies: dict[str, float]
    iterations: int
    seconds: float
    converged: bool
    reason: str
    start: str = ""
    hypotheses: list[SolveResult] = field(default_factory=list)
    #: the time cap cut the search short (fewer starts or flips tried than planned)
    time_limited: bool = False
    #: the figure's proportions this pose is for (fitted when the set asked for a fit);
    #: None: the solver's character as it is
    proportions: Proportions | None = None
    #: numerical failures met on the way (a PnP that could not run, singular normal
    #: equations): the pose is the best finite one found despite them
    warnings: list[str] = field(default_factory=list)
    #: a consensus pose (:attr:`SolveOptions.consensus_temperature`): the lowest-energy
    #: minimum it was pulled from
    minimum: SolveResult | None = None
    #: a consensus pose: the targets its joints were pulled to (world metres, one row
    #: per joint of the solver's character) and the pull's sigma in metres. The
    #: consensus is the minimum of the set's energy plus that pull, so a warm solve that
    #: keeps the pull starts where it is (the window's drags and turns: ``Posing``), while one
    #: without it settles at the nearest minimum of the set's energy
    anchor: tuple[np.ndarray, float] | None = None
    #: per camera, the sigma (px) of the clicks without one of their own in the energy
    #: the search ranked by (:mod:`core.solve.click_sigma`); None: their own
    search_sigma_px: dict[str, float] | None = None

    @property
    def lowest(self) -> SolveResult:
        """The lowest-energy minimum behind this pose: :attr:`minimum`, or itself."""
        return self if self.minimum is None else self.minimum

    @property
    def minimum_energy(self) -> float:
        """The energy of the lowest minimum behind this pose (its own for a minimum)."""
        return self.lowest.energy

    def character(self, ch: Character) -> Character:
        """The character the pose is for (``ch`` scaled by :attr:`proportions`)."""
        return ch if self.proportions is None else scaled_character(ch, self.proportions)

    def to_dict(self, ch: Character | None = None) -> dict:
        d = {
            "pose": [float(v) for v in self.x],
            "energy": self.energy,
            "energies": self.energies,
            "iterations": self.iterations,
            "seconds": self.seconds,
            "converged": self.converged,
            "reason": self.reason,
            "start": self.start,
            "time_limited": self.time_limited,
        }
        if self.minimum is not None:
            d["minimum_energy"] = self.minimum.energy
        if self.search_sigma_px is not None:
            d["search_sigma_px"] = dict(self.search_sigma_px)
        if self.proportions is not None:
            d["proportions"] = self.proportions.to_dict()
        if self.warnings:
            d["warnings"] = list(self.warnings)
        if ch is not None:
            P = K.joint_positions(self.character(ch), self.x)
            d["pose_layout"] = ["tx", "ty", "tz", "rx", "ry", "rz"] + ch.coord_names
            d["joints"] = {n: [float(v) for v in p] for n, p in zip(ch.names, P, strict=True)}
        if self.hypotheses:
            d["hypotheses"] = [h.to_dict(ch) for h in self.hypotheses]
        return d


def _the_photo_camera(cset: ConstraintSet) -> PinholeCamera | None:
    """The one camera the set's enabled 2D constraints use (None: none, or several)."""
    names = {c.camera for c in cset.enabled() if c.screen and c.camera}
    return cset.cameras[names.pop()] if len(names) == 1 else None


def _with_proportions(cset: ConstraintSet, p: Proportions) -> ConstraintSet:
    out = cset.copy()
    out.set_proportions(p)
    return out


def _on_figure_of(cset: ConstraintSet, h: SolveResult) -> ConstraintSet:
    """``cset`` for the figure minimum ``h`` was found on (its fitted proportions, the
    set's own Fit flag): a copy, or ``cset`` itself when there is nothing to change."""
    if h.proportions is None or cset.proportions is None:
        return cset
    return _with_proportions(cset, h.proportions.with_fit(cset.proportions.fit))


class _Param:
    """x = full pose vector directly, or (t, r, z) with q = mean + B z (subspace priors);
    with a scale ``fit`` block, y = (x, log-scales) (full pose vectors only)."""

    def __init__(
        self,
        ch: Character,
        subspace: tuple[np.ndarray, np.ndarray] | None,
        fit: ScaleFit | None = None,
    ):
        self.ch = ch
        self.subspace = subspace
        self.fit = fit if subspace is None else None
        if subspace is None:
            self.n = ch.n_pose + (fit.n if self.fit is not None else 0)
        else:
            self.mean, self.B = subspace
            self.n = 6 + self.B.shape[1]

    def to_full(self, y: np.ndarray) -> np.ndarray:
        if self.subspace is None:
            return y if self.fit is None else y[: self.ch.n_pose]
        return np.concatenate([y[:6], self.mean + self.B @ y[6:]])

    def from_full(self, x: np.ndarray) -> np.ndarray:
        if self.subspace is None:
            return x.copy() if self.fit is None else np.concatenate([x, self.fit.z0])
        return np.concatenate([x[:6], self.B.T @ (x[6:] - self.mean)])

    def residuals(self, pb: Problem, y: np.ndarray, jac: bool):
        """The problem's residuals at y; with a scale block, also the proportion
        prior's rows (their squares sum to its energy)."""
        if self.fit is None:
            return pb.residuals(self.to_full(y), jac)
        n = self.ch.n_pose
        z = y[n:]
        r, J = pb.residuals(y[:n], jac, self.fit, z)
        rz, Jz = self.fit.residuals(z)
        r = np.concatenate([r, rz])
        if jac:
            J = np.vstack([J, np.hstack([np.zeros((len(rz), n)), Jz])])
        return r, J

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.concatenate([np.full(6, -np.inf), self.ch.lower])
        hi = np.concatenate([np.full(6, np.inf), self.ch.upper])
        if self.fit is not None:
            lo, hi = np.concatenate([lo, self.fit.lower]), np.concatenate([hi, self.fit.upper])
        return lo, hi

    def chain(self, Jx: np.ndarray) -> np.ndarray:
        if self.subspace is None:
            return Jx
        return np.concatenate([Jx[:, :6], Jx[:, 6:] @ self.B], axis=1)


# --- the solver ----------------------------------------------------------------------


class Solver:
    """MAP solver for one character and one prior (None: plain IK, no prior term).

    ``options.max_seconds`` caps a whole :meth:`solve` (every start, the depth-flip
    search, the proportions fit): each loop checks one deadline, so a solve returns
    within the cap plus one LM iteration."""

    #: perf_counter() at which the running solve must stop (None: no solve running)
    _deadline: float | None = None

    def __init__(self, ch: Character, prior: Any = None, options: SolveOptions | None = None):
        self.ch = ch
        self.prior = prior
        self.options = options or SolveOptions()
        self._notes: list[str] = []  # the running solve's numerical warnings
        self._problem: Problem | None = None
        self._problem_ref: weakref.ref | None = None
        self._problem_version = -1
        _compile_kernels(ch)  # JIT compilation must not count against a solve's time cap

    # -- energy pieces -------------------------------------------------------------------
    def problem(self, cset: ConstraintSet) -> Problem:
        # the same live set at the same version (id() alone is reused once a set is freed)
        same = self._problem_ref is not None and self._problem_ref() is cset
        if self._problem is None or not same or self._problem_version != cset.version:
            cons = cset.enabled()
            extra = scene_terms(self.options, cset.cameras, cons)
            self._problem = Problem.compile(
                self.ch, cons, cset.cameras, extra, derived=cset.derived_ids
            )
            self._problem_ref = weakref.ref(cset)
            self._problem_version = cset.version
        return self._problem

    @property
    def prior_layout(self) -> str:
        if self.prior is None:
            return "q"
        return layout_for(self.ch, int(self.prior.n_features_in_))

    @property
    def has_density(self) -> bool:
        """False for no prior and for the subspace-only PCA baseline."""
        return self.prior is not None and getattr(self.prior, "kind", "") not in ZERO_ENERGY

    def prior_energy(self, x: np.ndarray) -> float:
        """E_prior at full pose x (0 without a density)."""
        if not self.has_density:
            return 0.0
        layout = self.prior_layout
        f = x[6:] if layout == "q" else features_and_jacobian(x, layout)[0]
        return float(self.prior.energy(f))

    def _prior_grad_hess(self, x: np.ndarray):
        """E_prior, its gradient (6+D,) and Gauss-Newton Hessian (6+D, 6+D) at x."""
        n = self.ch.n_pose
        layout = self.prior_layout
        if layout == "q":
            E, g, H = self.prior.energy_grad_hess(x[6:])
            G = np.zeros(n)
            G[6:] = g
            HH = np.zeros((n, n))
            HH[6:, 6:] = H
            return E, G, HH
        f, Jf = features_and_jacobian(x, layout)
        E, g, H = self.prior.energy_grad_hess(f)
        return E, Jf.T @ g, Jf.T @ H @ Jf

    def energy(
        self, cset: ConstraintSet, x: np.ndarray, proportions: Proportions | None = None
    ) -> tuple[float, dict[str, float]]:
        """Total energy and its terms (per constraint kind, 'prior' and, when the set
        fits proportions, 'proportions') at pose x of the figure with ``proportions``
        (default: the set's, else this solver's character)."""
        p = proportions if proportions is not None else cset.proportions
        sub = self._solver_for(p)
        if sub is not self:
            return sub.energy(cset, x, p)
        pb = self.problem(cset)
        terms = pb.energies(x)
        terms["prior"] = cset.prior_weight * self.prior_energy(x)
        if p is not None and p.fit:
            terms["proportions"] = prior_energy(p)
        return float(sum(terms.values())), terms

    # -- proportions ---------------------------------------------------------------------
    def _solver_for(self, p: Proportions | None) -> Solver:
        """The solver of the figure with proportions ``p``: this one when ``p`` is None
        or this character's own, else one on the scaled character (cached, sharing
        this solver's prior and options)."""
        if p is None or proportions_of(self.ch).key() == p.key():
            return self
        ch = scaled_character(self.ch, p)
        if ch is self.ch:  # scales within rounding of 1: the standard figure, this one
            return self
        subs = self.__dict__.setdefault("_scaled", {})
        sub = subs.get(p.key())
        if sub is None or sub.ch is not ch:
            if len(subs) >= 8:
                subs.pop(next(iter(subs)))
            sub = subs[p.key()] = Solver(ch, self.prior, self.options)
        sub.options = self.options
        return sub

    def _fit_block(self, cset: ConstraintSet) -> ScaleFit | None:
        """The scale variables when the set asks for Fit proportions and the options
        allow it (the bounded LM on full pose vectors only)."""
        p = self._figure_proportions(cset)
        if p is None or not p.fit or not self.options.fit_proportions:
            return None
        if self.options.backend != "lm" or getattr(self.prior, "subspace_", None) is not None:
            return None
        return scale_fit(self.ch, p)

    def _figure_proportions(self, cset: ConstraintSet) -> Proportions | None:
        """The set's proportions (preset, flags) with this solver's scales: the figure a
        pose found here is for."""
        p = cset.proportions
        mine = proportions_of(self.ch)
        if p is None or p.key() == mine.key():
            return p
        return Proportions(p.preset, mine.scales, p.fit, p.tie_sides)

    def _fitted(
        self, pb: Problem, cset: ConstraintSet, res: SolveResult, fit: ScaleFit, loose=False
    ):
        """Refine the pose(s) found with fixed proportions together with the scales: the
        first to ``tol_energy``, the alternatives (and all with ``loose``) to the search's
        ``search_tol_energy``."""
        param = _Param(self.ch, None, fit)
        hyps = res.hypotheses or [res]
        srch = self._searcher()
        out = sorted(
            (
                (srch if loose or i else self)._refine(pb, cset, param, h.x, h.start)
                for i, h in enumerate(hyps)
            ),
            key=lambda r: r.energy,
        )
        limited = res.time_limited or any(r.reason == "time limit" for r in out)
        return replace(out[0], hypotheses=out if res.hypotheses else [], time_limited=limited)

    def _with(self, **changes) -> Solver:
        """This solver with some options changed (the same running solve)."""
        other = copy.copy(self)
        other.options = replace(self.options, **changes)
        return other

    def _capped(self, iterations: int) -> Solver:
        """This solver with its own LM iteration cap (and the search's tolerance)."""
        return self._searcher()._with(max_iterations=min(iterations, self.options.max_iterations))

    def _searcher(self) -> Solver:
        """This solver with the search's looser convergence test (``search_tol_energy``):
        the refines that only compare starts and flips; the poses kept are polished."""
        tol = max(self.options.tol_energy, self.options.search_tol_energy)
        if tol == self.options.tol_energy or not self.has_density:
            return self  # (without a prior the minima are flat valleys: a loose stop moves them)
        return self._with(tol_energy=tol)

    def _polish(self, pb: Problem, cset: ConstraintSet, res: SolveResult) -> SolveResult:
        """The search's pose(s) refined to ``tol_energy`` (fixed proportions), unless the
        running solve is past its deadline."""
        if self.options.search_tol_energy <= self.options.tol_energy or not self.has_density:
            return res
        start = time.perf_counter()
        if self._deadline is not None and start > self._deadline:
            return res
        param = _Param(self.ch, getattr(self.prior, "subspace_", None) if self.prior else None)
        hyps = res.hypotheses or [res]
        out = sorted(
            (self._refine(pb, cset, param, h.x, h.start) for h in hyps), key=lambda r: r.energy
        )
        return replace(
            out[0],
            hypotheses=out if res.hypotheses else [],
            time_limited=res.time_limited or any(r.reason == "time limit" for r in out),
            seconds=res.seconds + time.perf_counter() - start,
        )

    # -- the time cap and numerical warnings --------------------------------------------
    def _late(self, t0: float) -> bool:
        """Past the running solve's deadline (else: ``t0 + max_seconds``)."""
        end = self._deadline if self._deadline is not None else t0 + self.options.max_seconds
        return time.perf_counter() > end

    def _note(self, message: str) -> None:
        notes = self.__dict__.setdefault("_notes", [])
        if message not in notes:
            notes.append(message)

    def _share_run(self, other: Solver) -> None:
        """``other`` works for this solve: the same deadline and warnings."""
        other._deadline, other._notes = self._deadline, self.__dict__.setdefault("_notes", [])

    def _nonfinite(self, pb: Problem, cset: ConstraintSet, x: np.ndarray) -> ConstraintError:
        """The error when no start gives a finite energy, naming what is not finite."""
        ids = pb.nonfinite_ids(x)
        names = [cset[i].label if i in cset else i for i in ids]
        if not names and not math.isfinite(self.prior_energy(x)):
            names = ["the prior"]
        what = ", ".join(names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "")
        return ConstraintError(
            f"no finite energy at any start pose (not finite: {what or 'the total energy'}); "
            "a sigma, target or focal length far out of range?"
        )

    # -- public API ------------------------------------------------------------------------
    def solve(
        self,
        cset: ConstraintSet,
        x0: np.ndarray | None = None,
        hypotheses: int = 1,
        starts: Sequence[np.ndarray] | None = None,
    ) -> SolveResult:
        """Best pose for the constraint set. ``x0``: warm start (dragging); ``starts``:
        explicit cold-start poses (default: the prior's component means)."""
        return self._run(cset, x0, hypotheses, starts)

    def _run(self, cset, x0, hypotheses, starts) -> SolveResult:
        sub = self._solver_for(cset.proportions)
        if sub is not self:  # the figure's own proportions
            if self._deadline is None:
                return sub._run(cset, x0, hypotheses, starts)
            self._share_run(sub)  # inside a running solve: its deadline and warnings
            try:
                return sub._run(cset, x0, hypotheses, starts)
            finally:
                sub._deadline = None
        outer = self._deadline is None
        loose = None
        if outer and x0 is None:  # a cold solve
            loose = CS.search_set(cset, self.options)
        if outer:  # not called from inside another solve: this one's cap starts now
            # (less the last 2%: what follows the search, the result's energies and
            # the choice of distinct hypotheses, takes at most that)
            self._deadline = time.perf_counter() + 0.98 * self.options.max_seconds
            self._notes = []
        try:
            if loose is not None and CS.pulled(cset, self.options):
                res = CS.misfit_search(self, cset, loose, hypotheses, starts)
            elif loose is not None:
                res = self._search_loose(cset, loose, hypotheses, starts)
            else:
                res = self._solve_fit(cset, x0, hypotheses, starts)
            if outer and x0 is None and (hypotheses > 1 or res.search_sigma_px):
                res = CS.alternatives_on(self, cset, self._consensus(cset, res))
        finally:
            if outer:
                self._deadline = None
        res.warnings = list(self._notes)
        return res

    def _search_loose(self, cset, loose, hypotheses, starts) -> SolveResult:
        """The search on ``loose`` (the 2D points' sigmas raised), each of its minima then
        refined on ``cset`` itself (a warm solve; with Fit proportions from the minimum's
        own figure), ranked by ``cset``'s energy. Within the running solve's time cap:
        past it, a minimum is kept as found, with ``cset``'s energy."""
        t0 = time.perf_counter()
        end = self._deadline
        if end is not None:  # the search's share of the cap; the rest refines its minima
            self._deadline = t0 + 0.9 * (end - t0)
        try:
            # (for several, two more minima than asked: refined on cset, some of them
            # become the same)
            res = self._run(loose, None, hypotheses + 2 if hypotheses > 1 else 1, starts)
        finally:
            self._deadline = end
        out, limited = [], res.time_limited
        for h in res.hypotheses or [res]:
            if self._late(t0):
                energy, terms = self.energy(cset, h.x, h.proportions)
                out.append(replace(h, energy=energy, energies=terms, hypotheses=[]))
                limited = True
                continue
            r = self._run(_on_figure_of(cset, h), h.x, 1, None)
            out.append(replace(r, start=h.start))
            limited = limited or r.reason == "time limit"
        out = self._distinct(sorted(out, key=lambda r: r.energy), hypotheses)
        return replace(
            out[0],
            hypotheses=out if res.hypotheses else [],
            time_limited=limited,
            seconds=time.perf_counter() - t0,
        )

    def _consensus(self, cset: ConstraintSet, res: SolveResult) -> SolveResult:
        """``res`` with its first hypothesis replaced by the hypotheses' consensus
        (:attr:`SolveOptions.consensus_temperature`): a warm solve from the lowest-energy
        minimum with every joint pulled towards the weighted mean of the hypotheses'
        joints (each similarity-aligned onto the first's: their figures may differ in
        size; with :attr:`SolveOptions.consensus_depth_only`, the mean's depth on the
        minimum's ray), then scored on ``cset`` itself. ``res`` as it is with fewer than
        two hypotheses, no temperature, or past the time cap."""
        temperature, hyps = self.options.consensus_temperature, res.hypotheses or [res]
        t0 = time.perf_counter()  # (one minimum of a misfit search is pulled onto the clicks)
        if res.search_sigma_px and not temperature:  # no consensus: the lowest minimum alone
            hyps, temperature = hyps[:1], 1.0
        if not temperature or len(hyps) < 2 - bool(res.search_sigma_px) or self._late(t0):
            return res
        first = hyps[0]
        P = [K.joint_positions(h.character(self.ch), h.x) for h in hyps]
        E = np.array([h.energy for h in hyps])
        w = np.exp(-(E - E.min()) / temperature)
        w /= w.sum()
        aligned = [P[0]] + [similarity_aligned(p, P[0]) for p in P[1:]]
        mean = sum(wi * p for wi, p in zip(w, aligned, strict=True))
        cam = _the_photo_camera(cset)
        if cam is not None and self.options.consensus_depth_only:
            # along the photo's rays: each joint where the minimum sees it, at the
            # average's depth (the clicks decide the pixels, the minima the depths)
            seen = P[0] @ cam.R.T + cam.t  # camera coordinates
            avg = mean @ cam.R.T + cam.t
            ok = (seen[:, 2] > MIN_DEPTH) & (avg[:, 2] > MIN_DEPTH)
            scale = avg[:, 2] / np.where(ok, seen[:, 2], 1.0)
            on_rays = np.where(ok[:, None], seen * scale[:, None], avg)
            mean = (on_rays - cam.t) @ cam.R
        pull = _on_figure_of(cset, first)
        if pull is cset:
            pull = cset.copy()
        sigma = self.options.consensus_sigma_m
        pull.extend(
            (
                Point3D(point=name, target=tuple(map(float, target)), sigma=sigma)
                for name, target in zip(self.ch.names, mean, strict=True)
            ),
            derived=True,
        )
        r = self._run(pull, first.x, 1, None)
        energy, terms = self.energy(cset, r.x, r.proportions)
        c = replace(
            r,
            energy=energy,
            energies=terms,
            start="consensus",
            hypotheses=[],
            minimum=replace(first, hypotheses=[]),
            warnings=[],
            anchor=(mean.copy(), self.options.consensus_sigma_m),
            search_sigma_px=first.search_sigma_px,
        )
        return replace(
            c,
            hypotheses=[c, *res.hypotheses[1:]] if res.hypotheses else [],
            time_limited=res.time_limited or r.reason == "time limit",
            seconds=res.seconds + time.perf_counter() - t0,
        )

    def _solve_fit(self, cset, x0, hypotheses, starts) -> SolveResult:
        fit = self._fit_block(cset)
        twice = fit is not None and x0 is None and self.options.refit_search
        first = 1 if twice and not self.options.first_pass_flips else hypotheses
        probe = (self.options.probe_iterations, self.options.probe_keep)
        res = self._solve(
            cset, x0, first, starts, probe if first < hypotheses else self._probe(hypotheses)
        )
        if fit is None and (x0 is None or hypotheses > 1):  # (a fit refines them anyway)
            res = self._polish(self.problem(cset), cset, res)
        if fit is not None:
            t0 = time.perf_counter() - res.seconds
            fixed = res  # the first pass' pose on the preset's figure
            res = self._fitted(self.problem(cset), cset, res, fit, loose=first < hypotheses)
            if x0 is None and self.options.refit_search and not self._late(t0):
                # cold: the starts were aligned on the preset's figure; search again on
                # the fitted one (its starts align better), refit, keep the lower energy
                sub = self._solver_for(res.proportions)
                self._share_run(sub)
                try:
                    again = sub._solve(cset, None, hypotheses, starts, sub._probe(hypotheses))
                    again = sub._fitted(sub.problem(cset), cset, again, sub._fit_block(cset))
                finally:
                    if sub is not self:
                        sub._deadline = None
                if again.energy < res.energy:
                    res = replace(again, time_limited=again.time_limited or res.time_limited)
                elif first < hypotheses:  # the first pass' pose, the second's alternatives
                    if not self._late(t0):  # its fit to tol_energy (it was only a guide)
                        res = self._fitted(self.problem(cset), cset, fixed, fit)
                    hyps = self._distinct([res] + (again.hypotheses or [again]), hypotheses)
                    res = replace(res, hypotheses=hyps, time_limited=again.time_limited)
            elif x0 is None and self.options.refit_search:
                res.time_limited = True
            res.seconds = time.perf_counter() - t0
        return res

    def _probe(self, hypotheses: int) -> tuple[int, int] | None:
        """Successive halving of a search for ``hypotheses`` > 1 poses (None: for one)."""
        if hypotheses < 2:
            return None
        return self.options.probe_iterations, self.options.probe_keep_hypotheses

    def _solve(self, cset, x0, hypotheses, starts, probe=None) -> SolveResult:
        """``probe``: (iterations, keep) for successive halving of the cold starts."""
        t0 = time.perf_counter()
        if len(cset.enabled()) == 0:
            raise ConstraintError("the constraint set is empty: add at least one constraint")
        if hypotheses < 1:
            raise ConstraintError(f"hypotheses must be >= 1, got {hypotheses}")
        pb = self.problem(cset)
        if hasattr(self.prior, "prepare"):  # query-time models (LPCA)
            if x0 is not None:
                est = np.asarray(x0, dtype=float)
            else:
                est = self._cold_candidates(pb, cset, starts)[0][1]
            self.prior.prepare(*_query_points(self.ch, cset), est)
        param = _Param(self.ch, getattr(self.prior, "subspace_", None) if self.prior else None)
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float)
            if x0.shape != (self.ch.n_pose,) or not np.all(np.isfinite(x0)):
                raise ConstraintError(f"start pose must be {self.ch.n_pose} finite numbers")
            res = self._refine(pb, cset, param, self._clip(x0), "warm")
            if not math.isfinite(res.energy):
                raise self._nonfinite(pb, cset, res.x)
            limited = res.reason == "time limit"
            if hypotheses > 1:
                hyps, cut = self._hypotheses(pb, cset, param, [res], hypotheses, t0)
                limited = limited or cut
                res = replace(hyps[0], hypotheses=hyps)
            res.seconds = time.perf_counter() - t0
            res.time_limited = limited
            return res
        cands = self._cold_candidates(pb, cset, starts)
        n_refine = (
            max(self.options.candidates, 2 * hypotheses)
            if hypotheses > 1
            else (self.options.candidates)
        )
        results = []
        planned = cands[:n_refine]
        l2 = pb.without_robust() if self.options.robust_from_l2 else None
        tried, cut_short = 0, False
        srch = self._searcher()  # looser convergence; _solve_fit polishes what is kept
        if probe is not None and probe[0] > 0 and len(planned) > probe[1]:
            # successive halving: a few iterations for every start, the lowest go on
            prober = self._capped(probe[0])
            probed = []
            for name, x in planned:
                if tried and self._late(t0):
                    break
                tried += 1
                probed.append(prober._refine(l2 if l2 is not None else pb, cset, param, x, name))
            probed.sort(key=lambda r: _score(r.energy))
            planned = planned[:tried]
            for r in self._distinct(probed, probe[1]):
                if results and self._late(t0):  # (each refine would stop at once)
                    cut_short = True
                    break
                x = r.x
                if l2 is not None:
                    x = srch._refine(l2, cset, param, x, r.start).x
                results.append(srch._refine(pb, cset, param, x, r.start))
        else:
            for name, x in planned:
                if tried and self._late(t0):
                    break
                tried += 1
                if l2 is not None:  # graduated: the least-squares basin first, then robust
                    x = srch._refine(l2, cset, param, x, name).x
                results.append(srch._refine(pb, cset, param, x, name))
        limited = (
            cut_short or tried < len(planned) or any(r.reason == "time limit" for r in results)
        )
        finite = [r for r in results if math.isfinite(r.energy)]
        if not finite:
            raise self._nonfinite(pb, cset, results[0].x)
        results = sorted(finite, key=lambda r: r.energy)
        if hypotheses > 1:
            hyps, cut = self._hypotheses(pb, cset, param, results, hypotheses, t0)
            limited = limited or cut
            best = replace(hyps[0], hypotheses=hyps)
        else:
            best = results[0]
        best.seconds = time.perf_counter() - t0
        best.time_limited = limited
        return best

    # -- starts ---------------------------------------------------------------------------
    def _clip(self, x: np.ndarray) -> np.ndarray:
        x = x.copy()
        if self.options.respect_limits:
            x[6:] = np.clip(x[6:], self.ch.lower, self.ch.upper)
        return x

    def start_poses(self) -> list[tuple[str, np.ndarray]]:
        """Joint coordinates of the cold-start candidates (component means, or the rest)."""
        prior = self.prior
        means = getattr(prior, "means_", None) if prior is not None else None
        if means is None:
            mean = getattr(prior, "mean_", None) if prior is not None else None
            means = np.atleast_2d(mean) if mean is not None else None
        if means is None:
            q = np.zeros(self.ch.n_coords)
            return [("rest", np.clip(q, self.ch.lower, self.ch.upper))]
        D = self.ch.n_coords
        return [
            (f"mean{k}", np.clip(m[:D], self.ch.lower, self.ch.upper)) for k, m in enumerate(means)
        ]

    def _cold_candidates(self, pb, cset, starts) -> list[tuple[str, np.ndarray]]:
        if starts is not None:
            qs = [(f"start{i}", np.asarray(s, dtype=float)) for i, s in enumerate(starts)]
            qs = [(n, s[6:] if s.shape == (self.ch.n_pose,) else s) for n, s in qs]
            if not qs:
                raise ConstraintError("starts: empty (give at least one start pose)")
            for n, q in qs:
                if q.shape != (self.ch.n_coords,) or not np.all(np.isfinite(q)):
                    raise ConstraintError(
                        f"{n}: a start pose must be {self.ch.n_coords} joint coordinates (or "
                        f"{self.ch.n_pose} with the root), all finite"
                    )
        else:
            qs = self.start_poses()
        w = cset.prior_weight
        t0 = time.perf_counter()
        scored = []
        aligner = _RootAligner(self.ch, cset, self._note)
        for name, q in qs:
            x = aligner(np.concatenate([np.zeros(6), q]))
            r, _ = pb.residuals(x, jac=False)
            scored.append((_score(float(r @ r) + w * self.prior_energy(x)), name, x))
        scored.sort(key=lambda c: c[0])
        # root-only Gauss-Newton on all constraints for the most promising ones
        cands = []
        for _, name, x in scored[: self.options.align_candidates]:
            if cands and self._late(t0):
                break
            x = self.align_root(pb, cset, x, closed_form=False)
            r, _ = pb.residuals(x, jac=False)
            cands.append((_score(float(r @ r) + w * self.prior_energy(x)), name, x))
        cands.sort(key=lambda c: c[0])
        return [(n, x) for _, n, x in cands] + [(n, x) for _, n, x in scored[len(cands) :]]

    def align_root(
        self, pb: Problem, cset: ConstraintSet, x: np.ndarray, closed_form: bool = True
    ) -> np.ndarray:
        """Root translation/orientation that best fits the constraints for fixed q:
        closed form first (PnP on 2D points, Kabsch on 3D points), then a few root-only
        Gauss-Newton steps on all constraints."""
        x = x.copy()
        if closed_form:
            x = _RootAligner(self.ch, cset, self._note)(x)
        for _ in range(self.options.root_align_iterations):
            r, J = pb.residuals(x)
            if r.size == 0 or not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
                break
            Jr = J[:, :6]
            H = Jr.T @ Jr + 1e-6 * np.eye(6)
            try:
                step = -np.linalg.solve(H, Jr.T @ r)
            except NUMERICAL_ERRORS as exc:
                self._note(
                    f"root alignment: the normal equations are singular ({exc}); the root "
                    "stays where the closed-form alignment put it"
                )
                break
            if not np.all(np.isfinite(step)):
                break
            x_new = x.copy()
            x_new[:6] += step
            r2, _ = pb.residuals(x_new, jac=False)
            if r2 @ r2 < r @ r:
                x = x_new
            else:
                break
        return x

    # -- refinement -------------------------------------------------------------------
    def _refine(self, pb, cset, param, x0, start) -> SolveResult:
        if self.options.backend == "scipy":
            return self._scipy(pb, cset, param, x0, start)
        return self._lm(pb, cset, param, x0, start)

    def _scipy(self, pb, cset, param, x0, start) -> SolveResult:
        """The same energy through scipy.optimize.least_squares (trf, bounds): residuals
        [r; sqrt(w (E_prior - c))] with c the prior's lower bound, so that the sum of
        squares is the energy minus the constant w c."""
        from scipy.optimize import least_squares

        t0 = time.perf_counter()
        w = cset.prior_weight
        use_prior = self.has_density and w > 0
        c = float(getattr(self.prior, "energy_lower_bound_", 0.0)) if use_prior else 0.0
        bounded = self.options.respect_limits and param.subspace is None
        n = param.n
        lo = np.concatenate([np.full(6, -np.inf), self.ch.lower]) if bounded else -np.inf
        hi = np.concatenate([np.full(6, np.inf), self.ch.upper]) if bounded else np.inf
        cache: dict = {}

        def parts(y):
            key = y.tobytes()
            if key not in cache:
                cache.clear()
                x = param.to_full(y)
                r, Jx = pb.residuals(x)
                J = param.chain(Jx)
                if use_prior:
                    Ep, gp, _ = self._prior_grad_hess(x)
                    s = math.sqrt(max(w * (Ep - c), 1e-300))
                    g = (
                        gp
                        if param.subspace is None
                        else np.concatenate([gp[:6], param.B.T @ gp[6:]])
                    )
                    r = np.concatenate([r, [s]])
                    J = np.vstack([J, (w * g / (2.0 * s))[None]])
                cache[key] = (r, J)
            return cache[key]

        y0 = param.from_full(x0)
        if bounded:
            y0 = np.clip(y0, lo + 1e-12, hi - 1e-12)
        try:
            sol = least_squares(
                lambda y: parts(y)[0],
                y0,
                jac=lambda y: parts(y)[1],
                bounds=(lo, hi),
                method="trf",
                x_scale="jac",
                max_nfev=self.options.max_iterations,
                ftol=1e-10,
                xtol=1e-10,
                gtol=1e-10,
            )
        except (ValueError, *NUMERICAL_ERRORS) as exc:  # non-finite residuals, singular
            self._note(f"scipy's least_squares failed ({exc}); the start pose is returned")
            return self._result(pb, cset, param, y0, 0, t0, False, "numerical failure", start)
        del n
        return self._result(
            pb, cset, param, sol.x, int(sol.nfev), t0, sol.status > 0, sol.message, start
        )

    # -- Levenberg-Marquardt ------------------------------------------------------------
    def _lm(self, pb: Problem, cset: ConstraintSet, param: _Param, x0: np.ndarray, start: str):
        opt = self.options
        t0 = time.perf_counter()
        w = cset.prior_weight
        use_prior = self.has_density and w > 0
        n = param.n
        bounded = opt.respect_limits and param.subspace is None
        lo, hi = param.bounds() if bounded else (None, None)

        def evaluate(y, order):
            x = param.to_full(y)
            r, Jx = param.residuals(pb, y, order > 0)
            E = float(r @ r)
            if order == 0:
                if use_prior:
                    E += w * self.prior_energy(x)
                return E
            J = param.chain(Jx)
            g = 2.0 * (J.T @ r)
            H = 2.0 * (J.T @ J)
            if use_prior:
                Ep, gp, Hp = self._prior_grad_hess(x)
                E += w * float(Ep)
                if param.subspace is None:  # (a scale block has no pose prior terms)
                    g[: len(gp)] += w * gp
                    H[: len(gp), : len(gp)] += w * Hp
                else:
                    g6 = np.concatenate([gp[:6], param.B.T @ gp[6:]])
                    Hs = np.empty((param.n, param.n))
                    Hs[:6, :6] = Hp[:6, :6]
                    Hs[:6, 6:] = Hp[:6, 6:] @ param.B
                    Hs[6:, :6] = Hs[:6, 6:].T
                    Hs[6:, 6:] = param.B.T @ Hp[6:, 6:] @ param.B
                    g += w * g6
                    H += w * Hs
            return E, g, H

        def second_order(y):
            """E, g, H at y, or None where they are not finite (noted)."""
            try:
                with np.errstate(all="ignore"):  # checked for finite values below
                    E, g, H = evaluate(y, 2)
            except NUMERICAL_ERRORS as exc:
                self._note(f"the energy's derivatives failed ({type(exc).__name__}: {exc})")
                return None
            if not (math.isfinite(E) and np.all(np.isfinite(g)) and np.all(np.isfinite(H))):
                self._note(
                    "the energy's gradient or curvature is not finite (a sigma, target or "
                    "focal length far out of range?); the search stopped at its best finite pose"
                )
                return None
            return E, g, H

        def energy_at(y):
            try:
                with np.errstate(all="ignore"):  # a non-finite energy rejects the step
                    return evaluate(y, 0)
            except NUMERICAL_ERRORS:
                return math.nan

        def trial(y):
            """E at a trial point and, when all finite, its derivatives too (most trial
            steps are accepted, and the next iteration needs them there); where they
            fail, the energy alone decides (and second_order notes the failure)."""
            try:
                with np.errstate(all="ignore"):
                    out = evaluate(y, 2)
            except NUMERICAL_ERRORS:
                return energy_at(y), None
            E, g, H = out
            if math.isfinite(E) and np.all(np.isfinite(g)) and np.all(np.isfinite(H)):
                return E, out
            return energy_at(y), None

        limit = t0 + opt.max_seconds  # this refine's cap, within the whole solve's
        if self._deadline is not None:
            limit = min(limit, self._deadline)
        y = param.from_full(x0)
        if bounded:
            y = np.clip(y, lo, hi)
        lam = 1e-4
        nu = 2.0
        it = 0
        reason = "max_iterations"
        converged = False
        first = second_order(y)
        if first is None:  # the result's energy says whether the start is usable
            return self._result(
                pb, cset, param, y, 0, t0, False, "numerical failure at start", start
            )
        E, g, H = first
        t_iter = 0.0  # the last iteration's duration: one more must fit before the cap
        while it < opt.max_iterations:
            it += 1
            t_start = time.perf_counter()
            if t_start + t_iter > limit:
                reason = "time limit"
                break
            free = np.ones(n, dtype=bool)
            if bounded:
                at_lo = (y <= lo + 1e-12) & (g > 0)
                at_hi = (y >= hi - 1e-12) & (g < 0)
                free = ~(at_lo | at_hi)
            gf = g[free]
            if np.max(np.abs(gf), initial=0.0) < 1e-10:
                reason, converged = "gradient", True
                break
            all_free = bool(free.all())
            Hf = H if all_free else H[np.ix_(free, free)]
            timed_out = False
            diag = np.diag(Hf).copy()
            diag = np.maximum(diag, 1e-9 * max(1.0, float(diag.max(initial=1.0))))
            accepted = singular = False
            while True:
                A = Hf.copy()
                A.flat[:: len(diag) + 1] += lam * diag
                try:
                    C, info = _potrf(A, lower=False, clean=False)
                    if info != 0:
                        raise np.linalg.LinAlgError(
                            "the damped normal matrix is not positive definite"
                        )
                    df, _ = _potrs(C, gf, lower=False)
                    df = -df
                    singular = False
                except NUMERICAL_ERRORS:
                    singular = True
                    lam *= 10.0
                    if lam > 1e12:
                        break
                    continue
                if all_free:
                    step = df
                else:
                    step = np.zeros(n)
                    step[free] = df
                y_new = y + step
                if bounded:
                    y_new = np.clip(y_new, lo, hi)
                    step = y_new - y
                pred = -(g @ step) - 0.5 * step @ (H @ step)
                E_new, derivs = trial(y_new)
                if math.isfinite(E_new) and E_new < E:
                    rho = (E - E_new) / pred if pred > 0 else 0.0
                    lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                    nu = 2.0
                    accepted = True
                    break
                lam *= nu
                nu *= 2.0
                if time.perf_counter() > limit:
                    timed_out = True
                    break
                if lam > 1e12:
                    break
            if not accepted:
                if timed_out:
                    reason = "time limit"
                elif singular:
                    reason = "singular normal equations"
                    self._note(
                        "the normal equations stayed singular under any damping; the search "
                        "stopped at its best finite pose"
                    )
                else:
                    reason, converged = "no further decrease", True
                break
            dE = E - E_new
            small_step = np.linalg.norm(step) < opt.tol_step * (1.0 + np.linalg.norm(y))
            y = y_new
            E_old = E
            nxt = derivs if derivs is not None else second_order(y)
            if nxt is None:  # y has the finite energy E_new: the best pose so far
                reason = "numerical failure"
                break
            E, g, H = nxt
            t_iter = time.perf_counter() - t_start
            if dE <= opt.tol_energy * max(1.0, abs(E_old)) or small_step:
                reason, converged = "converged", True
                break
        return self._result(pb, cset, param, y, it, t0, converged, reason, start)

    def _result(self, pb, cset, param, y, it, t0, converged, reason, start) -> SolveResult:
        x = param.to_full(y)
        p = self._figure_proportions(cset)
        if param.fit is not None:  # the pose on the fitted figure
            p = param.fit.proportions_at(y[self.ch.n_pose :])
        E, terms = self.energy(cset, x, p)
        return SolveResult(
            proportions=p,
            x=x,
            energy=E,
            energies=terms,
            iterations=it,
            seconds=time.perf_counter() - t0,
            converged=converged,
            reason=reason,
            start=start,
        )

    # -- hypotheses -----------------------------------------------------------------------
    def _hypotheses(self, pb, cset, param, results, n, t0) -> tuple[list[SolveResult], bool]:
        """Distinct local minima, best first (refined starts plus depth-flipped limbs),
        and whether the time cap stopped the flip search early."""
        pool = list(results)
        cut = False
        best = min(pool, key=lambda r: r.energy)
        puller = self._capped(self.options.flip_pull_iterations)
        fp = self.options.flip_probe_iterations
        searcher = self._searcher()
        releaser = self._capped(fp) if fp > 0 else searcher
        flips: list[SolveResult] = []
        for name, targets in depth_flip_targets(self.ch, cset, best.x):
            if self._late(t0):
                cut = True
                break
            # pull the limb to its mirrored place (user constraints + guides), let go
            if not all(np.all(np.abs(p) <= MAX_COORDINATE) for p in targets.values()):
                continue  # a limb out of any valid range (a far 3D target)
            gpb = pb.with_guides(targets, 0.01)
            pulled = puller._refine(gpb, cset, param, best.x, name)
            flips.append(releaser._refine(pb, cset, param, pulled.x, name))
        if fp > 0:  # prune the flips far above the best, refine the rest
            flips = sorted(flips, key=lambda r: _score(r.energy))[: self.options.flip_keep]
            flips = [searcher._refine(pb, cset, param, r.x, r.start) for r in flips]
        pool += flips
        pool = sorted((r for r in pool if math.isfinite(r.energy)), key=lambda r: r.energy)
        return self._distinct(pool, n), cut

    def _distinct(self, results: list[SolveResult], n: int) -> list[SolveResult]:
        """The first ``n`` of ``results`` (in their order) that are distinct poses: each
        more than ``distinct_mpjpe`` from every one chosen before it."""
        chosen: list[SolveResult] = []
        Ps = []
        for r in results:
            P = K.joint_positions(self.ch, r.x)
            if all(
                np.mean(np.linalg.norm(P - Q, axis=1)) > self.options.distinct_mpjpe for Q in Ps
            ):
                chosen.append(r)
                Ps.append(P)
            if len(chosen) == n:
                break
        return chosen


def _score(energy: float) -> float:
    """A start's energy for sorting: a non-finite one sorts last."""
    return energy if math.isfinite(energy) else math.inf


_COMPILED = False


def _compile_kernels(ch: Character) -> None:
    """Run FK and the point Jacobian once per process, so numba's compilation (or the
    loading of its cache) happens before any solve starts its clock."""
    global _COMPILED
    if _COMPILED:
        return
    import cv2  # noqa: F401  (the root aligner's PnP: its first import takes ~0.1 s)

    x = ch.neutral_pose()
    K.joint_positions(ch, x)
    K.point_jacobian(ch, x, K.compile_points(ch, [ch.names[0]]))
    _SK.warm_up()
    _COMPILED = True


# --- root alignment in closed form -------------------------------------------------------


class _RootAligner:
    """Root from point constraints in closed form, compiled once per constraint set:
    PnP (SQPnP) when >= 4 2D points share a camera, Kabsch when >= 3 3D points,
    otherwise the pelvis 4 m in front of the camera of the first 2D constraint."""

    def __init__(self, ch: Character, cset: ConstraintSet, note=None):
        self.ch = ch
        self.note = note or (lambda message: None)
        cons = cset.enabled()
        p3 = [c for c in cons if isinstance(c, (Point3D, Fixed))]
        p2: dict[str, list[Point2D]] = {}
        for c in cons:
            if isinstance(c, Point2D):
                p2.setdefault(c.camera, []).append(c)
        self.mode = "none"
        if len(p3) >= 3:
            self.mode = "kabsch"
            self.pts = K.compile_points(ch, [resolve_point(ch, c.point, c.label) for c in p3])
            self.B = np.array([c.target for c in p3], dtype=float)
            return
        cam_name, cs2 = max(p2.items(), key=lambda kv: len(kv[1]), default=(None, []))
        if len(cs2) >= 4:
            self.mode = "pnp"
            self.cam_name = cam_name
            self.cam = cset.cameras[cam_name]
            self.pts = K.compile_points(ch, [resolve_point(ch, c.point, c.label) for c in cs2])
            self.B = np.array([c.target for c in cs2], dtype=np.float64)
        if p2:
            cam = cset.cameras[next(iter(p2))]
            tgt = np.mean([c.target for c in next(iter(p2.values()))], axis=0)
            o, d = cam.backproject(tgt)
            self.fallback = o + d * 4.0
        else:
            self.fallback = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        import cv2

        from core.geometry.rotations import matrix_to_rotvec

        x = x.copy()
        x[:6] = 0.0
        if self.mode == "kabsch":
            A = K.point_positions(self.ch, x, self.pts)
            ca, cb = A.mean(0), self.B.mean(0)
            try:
                U, _, Vt = np.linalg.svd((A - ca).T @ (self.B - cb))
            except NUMERICAL_ERRORS as exc:
                self.note(
                    f"the root could not be aligned to the {len(self.B)} 3D points ({exc}); "
                    "the search started from the origin"
                )
                return x
            d = np.sign(np.linalg.det(Vt.T @ U.T))
            R = Vt.T @ np.diag([1, 1, d]) @ U.T
            x[3:6] = matrix_to_rotvec(R)
            x[:3] = cb - R @ ca
            return x
        if self.mode == "pnp":
            cam = self.cam
            A = K.point_positions(self.ch, x, self.pts)  # body points, root at the origin
            try:
                ok, rvec, tvec = cv2.solvePnP(A, self.B, cam.K, None, flags=cv2.SOLVEPNP_SQPNP)
            except cv2.error as exc:  # e.g. all the clicks at one pixel (no spread)
                self.mode = "none"  # the same points fail for every start: try once
                why = getattr(exc, "err", "") or str(exc).strip().splitlines()[-1]
                self.note(
                    f"camera {self.cam_name!r}: PnP could not place the body from its "
                    f"{len(self.B)} 2D points (OpenCV: {why}; the points are at one place "
                    "in the image?); the search started with the body in front of the camera"
                )
                ok = False
            if ok and np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec)):
                Rc = cv2.Rodrigues(rvec.reshape(3, 1))[0]  # body -> camera
                tc = tvec.reshape(3)
                if (Rc @ A.T + tc[:, None])[2].min() > 0:
                    # world = cam.R^T (camera - cam.t)
                    x[3:6] = matrix_to_rotvec(cam.R.T @ Rc)
                    x[:3] = cam.R.T @ (tc - cam.t)
                    return x
        if self.fallback is not None:
            x[:3] = self.fallback
        return x


def depth_flip_targets(ch: Character, cset: ConstraintSet, x: np.ndarray):
    """Mirror-in-depth variants of each limb: yields (name, {joint: world target}).

    Under weak perspective a bone keeps its projection when its depth offset along
    the camera axis changes sign. For each limb (upper bone, lower bone) every
    non-trivial combination of flipped bones gives the limb's middle and tip joints
    new 3D positions; the caller pulls the pose there, then lets go.
    """
    from core.body.skeleton import LIMBS

    cams = [cset.cameras[c.camera] for c in cset.enabled() if c.screen and c.camera]
    if not cams:
        return
    view = cams[0].R[2]  # world direction of the optical axis
    P = K.joint_positions(ch, x)
    for limb, (a, b, c) in LIMBS.items():
        pa, pb, pc = (P[ch.joint_index(n)] for n in (a, b, c))
        d1, d2 = pb - pa, pc - pb
        for f1, f2, tag in ((True, True, "whole"), (True, False, "upper"), (False, True, "lower")):
            e1 = d1 - 2 * (d1 @ view) * view if f1 else d1
            e2 = d2 - 2 * (d2 @ view) * view if f2 else d2
            if np.linalg.norm(e1 - d1) + np.linalg.norm(e2 - d2) < 0.05:
                continue  # the limb lies in the image plane: nothing to flip
            yield f"flip-{limb}-{tag}", {b: pa + e1, c: pa + e1 + e2}


def _query_points(ch, cset) -> tuple[list, list]:
    """The body points a query-time prior (LPCA) matches on, with each one's 3D target
    where its constraint gives one (a 3D point), else None."""
    pts, targets = [], []
    for c in cset.enabled():
        for spec in c.points():
            pts.append(resolve_point(ch, spec, c.label))
            targets.append(c.target if isinstance(c, Point3D) else None)
    return pts, targets
