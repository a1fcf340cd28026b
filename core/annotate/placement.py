"""Where the figure stands while the clicks do not pin it down yet.

With fewer clicks than :func:`core.annotate.clicks.determined` asks for, much of the
figure's placement is free: its depth (twice as near looks twice as large), its tilt,
and with Fit proportions its size. A solve then met one to three clicks at random
places by bringing the figure up to the camera or laying it along the camera's axis:
its height up to 2.4 times the photo's on one click, a median of 6x10^4 times on three,
the pelvis tilted up to 128 degrees from upright (12 photos of 960x1280, 1-3 joints
dragged to random places; now at most 0.94 of the photo and 1 degree).
So until the clicks pin it down, the warm solves of a photo hold (:func:`held`):

* its **depth**: the root's distance from the camera stays where it is
  (:func:`held_depth`), within :data:`DEPTH_RANGE` of the standing figure's (a stick of
  :data:`STICK_M` standing on the pelvis keeps its length in the photo, a
  ``distance2d`` on two points of the root's frame: the figure slides across the photo,
  it does not come nearer or go away). After an edit (not a mouse move) it moves to the
  depth at which the figure, as it is, best meets the points (:func:`fitted_depth`), and
  is solved again there: a sketched leg longer than the standing figure's is met. With
  the depth free instead (the root upright), three random clicks brought the figure to
  0.2 m from the camera in one solve;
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
from core.geometry.camera import PinholeCamera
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


def held_depth(cam: PinholeCamera, x: np.ndarray, standing: np.ndarray, ch: Character) -> float:
    """The depth (camera z, metres) the root keeps: the depth pose ``x`` has, within
    :data:`DEPTH_RANGE` of the standing pose's. Not a depth the clicks would suggest:
    one from their spread (as far apart as a standing figure's points) moved the
    figure away whenever a hand was dragged towards the head or a foot lifted."""
    z0 = float((cam.R @ K.joint_positions(ch, standing)[0] + cam.t)[2])
    z = float((cam.R @ K.joint_positions(ch, x)[0] + cam.t)[2])
    lo, hi = DEPTH_RANGE
    return float(np.clip(z, lo * z0, hi * z0)) if z > 0 else z0


def fitted_depth(
    ch: Character, cset: ConstraintSet, camera: str, x: np.ndarray, standing: np.ndarray
) -> float:
    """The depth at which pose ``x``, as it is, best meets its 2D points (clicks and a
    sketch's): the figure scaled about its root's pixel by the least-squares factor
    ``k`` between where its points are and where they are asked to be (twice as far
    apart: half as deep), within :data:`DEPTH_RANGE` of the standing pose's. Measured
    on the pose as it is, not on a standing one: a hand dragged to the head leaves it
    where it is."""
    cam = cset.cameras[camera]
    pts = [c for c in cset.enabled() if isinstance(c, Point2D) and c.camera == camera]
    root = K.joint_positions(ch, x)[0]
    z = float((cam.R @ root + cam.t)[2])
    if len(pts) < 2 or z <= 0:
        return held_depth(cam, x, standing, ch)
    where = K.compile_points(ch, [resolve_point(ch, c.point, c.label) for c in pts])
    seen = cam.project(K.point_positions(ch, x, where)) - cam.project(root[None])[0]
    asked = np.array([c.target for c in pts], dtype=float) - cam.project(root[None])[0]
    k = float(np.sum(seen * asked)) / max(float(np.sum(seen * seen)), 1e-9)
    z0 = float((cam.R @ K.joint_positions(ch, standing)[0] + cam.t)[2])
    lo, hi = DEPTH_RANGE
    return float(np.clip(z / k, lo * z0, hi * z0)) if k > 0 else hi * z0


def placed(
    ch: Character,
    cset: ConstraintSet,
    x: np.ndarray,
    standing: np.ndarray,
    camera: str,
    depth: float | None = None,
) -> np.ndarray:
    """Pose ``x`` with its root where the figure is held: at the same pixel at
    ``depth`` (default :func:`held_depth`), upright (:func:`upright`) unless the user turned the root. A
    warm solve starts from it, so the held constraints (:func:`held`) are met at its
    start and only kept (a firm hold far from its target made the solver overshoot)."""
    cam = cset.cameras[camera]
    out = x.copy()
    if not _turned(ch, cset):  # the root's rotation vector is its world rotation's
        out[3:6] = matrix_to_rotvec(upright(ch, x, standing))
    root = K.joint_positions(ch, out)[0]
    pc = cam.R @ root + cam.t
    if pc[2] > 1e-6:  # the same pixel, at the depth kept
        keep = held_depth(cam, x, standing, ch) if depth is None else depth
        target = cam.R.T @ (pc * (keep / pc[2]) - cam.t)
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
