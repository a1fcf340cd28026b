"""Where a search starts: the prior's component means (the paper's initialisation), each
with its root aligned to the constraints (PnP for 2D points, Kabsch for 3D, then a few
root-only Gauss-Newton steps), and the depth-flipped limbs of a minimum (a limb
pointing towards instead of away from the camera gives the same 2D clicks)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import LIMBS, Character
from core.errors import ConstraintError
from core.solve.constraints import ConstraintSet, Fixed, Point2D, Point3D, resolve_point
from core.solve.problem import Problem
from core.solve.run import NUMERICAL_ERRORS, RunContext
from core.solve.scene import photo_camera

if TYPE_CHECKING:
    from core.solve.figure import Figure

Warn = Callable[[str], None]


def _no_warning(message: str) -> None:
    pass


def energy_key(energy: float) -> float:
    """An energy for sorting: a non-finite one sorts last."""
    return energy if math.isfinite(energy) else math.inf


def start_poses(ch: Character, prior: Any) -> list[tuple[str, np.ndarray]]:
    """Joint coordinates of the cold-start candidates: the prior's component means (or
    its mean), else the rest pose; within the joint limits."""
    means = getattr(prior, "means_", None) if prior is not None else None
    if means is None:
        mean = getattr(prior, "mean_", None) if prior is not None else None
        means = np.atleast_2d(mean) if mean is not None else None
    if means is None:
        q = np.zeros(ch.n_coords)
        return [("rest", np.clip(q, ch.lower, ch.upper))]
    D = ch.n_coords
    return [(f"mean{k}", np.clip(m[:D], ch.lower, ch.upper)) for k, m in enumerate(means)]


def cold_starts(
    fig: Figure,
    pb: Problem,
    cset: ConstraintSet,
    starts: Sequence[np.ndarray] | None,
    ctx: RunContext,
) -> list[tuple[str, np.ndarray]]:
    """The cold starts (``starts``, or :func:`start_poses`) with their roots aligned,
    lowest energy first: each placed in closed form, the ``align_candidates`` lowest
    then refined by root-only Gauss-Newton (as long as the deadline allows)."""
    ch = fig.ch
    if starts is not None:
        qs = [(f"start{i}", np.asarray(s, dtype=float)) for i, s in enumerate(starts)]
        qs = [(n, s[6:] if s.shape == (ch.n_pose,) else s) for n, s in qs]
        if not qs:
            raise ConstraintError("starts: empty (give at least one start pose)")
        for n, q in qs:
            if q.shape != (ch.n_coords,) or not np.all(np.isfinite(q)):
                raise ConstraintError(
                    f"{n}: a start pose must be {ch.n_coords} joint coordinates (or "
                    f"{ch.n_pose} with the root), all finite"
                )
    else:
        qs = start_poses(ch, fig.prior.model)
    w = cset.prior_weight
    scored = []
    aligner = RootAligner(ch, cset, ctx.warn)
    for name, q in qs:
        x = aligner(np.concatenate([np.zeros(6), q]))
        r, _ = pb.residuals(x, jac=False)
        scored.append((energy_key(float(r @ r) + w * fig.prior.energy(x)), name, x))
    scored.sort(key=lambda c: c[0])
    # root-only Gauss-Newton on all constraints for the most promising ones
    opt = ctx.options
    cands = []
    for _, name, x in scored[: opt.align_candidates]:
        if cands and ctx.late():
            break
        x = align_root(ch, pb, cset, x, opt.root_align_iterations, ctx.warn, closed_form=False)
        r, _ = pb.residuals(x, jac=False)
        cands.append((energy_key(float(r @ r) + w * fig.prior.energy(x)), name, x))
    cands.sort(key=lambda c: c[0])
    return [(n, x) for _, n, x in cands] + [(n, x) for _, n, x in scored[len(cands) :]]


def align_root(
    ch: Character,
    pb: Problem,
    cset: ConstraintSet,
    x: np.ndarray,
    iterations: int,
    warn: Warn = _no_warning,
    closed_form: bool = True,
) -> np.ndarray:
    """Root translation/orientation that best fits the constraints for fixed q:
    closed form first (:class:`RootAligner`), then up to ``iterations`` root-only
    Gauss-Newton steps on all constraints."""
    x = x.copy()
    if closed_form:
        x = RootAligner(ch, cset, warn)(x)
    for _ in range(iterations):
        r, J = pb.residuals(x)
        if r.size == 0 or not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
            break
        Jr = J[:, :6]
        H = Jr.T @ Jr + 1e-6 * np.eye(6)
        try:
            step = -np.linalg.solve(H, Jr.T @ r)
        except NUMERICAL_ERRORS as exc:
            warn(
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


class RootAligner:
    """Root from point constraints in closed form, compiled once per constraint set:
    PnP (SQPnP) when >= 4 2D points share a camera, Kabsch when >= 3 3D points,
    otherwise the pelvis 4 m in front of the camera of the first 2D constraint."""

    def __init__(self, ch: Character, cset: ConstraintSet, warn: Warn = _no_warning):
        self.ch = ch
        self.warn = warn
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
                self.warn(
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
                self.warn(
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
    the photo camera's axis (:func:`core.solve.scene.photo_camera`) changes sign. For
    each limb (upper bone, lower bone) every non-trivial combination of flipped bones
    gives the limb's middle and tip joints new 3D positions; the caller pulls the pose
    there, then lets go.
    """
    cam = photo_camera(cset.enabled(), cset.cameras)
    if cam is None:
        return
    view = cam.R[2]  # world direction of the optical axis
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


def query_points(ch: Character, cset: ConstraintSet) -> tuple[list, list]:
    """The body points a query-time prior (LPCA) matches on, with each one's 3D target
    where its constraint gives one (a 3D point), else None."""
    pts, targets = [], []
    for c in cset.enabled():
        for spec in c.points():
            pts.append(resolve_point(ch, spec, c.label))
            targets.append(c.target if isinstance(c, Point3D) else None)
    return pts, targets
