"""Where the 3D view looks from until the user turns it: a three-quarter view of the
figure, chosen from the figure's own facing, not from the world's axes.

A fixed world direction shows whatever the photo's camera made of the figure: a
figure photographed from the side (a figurine on a shelf) was seen from the side in
the 3D view too, its left and right limbs one behind the other and a big head in front
of the chest. Seen from :data:`HOME_TURN` degrees off its front (or its back), the
left and right limbs stand apart, the depth a photo cannot show is seen, and the
trunk shows under the head. Of the four such directions (front or back, either
side) the one nearest the photo's camera is taken, so the 3D view shows the side of
the figure the photo shows; the front wins a tie (a figure seen exactly from the
side).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import Character
from core.geometry.camera import OrbitCamera, PinholeCamera

#: Degrees between the view and the figure's front (or back), about the vertical.
HOME_TURN = 35.0
#: Degrees the home view looks down: low, so a big head hides less of the chest.
HOME_ELEVATION = 8.0
#: The figure's back views count this many degrees farther (a tie goes to the front).
BACK_PENALTY = 5.0
_HIPS, _SHOULDERS = ("lfemur", "rfemur"), ("lhumerus", "rhumerus")


def facing_azimuth(ch: Character, x: np.ndarray) -> float:
    """The figure's front as an :class:`OrbitCamera` azimuth (degrees): the eye at this
    azimuth faces the figure's chest. From the hips' and shoulders' left-right line
    (the character faces +Z with its left at +X); the pelvis's own axes when those are
    missing or the line is vertical (a figure lying on its side)."""
    P, W = K.world_transforms(ch, x)
    left = np.zeros(3)
    for a, b in (_HIPS, _SHOULDERS):
        if a in ch.index and b in ch.index:
            left += P[ch.index[a]] - P[ch.index[b]]
    front = np.cross(left, (0.0, 1.0, 0.0))
    if np.hypot(front[0], front[2]) < 1e-3 * max(np.linalg.norm(left), 1e-9):
        front = W[0] @ (0.0, 0.0, 1.0)  # the pelvis's forward axis
        if np.hypot(front[0], front[2]) < 1e-6:
            front = W[0] @ (0.0, -1.0, 0.0)  # lying on its back: its feet's way
    return math.degrees(math.atan2(front[0], front[2]))


def home_orbit(
    ch: Character,
    x: np.ndarray,
    orbit: OrbitCamera,
    photo: PinholeCamera | None = None,
) -> OrbitCamera:
    """``orbit`` turned to the home direction of the pose ``x`` (its distance, target
    and lens kept; frame it afterwards): :data:`HOME_TURN` off the front or back,
    whichever is nearest the ``photo`` camera's side of the figure (without one, the
    orbit's own azimuth), :data:`HOME_ELEVATION` above."""
    front = facing_azimuth(ch, x)
    if photo is not None:
        c = photo.center - K.joint_positions(ch, x)[0]
        toward = math.degrees(math.atan2(c[0], c[2]))
    else:
        toward = orbit.azimuth
    best, best_cost = front, math.inf
    for back in (0.0, 180.0):
        for side in (HOME_TURN, -HOME_TURN):
            az = front + back + side
            cost = abs(_wrap(az - toward)) + (BACK_PENALTY if back else 0.0)
            if cost < best_cost:
                best, best_cost = az, cost
    # the same angle as the orbit's up to whole turns: no spin when it is re-aimed
    az = orbit.azimuth + _wrap(best - orbit.azimuth)
    return replace(orbit, azimuth=az, elevation=HOME_ELEVATION)


def turn_between(a: OrbitCamera, b: OrbitCamera) -> float:
    """Degrees between two orbits' viewing directions (azimuth and elevation)."""
    return math.hypot(_wrap(a.azimuth - b.azimuth), a.elevation - b.elevation)


def _wrap(deg: float) -> float:
    """An angle in degrees to (-180, 180]."""
    d = math.fmod(deg, 360.0)
    if d > 180.0:
        d -= 360.0
    elif d <= -180.0:
        d += 360.0
    return d
