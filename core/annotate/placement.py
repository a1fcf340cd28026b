"""Where the figure stands while the clicks do not pin it down yet.

With fewer clicks than :func:`core.annotate.clicks.determined` asks for, much of the
figure's placement is free: its depth (twice as near looks twice as large), its tilt,
and with Fit proportions its size. A solve then met one to three clicks at random
places by bringing the figure up to the camera or laying it along the camera's axis:
its height 2.4 times the photo's on one click, 10^5 times on three, and tilted up to
133 degrees from upright (8 photos of 960x1280, 0-3 joints dragged to random places).
So until the clicks pin it down, the warm solves of a photo hold (:func:`held`):

* its **depth**: the root's distance from the camera stays where it is, within
  :data:`DEPTH_RANGE` of the standing figure's (a stick of :data:`STICK_M` standing on
  the pelvis keeps its length in the photo, a ``distance2d`` on two points of the root's
  frame: the figure slides across the photo, it does not come nearer or go away);
* its **orientation**: the root upright, as the standing pose has it, turned to the
  heading it has now (an ``orientation3d``; a root the user turned keeps that turn);
* its **size**: the proportions as they are (no Fit proportions, the caller's option).

The in-plane translation and every joint stay free, so the figure follows the clicks.
The held constraints' ids start with :data:`HOLD_ID`; they are never in the user's set,
only in the solves' copies, and a solve's energy is the user's set's.
"""

from __future__ import annotations

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import Character
from core.geometry.rotations import matrix_to_rotvec, rotvec_to_matrix
from core.solve.constraints import (
    ConstraintSet,
    Distance2D,
    Orientation3D,
    Point2D,
    resolve_point,
)

#: The ids of the held constraints (never in the user's set, only in solves' copies).
HOLD_ID = "hold-"
#: The stick on the root's frame whose length in the photo holds the depth (metres).
STICK_M = 1.0
#: Its sigma (px): held firmly (a click far off pulls with hundreds of its 2 px sigmas):
#: about 1 mm of depth for a figure 3 m away at a 1600 px focal length.
DEPTH_SIGMA_PX = 0.05
#: The root's orientation's sigma (radians), as firm.
UPRIGHT_SIGMA = 0.001
#: The depths the figure keeps, as multiples of the standing figure's: a figure filling
#: 100% to 25% of the photo's height (the standing one fills 80%).
DEPTH_RANGE = (0.8, 3.2)
#: Pairs of clicks whose points stand closer than this (a fraction of the standing
#: figure's height in the photo) say little of its depth (:func:`held_depth`).
SPREAD_PAIR = 0.25
_UP = np.array([0.0, 1.0, 0.0])


def upright(ch: Character, x: np.ndarray, standing: np.ndarray) -> np.ndarray:
    """The root's world rotation upright: the standing pose's, turned about the
    vertical to the heading pose ``x`` has (the direction of its hips' line on the
    floor; the standing pose's when the hips point straight up or down)."""
    Ws = K.world_transforms(ch, standing)[1][0]
    W0 = K.world_transforms(ch, x)[1][0]
    a, b = Ws[:, 0] - _UP * Ws[1, 0], W0[:, 0] - _UP * W0[1, 0]  # the hips, on the floor
    if np.linalg.norm(a) < 1e-6 or np.linalg.norm(b) < 0.1:
        return Ws
    yaw = np.arctan2(np.cross(a, b) @ _UP, a @ b)
    return rotvec_to_matrix(_UP * yaw) @ Ws


def held_depth(
    ch: Character, cset: ConstraintSet, camera: str, x: np.ndarray, standing: np.ndarray
) -> float:
    """The depth (camera z, metres) the root keeps: the depth at which the standing
    figure's points would be as far apart in the photo as the 2D points are (clicks
    and a sketch's; summed over the pairs whose points stand at least :data:`SPREAD_PAIR` of the figure's
    height apart: the long pairs count most, an elbow and its wrist not at all); without
    such a pair, the depth pose ``x`` has. Either kept within :data:`DEPTH_RANGE` of the
    standing figure's."""
    cam = cset.cameras[camera]
    z0 = float((cam.R @ K.joint_positions(ch, standing)[0] + cam.t)[2])
    z = float((cam.R @ K.joint_positions(ch, x)[0] + cam.t)[2])
    pts = [c for c in cset.enabled() if isinstance(c, Point2D) and c.camera == camera]
    if len(pts) >= 2:
        where = K.compile_points(ch, [resolve_point(ch, c.point, c.label) for c in pts])
        seen = cam.project(K.point_positions(ch, standing, where))
        tall = np.ptp(cam.project(K.joint_positions(ch, standing))[:, 1])
        asked = np.array([c.target for c in pts], dtype=float)
        i, j = np.triu_indices(len(pts), 1)
        apart = np.linalg.norm(seen[i] - seen[j], axis=1)
        use = apart >= SPREAD_PAIR * tall
        spread = float(np.linalg.norm(asked[i] - asked[j], axis=1)[use].sum())
        if use.any():
            z = z0 * float(apart[use].sum()) / spread if spread > 1e-6 else np.inf
    lo, hi = DEPTH_RANGE
    return float(np.clip(z, lo * z0, hi * z0)) if z > 0 else z0


def placed(
    ch: Character, cset: ConstraintSet, x: np.ndarray, standing: np.ndarray, camera: str
) -> np.ndarray:
    """Pose ``x`` with its root where the figure is held: at the same pixel at
    :func:`held_depth`, upright (:func:`upright`) unless the user turned the root. A
    warm solve starts from it, so the held constraints (:func:`held`) are met at its
    start and only kept (a firm hold far from its target made the solver overshoot)."""
    cam = cset.cameras[camera]
    out = x.copy()
    if not _turned(ch, cset):  # the root's rotation vector is its world rotation's
        out[3:6] = matrix_to_rotvec(upright(ch, x, standing))
    root = K.joint_positions(ch, out)[0]
    pc = cam.R @ root + cam.t
    if pc[2] > 1e-6:  # the same pixel, at the depth kept
        target = cam.R.T @ (pc * (held_depth(ch, cset, camera, x, standing) / pc[2]) - cam.t)
    else:  # behind the camera: where the standing figure is
        target = K.joint_positions(ch, standing)[0]
    out[:3] += target - root
    return out


def held(ch: Character, cset: ConstraintSet, x: np.ndarray, camera: str) -> ConstraintSet:
    """A copy of ``cset`` holding the root's depth and orientation where pose ``x`` (as
    :func:`placed` puts it) has them, for a warm solve from ``x`` (see the module
    docstring)."""
    cam = cset.cameras[camera]
    out = cset.copy()
    R = K.world_transforms(ch, x)[1][0]
    if not _turned(ch, cset):
        out.add(
            Orientation3D(joint="root", rotation=R, sigma=UPRIGHT_SIGMA, id=HOLD_ID + "upright")
        )
    root = K.joint_positions(ch, x)[0]
    up = STICK_M * (R.T @ _UP)  # in the root's frame: vertical while it is held upright
    ends = cam.project(np.stack([root, root + R @ up]))
    out.add(
        Distance2D(
            a="root",
            b={"joint": "root", "offset": [float(v) for v in up]},
            distance=float(np.linalg.norm(ends[1] - ends[0])),
            camera=camera,
            sigma=DEPTH_SIGMA_PX,
            id=HOLD_ID + "depth",
        )
    )
    return out


def _turned(ch: Character, cset: ConstraintSet) -> bool:
    """Whether the user turned the root (an enabled ``orientation3d`` on it)."""
    return any(isinstance(c, Orientation3D) and c.joint_index(ch) == 0 for c in cset.enabled())
