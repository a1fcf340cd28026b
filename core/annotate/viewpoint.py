"""Where the 3D view looks from until the user turns it: three-quarters off the
figure's front or back, chosen from the figure's own facing and its limbs, not from
the world's axes.

A fixed world direction showed whatever the photo's camera made of the figure: a
figure photographed from the side (a figurine on a shelf) was seen from the side in
the 3D view too, its left and right limbs one behind the other and a big head in front
of the chest. :func:`home_orbit` looks from :data:`HOME_TURNS` off the figure's front
or back, on the side of the figure the photo shows (the 3D view and the photo agree on
which side is seen), and of those takes the direction from which the least seen limb
is seen most (:func:`limbs_seen`, an estimate from the bones alone); a tie goes to the
front and to :data:`HOME_TURN`. ``tests/test_view3d_reads.py`` measures what it gives
on the window's pictures.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import Character
from core.geometry.camera import OrbitCamera, PinholeCamera

#: Degrees between the view and the figure's front (or back), about the vertical, that
#: a near tie prefers (enough to see depth), and the turns the candidates have.
HOME_TURN = 35.0
HOME_TURNS = (15.0, 25.0, 35.0, 45.0, 55.0)
#: A direction's score: the least seen limb's share, plus this times the limbs' mean
#: share, less TURN_PREFERENCE per degree away from HOME_TURN.
MEAN_WEIGHT = 0.25
TURN_PREFERENCE = 0.002
#: Candidates this many degrees farther from the photo camera than the nearest compete.
PHOTO_SIDE = 50.0
SAMPLES = 8  # per bone, for limbs_seen
#: Degrees the home view looks down: low, so a big head hides less of the chest.
HOME_ELEVATION = 8.0
#: The figure's back views count this many degrees farther (a tie goes to the front).
BACK_PENALTY = 5.0
_HIPS, _SHOULDERS = ("lfemur", "rfemur"), ("lhumerus", "rhumerus")
#: The limbs whose view the home direction cares for: upper arm, forearm, hand; thigh,
#: shin, foot.
LIMB_CHAINS = (
    ("lhumerus", "lradius", "lwrist"),
    ("rhumerus", "rradius", "rwrist"),
    ("lfemur", "ltibia", "lfoot"),
    ("rfemur", "rtibia", "rfoot"),
)
_TRUNK_BONES = ("lowerback", "upperback", "thorax")
_TRUNK = ("root", *_TRUNK_BONES)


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
    radii: np.ndarray | None = None,
) -> OrbitCamera:
    """``orbit`` turned to the home direction of the pose ``x`` (its distance, target
    and lens kept; frame it afterwards), :data:`HOME_ELEVATION` above.

    The candidates are :data:`HOME_TURNS` off the figure's front and back; those on
    the ``photo`` camera's side of the figure (within :data:`PHOTO_SIDE` of the
    nearest; without a photo, of the orbit's own azimuth) compete by how much of the
    limbs they show (:func:`limbs_seen`, with ``radii`` (J,) the figure's thickness per
    joint, metres), a direction near :data:`HOME_TURN` winning a near tie."""
    front = facing_azimuth(ch, x)
    if photo is not None:
        c = photo.center - K.joint_positions(ch, x)[0]
        toward = math.degrees(math.atan2(c[0], c[2]))
    else:
        toward = orbit.azimuth
    cands = [
        (front + back + side * t, back, t)
        for back in (0.0, 180.0)
        for t in HOME_TURNS
        for side in (1, -1)
    ]
    away = np.array(
        [abs(_wrap(az - toward)) + (BACK_PENALTY if back else 0.0) for az, back, _ in cands]
    )
    near = away <= away.min() + PHOTO_SIDE
    best, best_score = None, -math.inf
    for (az, _, t), ok in zip(cands, near, strict=True):
        if not ok:
            continue
        seen = limbs_seen(ch, x, az, HOME_ELEVATION, radii)
        score = (
            float(seen.min())
            + MEAN_WEIGHT * float(seen.mean())
            - TURN_PREFERENCE * abs(t - HOME_TURN)
        )
        if score > best_score:
            best, best_score = az, score
    # the same angle as the orbit's up to whole turns: no spin when it is re-aimed
    az = orbit.azimuth + _wrap(best - orbit.azimuth)
    return replace(orbit, azimuth=az, elevation=HOME_ELEVATION)


def limbs_seen(
    ch: Character,
    x: np.ndarray,
    azimuth: float,
    elevation: float,
    radii: np.ndarray | None = None,
) -> np.ndarray:
    """Per limb (the arms and legs of :data:`LIMB_CHAINS` the figure has): the fraction
    of its length seen from (``azimuth``, ``elevation``), hidden where the trunk or
    another limb (capsules of ``radii``, metres; the standard adult's without) lies in
    front of it. An orthographic estimate from the bones alone, to rank directions;
    the head is not an occluder (the 3D view draws it see-through)."""
    P, W = K.world_transforms(ch, x)
    ends = P + np.einsum("jab,jb->ja", W, np.array([jt.bone for jt in ch.joints]))
    r = np.asarray(radii, float) if radii is not None else np.full(ch.n_joints, 0.045)
    if radii is None:
        for n in _TRUNK:
            if n in ch.index:
                r[ch.index[n]] = 0.13
    a_az, a_el = math.radians(azimuth), math.radians(elevation)
    d = np.array([math.cos(a_el) * math.sin(a_az), math.sin(a_el), math.cos(a_el) * math.cos(a_az)])
    right = np.cross((0.0, 1.0, 0.0), d)
    right /= np.linalg.norm(right)
    up = np.cross(d, right)
    basis = np.stack([right, up, -d])  # image x, image y, depth (away from the eye)

    # occluders: (owner, start, end, radius); the trunk's owner is -1
    segs = []
    for n in _TRUNK_BONES:
        if n in ch.index:
            j = ch.index[n]
            segs.append((-1, P[j], ends[j], r[j]))
    if "lfemur" in ch.index and "rfemur" in ch.index:
        root = ch.index.get("root", 0)
        segs.append((-1, P[ch.index["lfemur"]], P[ch.index["rfemur"]], 0.8 * r[root]))
    limbs = [
        (k, [ch.index[n] for n in chain])
        for k, chain in enumerate(LIMB_CHAINS)
        if all(n in ch.index for n in chain)
    ]
    for k, js in limbs:
        segs += [(k, P[j], ends[j], r[j]) for j in js]
    if not limbs:
        return np.ones(1)
    owner = np.array([s[0] for s in segs])
    A = np.array([s[1] for s in segs]) @ basis.T
    B = np.array([s[2] for s in segs]) @ basis.T
    R = np.array([s[3] for s in segs])
    out = []
    t = np.linspace(0.15, 1.0, SAMPLES)
    for k, js in limbs:
        pts = np.concatenate([P[j] + t[:, None] * (ends[j] - P[j]) for j in js]) @ basis.T
        # each sample against each occluder: nearest point of the segment in the image
        ab = B[:, :2] - A[:, :2]
        L2 = np.maximum(np.einsum("si,si->s", ab, ab), 1e-12)
        u = np.clip(np.einsum("psi,si->ps", pts[:, None, :2] - A[None, :, :2], ab) / L2, 0.0, 1.0)
        near = A[None, :, :2] + u[..., None] * ab[None]
        dist = np.linalg.norm(pts[:, None, :2] - near, axis=2)
        depth = A[None, :, 2] + u * (B[:, 2] - A[:, 2])[None]
        hides = (dist < R[None]) & (depth < pts[:, None, 2] - R[None]) & (owner[None] != k)
        out.append(1.0 - hides.any(axis=1).mean())
    return np.array(out)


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
