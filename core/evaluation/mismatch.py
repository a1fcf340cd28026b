"""The mismatch photo case of ``posetrace eval`` (``"photo_mismatch"``): a real body's clicks.

The honest case (:mod:`core.evaluation.photo`) draws its clicks from each CMU subject's own
ASF skeleton, whose joints the character can represent almost exactly (its floor: about
1.3 cm). Real people differ from the character more than that: on real lab frames with
3D truth of two other capture systems the character fitted straight to the true joints
is 3.2 cm off (PA-MPJPE), and the true pose reprojects 5-7 px from exact clicks of those
joints in 1000 px frames. Here every photo shows a person whose body differs from the
character the way real people do, drawn per photo (each photo a person of their own):

* **The person's joint centres** (:data:`CENTRE_SD_M`): each of the 14 places (head,
  upper neck, shoulders, elbows, wrists, hips, knees, ankles) displaced, fixed to the
  segment it belongs to (the shoulder to the clavicle, the knee to the thigh, ...), so
  it moves with the body; left and right mirror images to ``lr_correlation`` (CMU's
  clavicle and pelvis directions correlate 0.84 and 0.89 between the sides across the
  25 subjects' ASF files).
  The girdles' centres (shoulders, hips) vary most: across the CMU subjects' ASF files the
  clavicle's direction varies 7-8 degrees (2.5 cm at the shoulder), the pelvis' 5 (1.2 cm
  at the hip), while every limb bone has one direction. Sized so that, with the
  annotators' softness below, the scale-free ratios of real labels
  (``docs/tools/landmark_fit.py``: crown / torso, hip width / shoulder width, thigh /
  torso over the labelled people of the shared photos) spread on these clicks as on the
  real labels.
* **A capture system's definitions** (:data:`SYSTEM_SD_M`): the true joints of another
  system are its own definitions of the centres (its markers or its model), the same for
  both sides, which labels of people cannot show. ``system_scale`` is tuned so that the
  character's floor on these bodies is the real frames' 3.2 cm (the person's part alone
  gives 1.2); the clicks carry them too, as exact clicks of those joints do.
* **A shoulder girdle that moves** (CMU's clavicles never move, so the character's are
  rigid): the clavicle turns about the base of the neck with the arm's elevation, up by
  ``girdle_elevation`` and back by ``girdle_retraction`` degrees per degree of
  humerothoracic elevation (after Ludewig et al. 2009, about 0.1 and 0.15), from the
  arms' median elevation in the database (where the landmarks were measured against
  the rigid girdle), plus the person's own carriage (a shrug and a protraction per side).
* **A spine that moves where the character's does not**: CMU's upper back and thorax
  barely bend (their coordinates' sd in the database: 2-6 degrees); each person bends
  them further by ``spine_sd_deg`` per axis (inside the joint limits).
* **Soft annotator definitions** (:data:`SOFT_SD_M`): each click lands on the person's
  landmark (the crown, the upper neck, the annotator hips of
  :data:`core.body.skeleton.LANDMARKS`) plus an offset of its own, fixed to the segment;
  then the honest case's 3 px noise and 2% left/right swaps.

The truth scored against is the 14 displaced joint centres; the floor is the character
fitted to them in 3D (:func:`core.evaluation.photo.floor_fit`), and
:func:`core.evaluation.diagnose.true_pose` gives that pose's reprojection. The numbers
(``docs/evaluation.md``, "The mismatch case"): floor 3.25 cm, the true pose 8.3 px from
exact clicks of the true joints (2.0% of the person's height in the image) and 13.5 px
from the case's clicks, on 100 validation poses.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import LABELLED_JOINTS, MOCAP_PHOTO_POINTS, BodyPoint, Character
from core.evaluation.photo import (
    DEFAULT,
    HonestConfig,
    PhotoCase,
    annotated,
    photo_camera,
    solver_camera,
)

#: Each scored place: (its group, the segment its displacement rides on). The place on
#: that segment is the subject's own (a joint centre is its parent bone's end).
PLACES: dict[str, tuple[str, str]] = {
    "head.mid": ("head", "head"),
    "upperneck": ("neck", "lowerneck"),
    "lhumerus": ("shoulder", "lclavicle"),
    "rhumerus": ("shoulder", "rclavicle"),
    "lradius": ("elbow", "lhumerus"),
    "rradius": ("elbow", "rhumerus"),
    "lhand": ("wrist", "lwrist"),
    "rhand": ("wrist", "rwrist"),
    "lfemur": ("hip", "lhipjoint"),
    "rfemur": ("hip", "rhipjoint"),
    "ltibia": ("knee", "lfemur"),
    "rtibia": ("knee", "rfemur"),
    "lfoot": ("ankle", "ltibia"),
    "rfoot": ("ankle", "rtibia"),
}

#: The clicked landmark of each scored place (LABELLED_JOINTS and MOCAP_PHOTO_POINTS
#: are the same 14 places in the same order).
CLICKED: dict[str, str] = dict(zip(MOCAP_PHOTO_POINTS, LABELLED_JOINTS, strict=True))

#: Per-person displacement of the joint centres, sd (metres) along the segment's rest
#: axes (x the person's left, y up, z forwards) before the config's scales: in the image
#: plane of a frontal view (x, y) and in depth (z), the girdles twice the limbs (see
#: the module doc).
CENTRE_SD_M: dict[str, tuple[float, float, float]] = {
    "head": (0.01, 0.015, 0.01),
    "neck": (0.01, 0.005, 0.01),
    "shoulder": (0.015, 0.01, 0.02),
    "elbow": (0.01, 0.01, 0.01),
    "wrist": (0.01, 0.01, 0.01),
    "hip": (0.02, 0.01, 0.02),
    "knee": (0.01, 0.01, 0.01),
    "ankle": (0.01, 0.01, 0.01),
}

#: A capture system's own definitions of the joint centres, sd (metres, segment axes
#: as above) before ``system_scale``: the same for both sides (mirror images) and
#: nothing sideways at the midline (see the module doc).
SYSTEM_SD_M: dict[str, tuple[float, float, float]] = {
    "head": (0.0, 0.02, 0.02),
    "neck": (0.0, 0.02, 0.02),
    "shoulder": (0.03, 0.03, 0.03),
    "elbow": (0.015, 0.015, 0.015),
    "wrist": (0.015, 0.015, 0.015),
    "hip": (0.03, 0.03, 0.03),
    "knee": (0.015, 0.015, 0.015),
    "ankle": (0.015, 0.015, 0.015),
}

#: Per-click annotator softness, sd per axis (metres), by group (see the module doc).
SOFT_SD_M: dict[str, float] = {
    "head": 0.02,
    "neck": 0.01,
    "shoulder": 0.01,
    "elbow": 0.01,
    "wrist": 0.01,
    "hip": 0.02,
    "knee": 0.01,
    "ankle": 0.01,
}

_SPINE = ("upperback", "thorax")


@dataclass(frozen=True)
class MismatchConfig:
    """How the photographed person differs from the character (module doc)."""

    centre_sd_m: dict[str, tuple[float, float, float]] = field(
        default_factory=lambda: dict(CENTRE_SD_M)
    )
    centre_scale: float = 1.0  # on the frontal-plane axes (x, y)
    depth_scale: float = 1.0  # on the depth axis (z)
    #: correlation of a person's left and right displacements (mirror images)
    lr_correlation: float = 0.9
    system_sd_m: dict[str, tuple[float, float, float]] = field(
        default_factory=lambda: dict(SYSTEM_SD_M)
    )
    system_scale: float = 1.6  # tuned: the floor 3.2 cm of real frames (module doc)
    #: the arm elevation (degrees) at which the person's girdle is the character's: the
    #: arms' median in the pose database (27-32 degrees), so the landmarks measured on
    #: photos of people against the rigid character keep their median places
    girdle_rest_deg: float = 30.0
    girdle_elevation: float = 0.1  # clavicle elevation per degree of arm elevation
    girdle_retraction: float = 0.15  # clavicle retraction per degree of arm elevation
    shrug_sd_deg: float = 4.0  # the person's own carriage, per photo and side
    protraction_sd_deg: float = 6.0
    spine_sd_deg: float = 4.0  # upper back and thorax, per axis (twist half that)
    soft_sd_m: dict[str, float] = field(default_factory=lambda: dict(SOFT_SD_M))
    soft_scale: float = 1.0


MISMATCH = MismatchConfig()

_MIRROR = np.array([-1.0, 1.0, 1.0])  # the character's left is +x


def _mirrored_pairs(names: Sequence[str]) -> list[tuple[int, int]]:
    out = []
    for i, n in enumerate(names):
        if n.startswith("l") and ("r" + n[1:]) in names:
            out.append((i, list(names).index("r" + n[1:])))
    return out


def centre_displacements(rng: np.random.Generator, m: MismatchConfig = MISMATCH) -> np.ndarray:
    """One person's displacements (14, 3) of the MOCAP_PHOTO_POINTS, metres, in the rest
    frame of each place's segment: left and right mirror images to ``lr_correlation``."""
    axes = np.array([m.centre_scale, m.centre_scale, m.depth_scale])
    sd = np.array([m.centre_sd_m[PLACES[n][0]] for n in MOCAP_PHOTO_POINTS]) * axes
    return _displacements(rng, sd, m.lr_correlation)


def system_displacements(rng: np.random.Generator, m: MismatchConfig = MISMATCH) -> np.ndarray:
    """One capture system's definitions of the 14 centres against the character's (14,
    3), metres, segment frames: the two sides mirror images."""
    sd = np.array([m.system_sd_m[PLACES[n][0]] for n in MOCAP_PHOTO_POINTS]) * m.system_scale
    return _displacements(rng, sd, 1.0)


def _displacements(rng: np.random.Generator, sd: np.ndarray, rho: float) -> np.ndarray:
    names = list(MOCAP_PHOTO_POINTS)
    d = rng.normal(size=(len(names), 3))
    for i, j in _mirrored_pairs(names):
        d[j] = rho * d[i] * _MIRROR + math.sqrt(max(0.0, 1.0 - rho * rho)) * d[j]
    return d * sd


def _rot(axis: int, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i] = R[j, j] = c
    R[i, j], R[j, i] = -s, s
    return R


def arm_elevation_deg(sch: Character, x: np.ndarray, side: str) -> float:
    """Humerothoracic elevation (degrees): the upper arm against the thorax' down axis
    (0 hanging, 90 the T-pose, 180 overhead)."""
    _, W = K.world_transforms(sch, x)
    h = sch.joint_index(f"{side}humerus")
    t = sch.joint_index("thorax")
    arm = W[h] @ sch.joints[h].bone
    down = W[t] @ np.array([0.0, -1.0, 0.0])
    c = float(arm @ down / max(np.linalg.norm(arm), 1e-12))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def girdle_body(
    sch: Character, x: np.ndarray, rng: np.random.Generator, m: MismatchConfig = MISMATCH
) -> Character:
    """``sch`` with each clavicle turned (about the base of the neck, in the thorax'
    frame) as the person's girdle is in pose ``x``: elevated and retracted with the arm,
    plus the person's own shrug and protraction."""
    joints = list(sch.joints)
    for side, sign in (("l", 1.0), ("r", -1.0)):
        theta = arm_elevation_deg(sch, x, side) - m.girdle_rest_deg
        elev = m.girdle_elevation * theta + rng.normal(0.0, m.shrug_sd_deg)
        retr = m.girdle_retraction * theta - rng.normal(0.0, m.protraction_sd_deg)
        # elevation lifts the lateral end (about the forward axis z); retraction takes
        # it backwards (about the vertical y; the character faces +z)
        R = _rot(1, sign * retr) @ _rot(2, sign * elev)
        c = sch.joint_index(f"{side}clavicle")
        bone = R @ sch.joints[c].bone
        joints[c] = replace(joints[c], bone=bone)
        for k, jt in enumerate(joints):
            if jt.parent == c:
                joints[k] = replace(jt, offset=bone.copy())
    return Character(joints, sch.lower.copy(), sch.upper.copy(), dict(sch.provenance))


def bent_spine(
    ch: Character, x: np.ndarray, rng: np.random.Generator, m: MismatchConfig = MISMATCH
) -> np.ndarray:
    """``x`` with the upper back and thorax bent further (module doc), inside the limits."""
    x = np.asarray(x, dtype=float).copy()
    names = ch.coord_names
    for j in _SPINE:
        for ax, f in (("rx", 1.0), ("ry", 0.5), ("rz", 1.0)):
            i = names.index(f"{j}.{ax}")
            x[6 + i] += math.radians(rng.normal(0.0, f * m.spine_sd_deg))
    x[6:] = np.clip(x[6:], ch.lower, ch.upper)
    return x


def _place(body: Character, name: str, seg: str) -> np.ndarray:
    """The body point ``name`` as an offset on segment ``seg`` (rest frame, metres)."""
    bp = body.body_point(name)
    s = body.joint_index(seg)
    if bp.joint == s:
        return np.asarray(bp.offset, dtype=float)
    if body.joints[bp.joint].parent == s and not np.any(bp.offset):
        return body.joints[s].bone.copy()  # a joint centre: its parent bone's end
    raise ValueError(f"{name} is not on segment {seg}")  # pragma: no cover - PLACES is fixed


def person_points(
    body: Character, displacement: np.ndarray, soft: np.ndarray | None = None
) -> tuple[list[BodyPoint], list[BodyPoint]]:
    """The person's 14 joint centres (MOCAP_PHOTO_POINTS order) and the 14 landmarks an
    annotator clicks (LABELLED_JOINTS order, plus ``soft``, (14, 3)) as body points of
    ``body``."""
    truth, clicked = [], []
    for k, n in enumerate(MOCAP_PHOTO_POINTS):
        seg = PLACES[n][1]
        s = body.joint_index(seg)
        truth.append(BodyPoint(s, _place(body, n, seg) + displacement[k]))
        base = _place(body, CLICKED[n], seg)  # the landmark: the crown, the annotator hips
        extra = soft[k] if soft is not None else 0.0
        clicked.append(BodyPoint(s, base + displacement[k] + extra))
    return truth, clicked


def soft_offsets(rng: np.random.Generator, m: MismatchConfig = MISMATCH) -> np.ndarray:
    """One photo's annotator offsets (14, 3), metres, LABELLED_JOINTS order."""
    sd = np.array([m.soft_sd_m[PLACES[n][0]] for n in MOCAP_PHOTO_POINTS]) * m.soft_scale
    return rng.normal(size=(len(sd), 3)) * sd[:, None]


@dataclass
class MismatchCase(PhotoCase):
    """A :class:`PhotoCase` of a person who is not the character; ``body`` is the
    person's skeleton (the subject's, girdle turned), ``exact`` the exact projections
    of the 14 true joint centres in the true camera."""

    body: Character | None = None
    exact: np.ndarray | None = None


def make_cases(
    ch: Character,
    X: np.ndarray,
    subjects: Sequence[str],
    skeletons: dict[str, Character],
    seed: int = 0,
    cfg: HonestConfig = DEFAULT,
    m: MismatchConfig = MISMATCH,
) -> list[MismatchCase]:
    """One case per pose, as :func:`core.evaluation.photo.make_cases` but of a person
    who is not the character (module doc). The same seed draws the same cameras'
    sizes and places as the honest case only by chance: the person's body moves the
    camera's framing."""

    rng = np.random.default_rng(seed + 211)
    cases = []
    for x, s in zip(X, subjects, strict=True):
        sch = skeletons[s]
        prng = np.random.default_rng([seed, zlib.crc32(str(s).encode()), len(cases)])
        xp = bent_spine(sch, x, prng, m)
        body = girdle_body(sch, xp, prng, m)
        disp = centre_displacements(prng, m) + system_displacements(prng, m)
        soft = soft_offsets(prng, m)
        tp, cp = person_points(body, disp, soft)
        truth = K.point_positions(body, xp, K.compile_points(body, tp))
        cam = photo_camera(rng, K.joint_positions(body, xp), cfg)
        exact = cam.project(truth)
        y = cam.project(K.point_positions(body, xp, K.compile_points(body, cp)))
        y, swapped = annotated(rng, y, cfg)
        solver_cam = solver_camera(ch, cam, cfg)
        cases.append(
            MismatchCase(s, xp, truth, cam, solver_cam, y, swapped, body=body, exact=exact)
        )
    return cases


__all__ = [
    "CENTRE_SD_M",
    "CLICKED",
    "MISMATCH",
    "PLACES",
    "SOFT_SD_M",
    "SYSTEM_SD_M",
    "MismatchCase",
    "MismatchConfig",
    "arm_elevation_deg",
    "bent_spine",
    "centre_displacements",
    "girdle_body",
    "make_cases",
    "person_points",
    "soft_offsets",
    "system_displacements",
]
