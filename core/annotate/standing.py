"""Where a new photo starts: its default camera and the figure standing in front of it."""

from __future__ import annotations

from typing import Any

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import Character
from core.geometry.camera import PinholeCamera
from core.solve.constraints import ConstraintSet, Point3D
from core.solve.solver import Solver


def default_camera(ch: Character, width: int, height: int) -> PinholeCamera:
    """A photo's default camera (focal = image diagonal, DESIGN), aimed so that the
    character standing in its neutral pose fills the height of the photo: the figure
    the user starts dragging from sits on the photo, not below it."""
    P = K.joint_positions(ch, ch.neutral_pose())
    centre = 0.5 * (P.min(0) + P.max(0))
    return PinholeCamera.for_image(width, height, target=centre)


_STANDING: list[tuple[Character, Any, np.ndarray]] = []


def standing_pose(ch: Character, prior: Any) -> np.ndarray:
    """The pose a new photo starts from: standing straight, arms hanging, as natural
    as the prior makes it.  ``neutral_pose`` (every joint at the data's mean rotation)
    leans its legs forward by about 25 degrees, and the rest pose is a T-pose; this is
    the MAP pose for 3D targets taken from the rest pose with the legs under the hips
    and the arms down (one solve, cached per character and prior)."""
    for c, p, x in _STANDING:
        if c is ch and p is prior:
            return x.copy()
    x0 = ch.rest_pose()
    if prior is None:
        return ch.neutral_pose()

    def at(name: str) -> np.ndarray:
        return K.point_positions(ch, x0, K.compile_points(ch, [name]))[0]

    targets = {n: at(n) for n in ("head", "neck", "pelvis")}
    for side in ("left", "right"):
        hip, sh = at(f"{side}_hip"), at(f"{side}_shoulder")
        for j in ("knee", "ankle"):
            targets[f"{side}_{j}"] = np.array([hip[0], at(f"{side}_{j}")[1], hip[2]])
        arm = {j: abs(at(f"{side}_{j}")[0] - sh[0]) for j in ("elbow", "wrist")}
        targets[f"{side}_elbow"] = sh * [1.05, 1, 1] - [0, arm["elbow"], 0]
        targets[f"{side}_wrist"] = sh * [1.1, 1, 1] - [0, arm["wrist"], -0.03]
    cset = ConstraintSet(ch, {})
    cset.extend(Point3D(point=n, target=tuple(t), sigma=0.01) for n, t in targets.items())
    x = Solver(ch, prior).solve(cset).x
    _STANDING.append((ch, prior, x))
    del _STANDING[:-4]
    return x.copy()
