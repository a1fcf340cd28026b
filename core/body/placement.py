"""Where a pose stands: on the floor over the origin, as animation tools expect a
character to stand (Blender, Maya and retargeting tools put the floor at y = 0 and
frame the origin), rather than where a photo's camera happened to see it."""

from __future__ import annotations

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import Character

#: Points whose lowest one is put on the floor (ankles, balls of the feet, toe tips).
FOOT_POINTS = ("lfoot", "ltoes", "ltoes.end", "rfoot", "rtoes", "rtoes.end")


def place_on_floor(ch: Character, X: np.ndarray, whole_body: bool = False) -> np.ndarray:
    """Every pose of ``X`` (n, 6+D) moved (not turned) so its root is over the origin
    (x = z = 0) and its lowest foot point is at y = 0; with ``whole_body``, its lowest
    point of all (every joint and every bone's end: what a BVH file draws): a
    handstand's hands, not its feet, then rest on the floor."""
    X = np.array(X, dtype=float, copy=True)
    names = list(FOOT_POINTS)
    if whole_body:
        names += list(ch.names) + [f"{n}.end" for j, n in enumerate(ch.names) if not ch.children(j)]
    pts = K.compile_points(ch, names)
    for x in X:
        x[0] = x[2] = 0.0
        x[1] = ch.rest_height()
        x[1] -= float(K.point_positions(ch, x, pts)[:, 1].min())
    return X
