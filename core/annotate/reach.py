"""How far a dragged point may go: its target kept on the photo, and its pull bounded
beyond the reach of its limb once the clicks pin the figure down.

A joint dragged far outside the photo made the solver tear the whole body towards it:
on the sample photo with its 14 joints clicked and searched, the right ankle dragged to
(4000, 3000) took the energy from 22 to 697,714 and put every other click beyond 3
sigma (a median 229 px off). So a drag's target (:func:`within_reach`) is

* kept on the photo plus :data:`MARGIN` of its size on every side (a cropped person's
  feet may be below the photo's edge, not in the next room), and
* once the figure is pinned down, when the mouse is off the photo, kept within
  :data:`REACH` times its limb's length from the joint the limb turns about (a wrist's shoulder, an ankle's hip joint), as
  the photo's camera sees it there; a target put back on that circle is *far*, and the
  drag then pulls it with a bounded force (``core.annotate.posing.FAR_PULL_SIGMAS``):
  the limb stretches towards the mouse, the rest of the body stays where its clicks
  hold it, and on release the click stays where the limb got to. Measured on the same
  photo: the ankle, the left wrist and the head dragged thousands of pixels out ended
  with no click beyond 3 sigma and an energy at or below the 22 before. With fewer
  clicks the whole figure follows the drag (:mod:`core.annotate.placement`), so only
  the photo's bounds apply.
"""

from __future__ import annotations

import numpy as np

from core.annotate.anchor import TORSO_JOINTS
from core.body import kinematics as K
from core.body.skeleton import BodyPoint, Character
from core.geometry.camera import PinholeCamera

#: The margin around the photo a drag's target may go into (a fraction of its size).
MARGIN = 0.25
#: How far from the joint its limb turns about a target off the photo may be, in the
#: limb's straight lengths: within it the body leans and turns to reach; a target put
#: at 0.9 of it with the full pull still tore the rest along (7 of 13 clicks beyond 3
#: sigma on the sample), so beyond it the pull is bounded instead.
REACH = 1.5


def on_photo(cam: PinholeCamera, pixel: np.ndarray) -> np.ndarray:
    """``pixel`` kept on the photo plus :data:`MARGIN` of its width and height."""
    size = np.array([cam.width, cam.height], dtype=float)
    return np.clip(pixel, -MARGIN * size, (1.0 + MARGIN) * size)


def hanging_from(ch: Character, joint: int) -> int:
    """The torso joint a body point's limb hangs from: above ``joint``, the first of
    the torso (:data:`core.annotate.anchor.TORSO_JOINTS`) whose child is not of it (a
    wrist's thorax, a head's thorax, a hip's root; a torso joint's own parent); -1 for
    the root itself, which moves the whole figure."""
    j = joint
    while True:
        parent = ch.joints[j].parent
        if parent < 0:
            return -1
        if ch.joints[parent].name in TORSO_JOINTS:
            return parent
        j = parent


def limb_reach(ch: Character, point: BodyPoint) -> tuple[int, float]:
    """(the joint the point's limb turns about: its second joint below the torso, a
    wrist's shoulder, an ankle's hip joint, or its first when the point is on the
    second, a shoulder's collarbone; the point's distance from it along the bones
    stretched straight, metres); (-1, inf) for a point on the root."""
    key = (id(ch), point.joint, tuple(np.round(point.offset, 9)))
    for c, k, out in _REACHES:
        if c is ch and k == key:
            return out
    out = _reach(ch, point.joint, point.offset)
    _REACHES.append((ch, key, out))
    del _REACHES[:-64]
    return out


_REACHES: list[tuple[Character, tuple, tuple[int, float]]] = []  # (figure, point, reach)


def _reach(ch: Character, joint: int, offset: np.ndarray) -> tuple[int, float]:
    top = hanging_from(ch, joint)
    if top < 0:
        return -1, float("inf")
    path = [joint]  # the joints from the point's up to the torso's child
    while ch.joints[path[-1]].parent != top:
        path.append(ch.joints[path[-1]].parent)
    # the limb turns about its second joint (a shoulder, a hip joint: the first, a
    # collarbone or the pelvis's side, barely moves), unless the point is on it
    centre = path[-2] if len(path) > 2 else path[-1]
    rest = ch.rest_pose()
    P = K.joint_positions(ch, rest)
    here = K.point_positions(ch, rest, K.compile_points(ch, [BodyPoint(joint, offset)]))
    length = float(np.linalg.norm(here[0] - P[joint]))
    for j in path[: path.index(centre)]:
        length += float(np.linalg.norm(P[j] - P[ch.joints[j].parent]))
    return centre, length


def within_reach(
    ch: Character,
    cam: PinholeCamera,
    x: np.ndarray,
    point: BodyPoint,
    pixel: np.ndarray,
    pinned: bool,
) -> tuple[np.ndarray, bool]:
    """Where a drag of ``point`` to ``pixel`` puts its target for pose ``x``, and whether
    that is beyond its limb's reach: on the photo plus its margin (:func:`on_photo`)
    and, when the figure is ``pinned`` down and the mouse is off the photo, within
    :data:`REACH` of the limb's length from the joint it turns about, as the photo's
    camera sees it (see the module docstring). On the photo a drag goes where the
    mouse is: that is where the person's point is."""
    pixel = np.asarray(pixel, dtype=float)
    target = on_photo(cam, pixel)
    if not pinned or (0 <= pixel[0] <= cam.width and 0 <= pixel[1] <= cam.height):
        return target, False  # on the photo, where the person is: the click as it is
    top, length = limb_reach(ch, point)
    if top < 0:
        return target, False
    centre = K.joint_positions(ch, x)[top]
    depth = float((cam.R @ centre + cam.t)[2])
    if depth <= 1e-6:
        return target, False
    radius = REACH * length * 0.5 * (cam.fx + cam.fy) / depth
    c = cam.project(centre[None])[0]
    d = target - c
    n = float(np.linalg.norm(d))
    return (target, False) if n <= radius else (c + d * (radius / n), True)
