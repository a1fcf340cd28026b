"""The scene a photo is taken in: its camera, and the switchable priors on how people
stand in it (upright, both feet on one floor; :class:`core.solve.options.UprightPrior`,
:class:`core.solve.options.GroundPrior`)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np

from core.geometry.camera import PinholeCamera
from core.solve.constraints import Constraint
from core.solve.terms import Term, robust_kernel


def photo_camera(
    cons: Iterable[Constraint], cameras: Mapping[str, PinholeCamera], *, sole: bool = False
) -> PinholeCamera | None:
    """The camera of the photo the constraints pose a figure on: the one most of the
    screen constraints (2D points, distances, orientations, directions) are seen in
    (a tie: the first used); with ``sole``, only when they are all in it. None: no
    screen constraint (or, with ``sole``, several cameras)."""
    used = [c.camera for c in cons if c.screen and c.camera in cameras]
    if not used or (sole and len(set(used)) > 1):
        return None
    return cameras[max(dict.fromkeys(used), key=used.count)]


class UprightTerm(Term):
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


class FeetLevelTerm(Term):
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


def scene_terms(options, cameras: dict, cons) -> list:
    """The switchable scene priors of ``options`` (upright, ground) for a constraint set
    seen by a camera (:func:`photo_camera`): (points, builder) pairs for
    :meth:`core.solve.problem.Problem.compile`."""
    cam = photo_camera(cons, cameras)
    if cam is None:
        return []
    out = []
    if options.upright is not None:
        cfg = options.upright
        out.append(
            (
                [("root", (0.0, 0.0, 0.0)), ("root", (0.0, 1.0, 0.0))],
                lambda idx, cfg=cfg: UprightTerm(cfg, cam, idx[0], idx[1]),
            )
        )
    if options.ground is not None:
        cfg = options.ground
        m = cfg.pitch_mean
        up = cam.R.T @ np.array([0.0, -math.sqrt(1.0 - m * m), m])
        out.append(
            (
                [("lfoot", (0.0, 0.0, 0.0)), ("rfoot", (0.0, 0.0, 0.0))],
                lambda idx, cfg=cfg, up=up: FeetLevelTerm(cfg, up, idx[0], idx[1]),
            )
        )
    return out
